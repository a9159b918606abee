"""Rotations: batched quaternion algebra, Euler sequences and rotation averages.

Conventions (see ``docs/conventions.md``): Hamilton product, scalar first
``[w, x, y, z]``, time first; ``q_A_B`` maps vectors from frame B to frame A.
"""

from .averaging import AxisMean, axis_mean, markley_mean, rotation_axes, spread_rad
from .euler import SEQUENCES, as_euler, from_euler
from .quaternion import (
    angle,
    angular_velocity_body,
    as_matrix,
    as_rotvec,
    canonical,
    conjugate,
    from_axis_angle,
    from_matrix,
    from_rotvec,
    identity,
    interpolate,
    multiply,
    normalize,
    relative,
    rotate,
    slerp,
)

__all__ = [
    "AxisMean", "axis_mean", "markley_mean", "rotation_axes", "spread_rad",
    "SEQUENCES", "as_euler", "from_euler",
    "angle", "angular_velocity_body", "as_matrix", "as_rotvec", "canonical", "conjugate",
    "from_axis_angle", "from_matrix", "from_rotvec", "identity", "interpolate", "multiply",
    "normalize", "relative", "rotate", "slerp",
]
