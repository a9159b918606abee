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

from ..io.packets import SensorPacket

__all__ = ["SensorPacket", "Source", "SourceStats"]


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
