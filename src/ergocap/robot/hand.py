"""The operator's hand on the handle as a spring-damper: the wrench a firm grip applies.

The simulation applies it to the plant (the operator holds the handle still); the
libfranka client can add it to the command as a virtual hand (``--hand-stiffness``) when
no operator holds the robot, e.g. against franka-sim, so that the end effector is held
as in the thesis's test while the null-space torque acts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Grip", "rotvec"]

Array = NDArray[np.float64]


def rotvec(R: Array) -> Array:
    """Rotation vector (axis · angle, rad) of a rotation matrix."""
    c = min(max((float(np.trace(R)) - 1.0) / 2.0, -1.0), 1.0)
    a = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return 0.5 * v if a < 1e-6 else v * (a / (2.0 * math.sin(a)))


@dataclass(frozen=True)
class Grip:
    """Stiffness and damping of the grip (translational N/m, N·s/m; rotational N·m/rad, N·m·s/rad)."""

    stiffness_N_m: float = 600.0
    damping_Ns_m: float = 40.0
    rot_stiffness_Nm_rad: float = 15.0
    rot_damping_Nms_rad: float = 1.0

    def wrench(self, p: Array, R: Array, v: Array, w: Array, p_star: Array, R_star: Array) -> tuple[Array, Array, Array]:
        """``(force (3,), torque (3,), rotation error (3,))`` pulling the grasp at ``p, R`` to ``p_star, R_star``."""
        err = rotvec(R_star @ R.T)
        F = self.stiffness_N_m * (p_star - p) - self.damping_Ns_m * v
        T = self.rot_stiffness_Nm_rad * err - self.rot_damping_Nms_rad * w
        return F, T, err
