"""Sensor-to-segment calibration (thesis ch. 2.2.2-2.3.1): VCS, static poses, functional axes.

Each name is imported from its module on first use (:mod:`ergocap._lazy`): the artifact and the heading
methods do not import the calibration procedures.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    ".artifact": ("FORMAT", "VERSION", "BodyCalibration", "SegmentCalibration"),
    ".domain": ("HEADING_METHODS", "CalibrationDomain", "HeadingMethod", "HeadingSpec", "HeadingStream",
                "check_domain", "heading_method", "heading_stream", "prepare", "register_heading_method",
                "suit_heading"),
    ".sensor_to_segment": ("HINGE_MODES", "MAX_AXES_DISAGREEMENT_DEG", "MAX_FUNCTIONAL_CHANGE_DEG",
                           "MAX_SECONDARY_TWIST_DEG", "MOVEMENTS", "POSES", "TABLE5_VARIANTS", "Movement",
                           "axis_in_segment", "calibrate", "correct_heading", "cpose_angle_rad", "estimate_vcs",
                           "functional_axis", "functional_warnings", "mean_static", "pose_orientation",
                           "refine_functional", "static_pose"),
    ".heading": ("HEADING_ALIGNMENTS", "HeadingAlignment", "align_headings"),
})

if TYPE_CHECKING:  # the same names, for type checkers and tests/architecture
    from .artifact import FORMAT, VERSION, BodyCalibration, SegmentCalibration
    from .domain import (
        HEADING_METHODS,
        CalibrationDomain,
        HeadingMethod,
        HeadingSpec,
        HeadingStream,
        check_domain,
        heading_method,
        heading_stream,
        prepare,
        register_heading_method,
        suit_heading,
    )
    from .heading import HEADING_ALIGNMENTS, HeadingAlignment, align_headings
    from .sensor_to_segment import (
        HINGE_MODES,
        MAX_AXES_DISAGREEMENT_DEG,
        MAX_FUNCTIONAL_CHANGE_DEG,
        MAX_SECONDARY_TWIST_DEG,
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
