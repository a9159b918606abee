"""Joint angles as named degrees of freedom (see ``docs/conventions.md``).

The joint rotation ``q_BCSp_BCSc`` (child segment in parent segment, both BCS parallel
to VCS in the neutral pose: x anterior, y left, z up) is re-expressed in ISB axis names
(X anterior, Y proximal, Z right) and decomposed with the sequence of each joint. Left
joints are first mirrored through the sagittal plane so that every sign means the same
anatomical motion on both sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..rotations import as_euler

__all__ = ["JointDef", "JOINTS", "joint_angles", "joint_for_child", "dof_names", "vector_map"]


@dataclass(frozen=True)
class JointDef:
    """How one joint is decomposed.

    Attributes
    ----------
    name : str
        Side-free joint name (``"shoulder"``).
    parent_kind, child_kind : str
        Segment kinds it connects (the shoulder is humerothoracic: chest → upper arm).
    sequence : str
        Intrinsic Euler sequence in the joint's axis names.
    axes : numpy.ndarray, shape (3, 3)
        Rows: the joint's X, Y, Z axes in BCS coordinates.
    dofs : tuple of (str, int, float)
        ``(dof name, index in the decomposition, sign)``.
    """

    name: str
    parent_kind: str
    child_kind: str
    sequence: str
    axes: NDArray[np.float64]
    dofs: tuple[tuple[str, int, float], ...]


# ISB axis names in BCS coordinates: X = x (anterior), Y = z (up), Z = -y (right).
_ISB = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
# The hand's anatomical axes in the neutral pose (palm medial, thumb forward):
# X' palmar = +y (medial for the right hand), Y' proximal = +z, Z' thumb side = +x.
_HAND = np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]])

# Decomposition index: the Euler angles come in the order of the sequence letters.
JOINTS: dict[str, JointDef] = {
    j.name: j
    for j in [
        JointDef("shoulder", "chest", "upper_arm", "ZXY", _ISB,
                 (("flexion", 0, 1.0), ("abduction", 1, -1.0), ("rotation", 2, 1.0))),
        JointDef("elbow", "upper_arm", "forearm", "ZXY", _ISB,
                 (("flexion", 0, 1.0), ("pronation", 2, 1.0))),
        JointDef("wrist", "forearm", "hand", "ZYX", _HAND,
                 (("flexion", 0, 1.0), ("deviation", 2, 1.0))),
        JointDef("hip", "pelvis", "thigh", "ZXY", _ISB,
                 (("flexion", 0, 1.0), ("abduction", 1, -1.0), ("rotation", 2, 1.0))),
        JointDef("knee", "thigh", "shank", "ZXY", _ISB,
                 (("flexion", 0, -1.0), ("abduction", 1, 1.0), ("rotation", 2, 1.0))),
        JointDef("ankle", "shank", "foot", "ZXY", _ISB,
                 (("flexion", 0, 1.0), ("inversion", 1, 1.0), ("rotation", 2, 1.0))),
        JointDef("trunk", "pelvis", "chest", "ZXY", _ISB,
                 (("flexion", 0, -1.0), ("lateral_bending", 1, 1.0), ("rotation", 2, 1.0))),
        JointDef("neck", "chest", "head", "ZXY", _ISB,
                 (("flexion", 0, -1.0), ("lateral_bending", 1, 1.0), ("rotation", 2, 1.0))),
    ]
}

_MIRROR = np.diag([1.0, -1.0, 1.0])  # reflection through the sagittal plane (y -> -y)


def vector_map(joint: str, side: str) -> NDArray[np.float64]:
    """3×3 map B with ``q_joint_axes = [w, B @ v]`` for ``q_BCSp_BCSc = [w, v]``.

    Re-expressing a rotation in other axes, ``R' = A R Aᵀ`` with A proper, rotates the
    quaternion's vector part by A. The sagittal mirror M (a reflection) turns
    ``R(a, θ)`` into ``R(−M a, θ)``, i.e. the vector part becomes ``−M v``. Both are
    linear, so a joint's whole change of axes is one 3×3 matrix on the vector part.
    """
    A = JOINTS[joint].axes
    return A @ (-_MIRROR) if side == "left" else A.copy()


def joint_angles(q_BCSp_BCSc: ArrayLike, joint: str, side: str = "right") -> dict[str, NDArray[np.float64]]:
    """Decompose joint rotations into the named DOFs of ``docs/conventions.md``.

    Parameters
    ----------
    q_BCSp_BCSc : array_like, shape (..., 4)
        Orientation of the child segment in the parent segment.
    joint : str
        Key of :data:`JOINTS`.
    side : {"right", "left", ""}
        Side of the joint (``""`` for trunk and neck).

    Returns
    -------
    dict of str to numpy.ndarray
        ``{dof: angle_rad}`` with shape ``(...)`` each, e.g. ``{"flexion": ..., "abduction": ...}``.
    """
    if joint not in JOINTS:
        raise ValueError(f"unknown joint {joint!r}; expected one of {list(JOINTS)}")
    if side not in ("right", "left", ""):
        raise ValueError(f"side must be 'right', 'left' or '', got {side!r}")
    jd = JOINTS[joint]
    q = np.asarray(q_BCSp_BCSc, dtype=float)
    B = vector_map(joint, side)
    qj = np.concatenate([q[..., :1], q[..., 1:] @ B.T], axis=-1)
    eul = as_euler(qj, jd.sequence)
    return {name: sign * eul[..., i] for name, i, sign in jd.dofs}


def joint_for_child(child_kind: str) -> JointDef | None:
    """The joint whose distal segment is of kind ``child_kind`` (``None`` if it has none)."""
    for j in JOINTS.values():
        if j.child_kind == child_kind:
            return j
    return None


def dof_names(joint: str, side: str) -> list[str]:
    """Column stems ``<side>_<joint>_<dof>`` of a joint (no side prefix for midline joints)."""
    prefix = f"{side}_" if side else ""
    return [f"{prefix}{joint}_{d}" for d, _, _ in JOINTS[joint].dofs]
