"""The Franka Emika Panda of ``example-robot-data`` through pinocchio (thesis 4.3).

The URDF joint origins are Franka's modified-DH frame origins, so ``data.oMi`` of joints
2, 4 and 6 are the end points of the thesis's two robot segments. The finger joints are
locked (``nq = 7``). Everything the 1 kHz cycle reads is a *view* into pinocchio's own
buffers, cached once (``data.J``, the joint origins, the end-effector position): a cycle
is one ``computeJointJacobians`` call and no per-cycle allocation on the robot side.
"""

from __future__ import annotations

import os
import sys
import sysconfig
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError

__all__ = ["PandaModel", "panda_description_dir", "PANDA_JOINTS", "EE_FRAME", "ROBOT_SEGMENTS", "FINGER_JOINTS"]

Array = NDArray[np.float64]

PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
EE_FRAME = "panda_hand_tcp"
#: The thesis's robot segments (4.3): joint 2 → joint 4 origin and joint 4 → joint 6 origin.
ROBOT_SEGMENTS: tuple[tuple[str, int, int], ...] = (("joint2-joint4", 2, 4), ("joint4-joint6", 4, 6))

_REL = Path("cmeel.prefix") / "share" / "example-robot-data" / "robots" / "panda_description"


def panda_description_dir() -> Path:
    """Folder of the Panda description installed by ``pip install example-robot-data``.

    The package installs data only (no Python module), under ``<site>/cmeel.prefix``.

    Raises
    ------
    ConfigError
        If example-robot-data is not installed in this environment.
    """
    roots = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    roots += [p for p in sys.path if p.endswith("site-packages")]
    for r in roots:
        d = Path(r) / _REL
        if (d / "urdf" / "panda.urdf").is_file():
            return d
    raise ConfigError("the Panda model is not installed: pip install 'ergocap[cobot]' (example-robot-data), "
                      f"looked for {_REL}/urdf/panda.urdf under {roots[0]}")


class PandaModel:
    """Kinematics and dynamics of the Panda with its fingers locked.

    Parameters
    ----------
    urdf : path, optional
        The URDF (default: ``panda.urdf`` of example-robot-data).
    ee_frame : str
        End-effector frame of the task Jacobian (the handle sits on it).

    Attributes
    ----------
    model, data : pinocchio.Model, pinocchio.Data
    joint_names : tuple of str
    lower_rad, upper_rad, effort_Nm, velocity_rad_s : numpy.ndarray, shape (7,)
    J_world : numpy.ndarray, shape (6, 7)
        View of ``data.J`` (WORLD convention: linear rows are the velocity of the point at
        the world origin) after :meth:`update`.
    origins : dict of int to numpy.ndarray (3,)
        Views of the joint frame origins in RCS (joints 1-7).
    ee_position : numpy.ndarray, shape (3,)
        View of the end-effector frame position after :meth:`update`.
    ee_rotation : numpy.ndarray, shape (3, 3)
        View of its rotation (RCS from EE).
    """

    def __init__(self, urdf: str | os.PathLike[str] | None = None, ee_frame: str = EE_FRAME) -> None:
        try:
            import pinocchio as pin
        except ImportError as e:  # the extra is not installed
            raise ConfigError("the cobot stage needs pinocchio: pip install 'ergocap[cobot]'") from e
        self._pin = pin
        path = Path(urdf) if urdf is not None else panda_description_dir() / "urdf" / "panda.urdf"
        if not path.is_file():
            raise ConfigError(f"robot model {path} does not exist")
        full = pin.buildModelFromUrdf(str(path))
        lock = [full.getJointId(n) for n in FINGER_JOINTS if full.existJointName(n)]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        if self.model.nq != 7:
            raise ConfigError(f"robot model {path}: expected 7 arm joints once the fingers are locked, got nq={self.model.nq}")
        self.data = self.model.createData()
        self.urdf = path
        self.joint_names = tuple(self.model.names[i] for i in range(1, self.model.njoints))
        if not self.model.existFrame(ee_frame):
            raise ConfigError(f"robot model {path}: no frame {ee_frame!r}")
        self.ee_frame = ee_frame
        self.ee_frame_id = self.model.getFrameId(ee_frame)
        self.lower_rad = np.array(self.model.lowerPositionLimit, dtype=float)
        self.upper_rad = np.array(self.model.upperPositionLimit, dtype=float)
        self.effort_Nm = np.array(self.model.effortLimit, dtype=float)
        self.velocity_rad_s = np.array(self.model.velocityLimit, dtype=float)
        q0 = pin.neutral(self.model)
        pin.computeJointJacobians(self.model, self.data, q0)
        pin.updateFramePlacement(self.model, self.data, self.ee_frame_id)
        # Views into pinocchio's buffers: refreshed by every update(), never reallocated.
        self.J_world: Array = self.data.J
        self.origins: dict[int, Array] = {j: self.data.oMi[j].translation for j in range(1, 8)}
        self.ee_position: Array = self.data.oMf[self.ee_frame_id].translation
        self.ee_rotation: Array = self.data.oMf[self.ee_frame_id].rotation

    # -- per cycle --------------------------------------------------------------------------
    def update(self, q: Array) -> None:
        """Forward kinematics, the world Jacobian and the end-effector placement at ``q``."""
        pin = self._pin
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.ee_frame_id)

    def gravity(self, q: Array) -> Array:
        """Generalised gravity torques ``g(q)`` (N·m), a view valid until the next call."""
        return self._pin.computeGeneralizedGravity(self.model, self.data, q)

    def mass_matrix(self, q: Array) -> Array:
        """Joint-space inertia ``M(q)`` (7, 7), symmetric (a new array)."""
        M = self._pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle only

    def mass_matrix_inverse(self, q: Array) -> Array:
        """``M(q)⁻¹`` (7, 7), symmetric (a new array)."""
        Mi = self._pin.computeMinverse(self.model, self.data, q)
        return np.triu(Mi) + np.triu(Mi, 1).T

    # -- convenience (allocate; not for the 1 kHz path) -------------------------------------
    def ee_jacobian(self, q: Array) -> Array:
        """End-effector Jacobian (6, 7) in LOCAL_WORLD_ALIGNED: ``[v; ω]`` of the TCP in RCS axes."""
        pin = self._pin
        return np.array(pin.computeFrameJacobian(self.model, self.data, q, self.ee_frame_id, pin.LOCAL_WORLD_ALIGNED))

    def ee_pose(self, q: Array) -> tuple[Array, Array]:
        """``(position (3,), rotation (3, 3))`` of the end effector in RCS (copies)."""
        self.update(q)
        return self.ee_position.copy(), self.ee_rotation.copy()

    def segment_points(self, q: Array) -> Array:
        """Joint 2, 4 and 6 origins in RCS, shape (3, 3): the two thesis segments' end points."""
        self.update(q)
        return np.stack([self.origins[2], self.origins[4], self.origins[6]]).copy()

    def joint_origins(self, q: Array) -> Array:
        """Every joint origin (1-7) and the end effector in RCS, shape (8, 3) (drawing)."""
        self.update(q)
        return np.stack([self.origins[j] for j in range(1, 8)] + [self.ee_position]).copy()

    def point_jacobian(self, joint: int, q: Array | None = None) -> Array:
        """Translational Jacobian (3, 7) of joint ``joint``'s frame origin (an allocation)."""
        pin = self._pin
        if q is not None:
            self.update(q)
        return np.array(pin.getJointJacobian(self.model, self.data, joint, pin.LOCAL_WORLD_ALIGNED))[:3]

    def describe(self) -> dict[str, Any]:
        """Model provenance for artifacts and reports."""
        return {"urdf": str(self.urdf), "ee_frame": self.ee_frame, "joints": list(self.joint_names),
                "locked": list(FINGER_JOINTS), "segments": [s for s, _, _ in ROBOT_SEGMENTS]}
