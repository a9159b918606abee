"""One sample of a worker's suit as received: the contract between live sources, the
recorder, the recording reader and the live pipeline.

It lives in the I/O layer because the recorder's files hold exactly these and
:mod:`ergocap.io.live_recording` reads them back; the live pipeline builds on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["SensorPacket", "recording_packets"]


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
        ``q_ECS_X`` per sensor, X = :attr:`body_frame`: the IMU case (``q_ECS_TRF``), or
        the body segment (``q_ECS_BCS``) when ``segment_level``. It may hold NaN or
        non-unit rows exactly as received — the pipeline validates them.
    counter : int or None
        Sender's sample counter, for loss / reorder / duplicate detection.
    acc, gyr, mag : numpy.ndarray, shape (S, 3), optional
        Raw specific force (m/s²), angular rate (rad/s) and magnetic field (any unit) in
        TRF, when the source carries them (a heading re-fusion needs all three).
    segment_level : bool
        True when the orientations are of body segments already calibrated by the
        sender (MVN): the pipeline skips sensor-to-segment calibration for them.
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
    mag: NDArray[np.float64] | None = None

    @property
    def body_frame(self) -> str:
        """``"BCS"`` for segment-level packets, ``"TRF"`` for IMU packets (see :data:`ergocap.frames.BODY_FRAMES`)."""
        return "BCS" if self.segment_level else "TRF"


def recording_packets(rec: Any, worker: str = "w1", sensor_ids: Sequence[str] | None = None,
                      t0: float = 0.0) -> Iterator[SensorPacket]:
    """A :class:`~ergocap.io.recording.Recording` as whole-suit packets, one per sample.

    What a replay sends: orientations, the raw samples the take has, its counters
    (``packet_counter``, else the sample index) and ``segment_level`` as the take says.

    Parameters
    ----------
    rec : Recording
    worker : str
    sensor_ids : sequence of str, optional
        Ids to put in the packets (default the recording's).
    t0 : float
        Added to the arrival times (``arrival = t0 + time_s``); a replay sets its own.
    """
    ids = tuple(sensor_ids or rec.sensor_ids)
    counters = rec.packet_counter if rec.packet_counter is not None else range(rec.n_samples)
    seg = bool(rec.source.get("segment_level", False))
    pick = lambda a, i: None if a is None else a[i]  # noqa: E731
    for i, c in zip(range(rec.n_samples), counters):
        t = float(rec.time_s[i])
        yield SensorPacket(worker, t, t0 + t, ids, rec.quat[i], counter=int(c), acc=pick(rec.acc, i),
                           gyr=pick(rec.gyr, i), segment_level=seg, mag=pick(rec.mag, i))
