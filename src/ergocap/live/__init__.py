"""Live monitoring: sources, the per-frame pipeline, warnings, recording and the service."""

from .types import SensorPacket, Source, SourceStats

__all__ = ["SensorPacket", "Source", "SourceStats"]
