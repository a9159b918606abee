"""Muscle activity without AnyBody (thesis 3.2-3.3): static optimisation on an open model, %MVC into OCRA.

Public API
----------
- :func:`load_model` (``"myoarm"`` or an ``.osim``), :func:`read_motion`, :func:`muscle_activity`
  → :class:`MuscleActivity` (activations, reserves, %MVC per joint);
- :func:`force_multiplier_from_muscles`: kinematics → OCRA force multiplier per limb
  (:class:`MuscleForce`), what ``assess --muscles`` calls; :func:`muscles_html`, its report section;
- the parts: :class:`StaticOptimizationConfig`, :func:`solve_frame`, :func:`solve_motion`,
  :class:`MuscleModel`, :class:`MyoArm` (MuJoCo + myo-sim), :class:`OpenSimModel` (opensim),
  :func:`force_from_activity`, :func:`sensitivity` (thesis 3.3.4).
"""

from .activity import MuscleActivity, solve_motion
from .force_multiplier import MuscleForce, force_from_activity
from .model import ExternalLoad, MuscleModel
from .motion import CoordinateMotion, read_motion, smooth_derivatives
from .pipeline import force_multiplier_from_muscles, hand_loads, load_model, muscle_activity
from .report import muscles_html
from .sensitivity import SensitivityResult, sensitivity
from .solver import FrameSolution, MomentProblem, StaticOptimizationConfig, solve_frame

__all__ = [
    "MuscleActivity", "solve_motion", "MuscleForce", "force_from_activity", "ExternalLoad", "MuscleModel",
    "CoordinateMotion", "read_motion", "smooth_derivatives", "force_multiplier_from_muscles", "hand_loads",
    "load_model", "muscle_activity", "muscles_html", "FrameSolution", "MomentProblem", "StaticOptimizationConfig",
    "solve_frame", "MyoArm", "OpenSimModel", "SensitivityResult", "sensitivity",
]


def __getattr__(name: str):
    # The engines are optional extras: import them only when asked for.
    if name == "MyoArm":
        from .myoarm import MyoArm

        return MyoArm
    if name == "OpenSimModel":
        from .opensim_model import OpenSimModel

        return OpenSimModel
    raise AttributeError(name)
