"""The contract between live sources and the live pipeline.

A *source* (file replay, Xsens MVN UDP, Motion SDK TCP, LSL, simulated suit) turns
whatever arrives on the wire into :class:`SensorPacket` objects, one per sensor sample
or per suit frame, stamped with their arrival time. The pipeline groups packets of one
worker into frames, runs the same stage code as the batch path, and records every
packet as it arrives. Sources know nothing of calibration or scores; the pipeline knows
nothing of sockets.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import AsyncIterator, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["SensorPacket", "Source", "SourceStats"]


@dataclass
class SensorPacket:
    """Samples of one worker's suit at one sample instant, as received.

    Attributes
    ----------
    worker : str
        Worker (suit / avatar) id; several workers may share one source.
    sample_time_s : float
        Time stamp of the sample on the sender's clock (seconds).
    arrival_time_s : float
        ``time.monotonic()`` when the bytes were received.
    sensors : tuple of str
        Sensor ids (or segment names for segment-level streams such as MVN).
    quat : numpy.ndarray, shape (S, 4)
        ``q_ECS_TRF`` (or ``q_ECS_BCS`` when ``segment_level``) per sensor; may contain
        NaN or non-unit rows exactly as received — the pipeline validates them.
    counter : int or None
        Sender's sample counter, for loss / reorder / duplicate detection.
    acc, gyr : numpy.ndarray, shape (S, 3), optional
    segment_level : bool
        True when orientations are of body segments already calibrated by the sender
        (MVN): the pipeline skips sensor-to-segment calibration for them.
    raw : bytes or None
        The received payload, kept for the append-only recording.
    """

    worker: str
    sample_time_s: float
    arrival_time_s: float
    sensors: tuple[str, ...]
    quat: NDArray[np.float64]
    counter: int | None = None
    acc: NDArray[np.float64] | None = None
    gyr: NDArray[np.float64] | None = None
    segment_level: bool = False
    raw: bytes | None = None


@dataclass
class SourceStats:
    """Counters every source keeps (exported on ``/metrics``)."""

    received: int = 0
    dropped_oversize: int = 0
    dropped_malformed: int = 0
    dropped_unknown_sensor: int = 0
    extra: dict[str, int] = field(default_factory=dict)


class Source(Protocol):
    """What the pipeline needs from a source.

    A source may also offer ``batches()``: an async iterator of ``(packets, quat)``
    bursts, ``quat`` being the packets' quaternions stacked ``(B, S, 4)`` or None. The
    service then ingests each burst in one pass (:meth:`LivePipeline.ingest_many`) and
    processes it without a further trip round the event loop; every
    :class:`~ergocap.live.sources.QueueSource` has it.
    """

    stats: SourceStats

    def packets(self) -> AsyncIterator[SensorPacket]:
        """Yield packets as they arrive until the source ends or is closed."""
        ...

    async def close(self) -> None:
        """Stop receiving and release sockets / files."""
        ...
