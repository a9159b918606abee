"""Live monitoring: sources, the per-frame engine, its stages, warnings and the recorder.

Modules by concern, in data-flow order: ``sources/`` (wire formats → packets),
``worker`` (per-worker order, assembly, coverage), ``engine`` (:class:`LivePipeline`:
heading, kinematics, exposure, stages per tick), ``exposure`` (posture zones),
``loads_stage``, ``scores`` (RULA/REBA), ``ocra_stage``, ``calibration`` (live
calibration), ``alerts`` (warning rules and sinks), ``recorder`` (append-only files).
The HTTP service and dashboard are :mod:`ergocap.service`; the engine is built with the
batch stages by :meth:`ergocap.pipeline.Pipeline.live`.
"""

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

__all__ = [
    "SensorPacket", "Source", "SourceStats", "CalibrationSession", "CalibrationStep", "calibration_quality",
    "default_calibration_steps", "LiveConfig", "LivePipeline", "identity_calibration", "skeleton_bones",
    "DEFAULT_ZONES", "Exposure", "ExposureModel", "ZoneSpec", "default_zones", "exposure_batch", "FrameResult",
    "PipelineStats", "LoadsSettings", "LoadsStage", "OcraStage", "IndexScoreStage", "default_score_stages",
]
