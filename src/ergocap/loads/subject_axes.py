"""Joint moments about the subject's own elbow and wrist axes (thesis 3.5 in the loads stage).

The Newton-Euler moments are about the ISB-style axes of each distal segment frame; the
reduced subject-specific arm (:class:`ergocap.kinematics.reduced_arm.ReducedArm`) knows
the subject's functional, non-orthogonal hinge axes. :func:`with_subject_axes` adds the
moments projected on those axes to a :class:`~ergocap.loads.LoadsResult`.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..rotations import as_matrix, conjugate, multiply
from .newton_euler import JOINT_AXES

__all__ = ["subject_axis_torques", "with_subject_axes"]

Array = NDArray[np.float64]


_LOADS_JOINTS = {"elbow": ("upper_arm", "forearm", ("flexion", "abduction", "pronation"),
                           (("flexion", "elbow_flexion", "parent"), ("pronation", "elbow_pronation", "child"))),
                 "wrist": ("forearm", "hand", ("flexion", "deviation", "pronation"),
                           (("flexion", "wrist_flexion", "parent"), ("deviation", "wrist_deviation", "child")))}


def subject_axis_torques(loads, kinematics, axes: Mapping[str, Array], side: str = "right") -> dict[str, Array]:
    """Joint moments about the subject's own elbow and wrist axes (thesis 3.5 in the loads stage).

    The loads stage (:mod:`ergocap.loads`) gives each joint's moment on three orthogonal
    named axes of the distal segment. A revolute joint's generalised force is the joint
    moment projected on its axis: ``τ_k = a_k · M``. The flexion axes are fixed in the
    proximal segment and turn into the distal frame with the joint rotation of each
    frame; the pronation and deviation axes are fixed in the distal segment.

    Parameters
    ----------
    loads : LoadsResult
        ``<side>_elbow_*_Nm`` and ``<side>_wrist_*_Nm`` columns.
    kinematics : KinematicsResult
        The segment orientations the loads came from.
    axes : mapping
        :attr:`ReducedArm.axes` (:func:`functional_axes`, from IMU or optical trials).
    side : {"right"}

    Returns
    -------
    dict
        ``<side>_<joint>_<dof>_subject_Nm`` → (N,).
    """
    return _project(loads, kinematics, axes, side, [loads.torques_Nm])[0]


def _project(loads, kinematics, axes: Mapping[str, Array], side: str, parts: list[Array]) -> list[dict[str, Array]]:
    """:func:`subject_axis_torques` of several (N, J) moment arrays with the columns of
    ``loads.names`` (the total and its external part): each joint rotation is made once."""
    if side != "right":
        raise InputError("subject axes: only the right arm is modelled")
    segs = list(kinematics.segments)
    names = list(loads.names)
    out: list[dict[str, Array]] = [{} for _ in parts]
    for joint, (parent, child, named, dofs) in _LOADS_JOINTS.items():
        cols = [f"{side}_{joint}_{n}_Nm" for n in named]
        if not all(c in names for c in cols) or f"{side}_{parent}" not in segs or f"{side}_{child}" not in segs:
            continue
        basis = np.array([dict(JOINT_AXES[joint])[n] for n in named])  # rows: named axes in the distal BCS
        idx = [names.index(c) for c in cols]
        q = multiply(conjugate(kinematics.q_VCS_BCS[:, segs.index(f"{side}_{parent}")]),
                     kinematics.q_VCS_BCS[:, segs.index(f"{side}_{child}")])
        R = as_matrix(q)  # R_parent_child
        for dof, key, fixed in dofs:
            a = np.asarray(axes[key], float)
            a_child = np.einsum("nji,j->ni", R, a) if fixed == "parent" else np.broadcast_to(a, (R.shape[0], 3))
            for o, tq in zip(out, parts):
                M = tq[:, idx] @ basis  # moment vector, distal BCS
                o[f"{side}_{joint}_{dof}_subject_Nm"] = np.einsum("ni,ni->n", a_child, M)
    return out


def with_subject_axes(loads, kinematics, arm: Any):
    """A copy of a LoadsResult with the :func:`subject_axis_torques` columns appended."""
    from dataclasses import replace

    ext = loads.external_torques_Nm
    # The projection is linear: the external part of a subject-axis moment is the projection
    # of the external part (keeps total = external + own weight and motion).
    projected = _project(loads, kinematics, arm.axes, arm.side,
                         [loads.torques_Nm] + ([ext] if ext is not None else []))
    extra = projected[0]
    if not extra:
        raise InputError("subject axes: the loads have no elbow/wrist moments of the right arm")
    names = tuple(loads.names) + tuple(extra)
    tq = np.concatenate([loads.torques_Nm, np.stack(list(extra.values()), axis=1)], axis=1)
    if ext is not None:
        ext = np.concatenate([ext, np.stack([projected[1][k] for k in extra], axis=1)], axis=1)
    notes = list(loads.notes) + [f"moments about the subject's functional elbow and wrist axes "
                                 f"({', '.join(extra)}): {arm.source.get('functional', 'reduced arm')}"]
    return replace(loads, names=names, torques_Nm=tq, external_torques_Nm=ext, notes=notes)
