"""What the heading stage tells about its evidence: per-sample flags and warnings with time spans.

A correction is applied only where its evidence holds; where it does not, the output says
so (:class:`HeadingFlag` per sample and sensor) and a :class:`HeadingWarning` names the
sensor, the time span and the reason, so that a report or dashboard can show "no
trustworthy heading for the right forearm from 12.3 to 18.0 s: magnetic field 35 % weaker
than the trunk sensor's" instead of a silently worse joint angle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntFlag
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..io.jsonable import jsonable

__all__ = ["HeadingFlag", "HeadingWarning", "HeadingReport", "SpanTracker"]


class HeadingFlag(IntFlag):
    """Per-sample, per-sensor evidence flags (``uint16`` arrays of shape ``(N, S)``)."""

    #: The sample's magnetometer reading entered the sensor's field estimate.
    MAG_ACCEPTED = 1
    #: The reading disagreed with the sensor's constant-field model (a local disturbance)
    #: and was left out.
    MAG_REJECTED = 2
    #: The output carries a heading correction supported by current evidence.
    CORRECTED = 4
    #: The output carries the last trusted correction; current evidence does not hold.
    HELD = 8
    #: No trustworthy evidence so far: the output is the sensor's own fusion frame.
    NO_EVIDENCE = 16
    #: The sensor's field (strength or dip) differs from the reference's: its
    #: magnetometer cannot tell the heading of the common frame.
    FIELD_INCONSISTENT = 32
    #: A joint constraint contributed to the correction applied to this sample.
    CONSTRAINT = 64
    #: This sensor is the reference: its orientation is passed through unchanged.
    REFERENCE = 128
    #: The orientation sample is a gap (NaN in, NaN out).
    GAP = 256


@dataclass(frozen=True)
class HeadingWarning:
    """No trustworthy heading evidence for one sensor over one time span.

    Attributes
    ----------
    sensor : str
        Segment name (or sensor id when the sensor has no segment).
    start_s, end_s : float
        First and last sample time of the span (recording clock).
    reason : str
        What was missing, in words a user can act on.
    """

    sensor: str
    start_s: float
    end_s: float
    reason: str

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return {"sensor": self.sensor, "start_s": self.start_s, "end_s": self.end_s, "reason": self.reason}

    def __str__(self) -> str:
        return f"{self.sensor}: {self.start_s:.2f}-{self.end_s:.2f} s: {self.reason}"


@dataclass
class HeadingReport:
    """Summary of one heading run (batch) or of the run so far (online).

    Attributes
    ----------
    method : str
    frame : str
        Earth frame of the output orientations (``"common:<segment>"``).
    offsets_deg : dict of str to float
        Last correction per sensor (heading of the sensor's fusion frame in the common
        frame); NaN where none was ever trusted.
    accepted_fraction : dict of str to float
        Fraction of samples whose magnetometer reading was used.
    warnings : list of HeadingWarning
    details : dict
        Method-specific figures (field strength, dip, hard-iron offsets, constraint ratings).
    """

    method: str
    frame: str
    offsets_deg: dict[str, float] = field(default_factory=dict)
    accepted_fraction: dict[str, float] = field(default_factory=dict)
    warnings: list[HeadingWarning] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (stored in ``Recording.source["heading"]``)."""
        return jsonable({
            "method": self.method, "frame": self.frame, "offsets_deg": self.offsets_deg,
            "accepted_fraction": self.accepted_fraction, "warnings": [w.to_dict() for w in self.warnings],
            "details": self.details,
        })


class SpanTracker:
    """Turns per-sample "evidence missing" masks, arriving block by block, into time spans.

    A span opens at the first sample without evidence and closes at the next sample with
    evidence; spans shorter than ``min_s`` are dropped (a single rejected sample is not
    worth a warning). The reason of a span is the one of its last sample (at the start of
    a recording every sensor lacks data; what follows says why it stayed without).
    """

    def __init__(self, names: tuple[str, ...], min_s: float) -> None:
        self.names = names
        self.min_s = float(min_s)
        self._open: list[tuple[float, float, str] | None] = [None] * len(names)
        self.closed: list[HeadingWarning] = []

    def feed(self, time_s: NDArray[np.float64], missing: NDArray[np.bool_], reasons: list[list[str]]) -> None:
        """Add a block: ``missing`` (n, S); ``reasons[j]`` one string per sample of sensor j (used where missing)."""
        for j in range(missing.shape[1]):
            col = missing[:, j]
            if not col.any() and self._open[j] is None:
                continue
            # Run boundaries within the block (cheap: a handful of runs per block).
            d = np.diff(np.concatenate([[0], col.astype(np.int8), [0]]))
            starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
            if self._open[j] is not None and (len(starts) == 0 or starts[0] != 0):
                # The open span ended before this block's first sample.
                self._close(j)
            for a, b in zip(starts, stops):
                if a == 0 and self._open[j] is not None:
                    t0 = self._open[j][0]
                else:
                    if self._open[j] is not None:
                        self._close(j)
                    t0 = float(time_s[a])
                self._open[j] = (t0, float(time_s[b - 1]), reasons[j][b - 1])
                if b < len(col):
                    self._close(j)

    def _close(self, j: int) -> None:
        span = self._open[j]
        self._open[j] = None
        if span is not None and span[1] - span[0] >= self.min_s:
            self.closed.append(HeadingWarning(self.names[j], span[0], span[1], span[2]))

    def warnings(self) -> list[HeadingWarning]:
        """Closed spans plus the ones still open (reported up to their last sample)."""
        out = list(self.closed)
        for j, span in enumerate(self._open):
            if span is not None and span[1] - span[0] >= self.min_s:
                out.append(HeadingWarning(self.names[j], span[0], span[1], span[2]))
        return sorted(out, key=lambda w: (w.start_s, w.sensor))
