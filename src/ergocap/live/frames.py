"""What the live engine produces per frame, and the counters it keeps."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..frames import EarthFrame

__all__ = ["FrameResult", "PipelineStats", "validate_quats"]

Array = NDArray[np.float64]


@dataclass(slots=True)
class FrameResult:
    """One processed frame of one worker.

    Attributes
    ----------
    worker : str
    counter : int
        Frame counter in the worker's epoch (sender's counter, or derived from time).
    sample_time_s, arrival_time_s, done_time_s : float
        Sender time stamp; ``time.monotonic()`` of the (last) packet's arrival and at the
        end of processing (the latency is their difference).
    valid : numpy.ndarray of bool, shape (K,)
        Segments whose quaternion passed validation.
    q_in : numpy.ndarray, shape (K, 4)
        The orientations as received, in segment order: ``q_ECS_X`` with X =
        :attr:`body_frame` and ECS each sensor's own fusion frame; NaN where invalid.
    body_frame : str
        ``"TRF"`` (IMU orientations) or ``"BCS"`` (a segment-level stream, calibrated by
        the sender): what X is in ``q_in`` and ``q_ECS``.
    late : bool
        A late frame (filled a missing span): counted in the exposure, not "current".
    all_valid : bool
        ``valid.all()``, computed once (the per-frame bookkeeping reads it).
    q_ECS : numpy.ndarray (K, 4) or None
        ``q_in`` in the calibration's earth frame :attr:`earth` (the heading method's
        output; ``q_in`` itself when the method keeps the recorded frames). None until
        the frame is processed.
    earth : EarthFrame or None
        Frame of ``q_ECS``.
    q_VCS_BCS : numpy.ndarray (K, 4) or None
        None while the worker has no calibration.
    angles_rad : numpy.ndarray (D,) or None
    positions_m : numpy.ndarray (P, 3) or None
    scores : dict
        Per-frame scores from the stages (empty without them).
    acc_TRF, gyr_TRF, mag_TRF : numpy.ndarray (K, 3) or None
        Raw samples in segment order, when the packets had them (a heading re-fusion
        reads all three; the loads stage rotates the gyroscope into each BCS).
    torques_Nm : numpy.ndarray (J,) or None
        Joint moments from the loads stage (``LoadsStage.names`` order).
    torques_external_Nm : numpy.ndarray (J,) or None
        Their part due to the external wrench alone (the rest is the arm's own weight and motion).
    """

    worker: str
    counter: int
    sample_time_s: float
    arrival_time_s: float
    valid: NDArray[np.bool_]
    q_in: Array
    late: bool = False
    all_valid: bool = True
    body_frame: str = "TRF"
    done_time_s: float = 0.0
    q_ECS: Array | None = None
    earth: EarthFrame | None = None
    q_VCS_BCS: Array | None = None
    angles_rad: Array | None = None
    positions_m: Array | None = None
    scores: dict[str, float] = field(default_factory=dict)
    acc_TRF: Array | None = None
    gyr_TRF: Array | None = None
    mag_TRF: Array | None = None
    torques_Nm: Array | None = None
    torques_external_Nm: Array | None = None


@dataclass
class PipelineStats:
    """Counters of the live engine (exported on ``/metrics``)."""

    packets: int = 0
    frames: int = 0
    frames_late: int = 0
    frames_lost: int = 0
    dropped_duplicate: int = 0
    dropped_late: int = 0
    dropped_malformed: int = 0
    dropped_unknown_sensor: int = 0
    dropped_frame_mismatch: int = 0
    quat_nan: int = 0
    quat_nonunit: int = 0
    counter_resets: int = 0
    counter_wraps: int = 0
    #: Packets whose counter was implausible (far ahead of the worker's stream and never
    #: confirmed by the counters after it: a garbage datagram), dropped.
    counter_rejected: int = 0
    #: Packets of workers outside the allow-list (``LiveConfig.workers``) or beyond
    #: ``LiveConfig.max_workers``, dropped before any state is made for them.
    dropped_unknown_worker: int = 0
    dropped_worker_limit: int = 0
    heading_gaps: int = 0

    @property
    def frames_dropped(self) -> int:
        """Frames received but not processed (duplicates, too late, malformed, wrong body frame,
        implausible counters, workers refused)."""
        return (self.dropped_duplicate + self.dropped_late + self.dropped_malformed + self.dropped_frame_mismatch
                + self.counter_rejected + self.dropped_unknown_worker + self.dropped_worker_limit)


def validate_quats(q: Array, tol: float) -> tuple[Array, Any, Any]:
    """Renormalise quaternion rows ``(..., 4)``; a NaN row or one whose norm is further than
    ``tol`` from 1 becomes NaN (a gap). Returns ``(q, NaN rows, non-unit rows)`` counted
    over the last-but-one axis, or ``(q, None, None)`` when every row is good.

    The norm is written out component by component so that one packet and a burst of
    packets give bit-identical results (no reduction whose order depends on the shape).
    """
    with np.errstate(over="ignore", invalid="ignore"):  # a 1e300 component: an infinite norm, a gap
        qq = q * q
        n = np.sqrt(qq[..., 0] + qq[..., 1] + qq[..., 2] + qq[..., 3])
    good = np.abs(n - 1.0) <= tol  # False for NaN too
    if good.all():
        return q / n[..., None], None, None
    finite = np.isfinite(n)
    return (q / np.where(good, n, np.nan)[..., None], (~finite).sum(axis=-1), (finite & ~good).sum(axis=-1))
