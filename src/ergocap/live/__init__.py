"""Live monitoring: sources, the per-frame engine, its stages, warnings and the recorder.

Modules by concern, in data-flow order: ``sources/`` (wire formats → packets),
``worker`` (per-worker order, assembly, coverage), ``engine`` (:class:`LivePipeline`:
heading, kinematics, exposure, stages per tick), ``exposure`` (posture zones),
``loads_stage``, ``scores`` (RULA/REBA), ``ocra_stage``, ``calibration`` (live
calibration), ``alerts`` (warning rules and sinks), ``recorder`` (append-only files).
The HTTP service and dashboard are :mod:`ergocap.service`; the engine is built with the
batch stages by :meth:`ergocap.pipeline.Pipeline.live`.

Each name is imported from its module on first use (:mod:`ergocap._lazy`): ``LiveConfig`` alone does
not import the engine and its stages.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "..io.packets": ("SensorPacket",),
    ".calibration": ("CalibrationSession", "CalibrationStep", "calibration_quality", "default_calibration_steps"),
    ".config": ("LiveConfig",),
    ".engine": ("LivePipeline", "identity_calibration", "skeleton_bones"),
    ".exposure": ("DEFAULT_ZONES", "Exposure", "ExposureModel", "ZoneSpec", "default_zones", "exposure_batch"),
    ".frames": ("FrameResult", "PipelineStats"),
    ".loads_stage": ("LoadsSettings", "LoadsStage"),
    ".ocra_stage": ("OcraStage",),
    ".scores": ("IndexScoreStage", "default_score_stages"),
    ".types": ("Source", "SourceStats"),
})

if TYPE_CHECKING:  # the same names, for type checkers and tests/architecture
    from ..io.packets import SensorPacket
    from .calibration import CalibrationSession, CalibrationStep, calibration_quality, default_calibration_steps
    from .config import LiveConfig
    from .engine import LivePipeline, identity_calibration, skeleton_bones
    from .exposure import DEFAULT_ZONES, Exposure, ExposureModel, ZoneSpec, default_zones, exposure_batch
    from .frames import FrameResult, PipelineStats
    from .loads_stage import LoadsSettings, LoadsStage
    from .ocra_stage import OcraStage
    from .scores import IndexScoreStage, default_score_stages
    from .types import Source, SourceStats
