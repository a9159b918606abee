"""Heading stage: one earth frame for every IMU of a recording, estimated from the data.

Sensors that fuse on their own report in earth frames turned against each other about
the vertical; ergocap's joint rotation (thesis Eq. 14) needs them to share one. This
stage estimates, per recording and sensor, the heading of each fusion frame in the
reference sensor's, from the magnetometer (a constant-field model with hard-iron offsets,
gated against disturbances) and, where a body calibration gives joint axes, the
kinematic constraints of 1- and 2-DoF joints. It is online (:class:`HeadingEstimator`,
one ``update`` per block of frames); batch (:func:`estimate_headings`) is one update over
the whole recording. Output orientations are ``q_common_TRF`` in the frame tagged
``"common:<reference segment>"``.
"""

from .config import METHODS, HeadingConfig
from .estimator import HeadingBlock, HeadingEstimator, HeadingResult, estimate_headings, estimate_headings_offline, frame_tag
from .prior import MagnetometerPrior, SensorPrior, fit_magnetometer_prior
from .report import HeadingFlag, HeadingReport, HeadingWarning

__all__ = [
    "METHODS", "HeadingConfig", "HeadingBlock", "HeadingEstimator", "HeadingResult", "estimate_headings", "estimate_headings_offline", "frame_tag",
    "MagnetometerPrior", "SensorPrior", "fit_magnetometer_prior", "HeadingFlag", "HeadingReport", "HeadingWarning",
]

from .session import apply_heading, headings_for_calibration  # noqa: E402

__all__ += ["apply_heading", "headings_for_calibration"]
