"""The only place the cobot stage touches the live package: a pipeline, a packet, a service.

Frames are read by :func:`ergocap.robot.human_stream.human_sample_from_frame`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["make_pipeline", "make_packet", "make_service"]


def make_pipeline(suit: Any, body: Any, calibration: Any, rate_hz: float) -> Any:
    """A live pipeline (``push(packet) -> frames``, ``point_names``, ``bones``) with a fixed calibration."""
    from ..live.config import LiveConfig
    from ..live.engine import LivePipeline

    return LivePipeline(suit, body, calibration, LiveConfig(rate_hz=rate_hz))


def make_packet(worker: str, sample_time_s: float, arrival_time_s: float, sensors: tuple[str, ...],
                quat: np.ndarray, counter: int) -> Any:
    """One suit frame as the live sources deliver it."""
    from ..io.packets import SensorPacket

    return SensorPacket(worker=worker, sample_time_s=sample_time_s, arrival_time_s=arrival_time_s, sensors=sensors,
                        quat=quat, counter=counter)


def make_service(suit: Path, source: str, calibration: Path, height_m: float | None = None) -> Any:
    """The live service of ``ergocap serve`` (``on_frames`` hook, ``start``/``stop``, ``source_done``)."""
    from ..service.live_service import LiveService
    from ..service.settings import ServiceSettings

    return LiveService(ServiceSettings(suit=suit, source=source, calibration=calibration, height_m=height_m))
