"""IMU calibration (thesis ch. 1): sensor error model, calibration artifact and fits.

* :mod:`.error_model` — :class:`SensorErrorModel` (scale, bias, non-orthogonality, Eq. 3-4, 10).
* :mod:`.artifact` — :class:`ImuCalibration`, the versioned JSON artifact, and its ``apply``.
* :mod:`.static` — 6-position (Ferraris) accelerometer + gyroscope calibration (Eq. 12-13).
* :mod:`.magnetometer` — hard/soft-iron ellipsoid fit (1.1.3).
* ``pendulum*`` / ``dynamic*`` — pendulum model and dynamic calibration (1.5-1.7).
"""

from .artifact import FORMAT, INSTRUMENTS, VERSION, ImuCalibration, InstrumentCalibration, normalize_unit, recording_unit
from .error_model import SensorErrorModel, T_inverse, T_matrix
from .dynamic import DynamicCalibrationResult, PendulumTrial, calibrate_pendulum, simulate_trial
from .pendulum import PendulumConfig, PendulumParams, composite_pendulum, load_pendulum_config, simulate_motion
from .pendulum_identify import PendulumIdentification, identify_pendulum

__all__ = [
    "SensorErrorModel", "T_inverse", "T_matrix",
    "ImuCalibration", "InstrumentCalibration", "FORMAT", "VERSION", "INSTRUMENTS", "normalize_unit", "recording_unit",
    "PendulumConfig", "PendulumParams", "composite_pendulum", "load_pendulum_config", "simulate_motion",
    "PendulumIdentification", "identify_pendulum",
    "DynamicCalibrationResult", "PendulumTrial", "calibrate_pendulum", "simulate_trial",
]
