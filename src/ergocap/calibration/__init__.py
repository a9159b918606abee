"""Sensor-to-segment calibration (thesis ch. 2.2.2-2.3.1): VCS, static poses, functional axes."""

from .artifact import FORMAT, VERSION, BodyCalibration, SegmentCalibration
from .domain import (
    HEADING_METHODS, CalibrationDomain, HeadingMethod, HeadingSpec, HeadingStream, check_domain, heading_method,
    heading_stream, prepare, register_heading_method, suit_heading,
)
from .sensor_to_segment import (
    MAX_AXES_DISAGREEMENT_DEG,
    MAX_FUNCTIONAL_CHANGE_DEG,
    MOVEMENTS,
    POSES,
    TABLE5_VARIANTS,
    Movement,
    axis_in_segment,
    calibrate,
    correct_heading,
    cpose_angle_rad,
    estimate_vcs,
    functional_axis,
    functional_warnings,
    mean_static,
    pose_orientation,
    refine_functional,
    static_pose,
)

__all__ = [
    "FORMAT", "VERSION", "BodyCalibration", "SegmentCalibration", "MAX_AXES_DISAGREEMENT_DEG", "MAX_FUNCTIONAL_CHANGE_DEG",
    "MOVEMENTS", "POSES", "TABLE5_VARIANTS", "Movement", "axis_in_segment", "calibrate", "correct_heading",
    "cpose_angle_rad", "estimate_vcs", "functional_axis", "functional_warnings", "mean_static",
    "pose_orientation", "refine_functional", "static_pose", "HEADING_METHODS", "CalibrationDomain", "HeadingMethod",
    "HeadingSpec", "HeadingStream", "check_domain", "heading_method", "heading_stream", "prepare",
    "register_heading_method", "suit_heading",
]

from .heading import HEADING_ALIGNMENTS, HeadingAlignment, align_headings  # noqa: E402

__all__ += ["HEADING_ALIGNMENTS", "HeadingAlignment", "align_headings"]
