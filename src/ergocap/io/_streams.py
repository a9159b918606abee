"""One sensor's samples as read from one file, and their alignment into a :class:`Recording`.

Per-sensor files of one take differ in start and length, and lose packets. Every
sample gets an integer *tick* on the take's sample grid; files are then placed on the
common tick range (the intersection), and a tick that a file lacks is a NaN gap.

Ticks come from

- a packet counter shared by all sensors (Xsens Awinda: the station stamps one counter
  for the whole take), used directly; or
- device time stamps on a common clock (Movella DOT after "sync": ``SampleTimeFine``
  agrees between sensors, while each file's ``PacketCounter`` restarts at 0 or 1),
  which give each file's offset on the grid; within a file the packet counter (or,
  without one, the time stamps) gives the sample's place.
"""

from __future__ import annotations

import re

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .recording import InputError, Recording, check_rate

Array = NDArray[np.float64]

#: Sample rates Movella DOT and Xsens MTw can output; an estimated rate within 1 % of one
#: of these is taken to be it (the device clocks drift by tens of ppm, not percent).
#: A file's samples may spread over at most this many times their number on the sample
#: grid, plus this many seconds of gaps: a counter or time stamp beyond that is corrupt
#: (one PacketCounter cell of 20000000 in a 38-row file would make 2·10⁷ rows of gaps).
MAX_SPAN_FACTOR = 10
MAX_GAP_S = 600.0
#: Most samples (rows × sensors) a take may have on its grid (an 8-hour 17-IMU take at
#: 100 Hz has 4.9·10⁷).
MAX_GRID_SAMPLES = 100_000_000

STANDARD_RATES_HZ = (1.0, 4.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 75.0, 80.0, 100.0, 120.0, 200.0, 240.0, 400.0, 1000.0)


@dataclass
class Stream:
    """Samples of one sensor from one file, before alignment.

    ``counter`` and ``stamp_s`` are already unwrapped. ``extra`` holds per-sample arrays
    (first axis n) kept in the recording's ``source`` (original counters, time stamps).
    """

    sensor_id: str
    file: str
    quat: Array
    lines: NDArray[np.int64]
    acc: Array | None = None
    gyr: Array | None = None
    mag: Array | None = None
    counter: NDArray[np.int64] | None = None
    counter_shared: bool = False
    stamp_s: Array | None = None
    stamp_wrap_s: float | None = None
    rate_hz: float | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.quat.shape[0])


def unwrap(values: NDArray[np.int64], modulus: int) -> NDArray[np.int64]:
    """Undo wrap-around of an unsigned counter: add ``modulus`` after every big backward jump."""
    v = np.asarray(values, dtype=np.int64)
    if v.size < 2:
        return v
    jumps = np.diff(v) < -(modulus // 2)
    return v + modulus * np.concatenate([[0], np.cumsum(jumps)])


def counter_modulus(values: NDArray[np.int64]) -> int:
    """Wrap modulus of a counter of unknown width: 2**16 if it fits, else 2**32."""
    return 1 << 16 if values.size == 0 or int(values.max()) < (1 << 16) else 1 << 32


def estimate_rate(streams: list[Stream]) -> float:
    """Sample rate from the time stamps (per counter step if there is a counter)."""
    slopes = []
    for s in streams:
        if s.stamp_s is None or s.n < 2:
            continue
        steps = (s.counter[-1] - s.counter[0]) if s.counter is not None else s.n - 1
        if steps > 0 and s.stamp_s[-1] > s.stamp_s[0]:
            slopes.append((s.stamp_s[-1] - s.stamp_s[0]) / steps)
    if not slopes:
        raise InputError(
            f"{streams[0].file}: cannot tell the sample rate: no rate in the header and fewer than two time stamps"
        )
    rate = 1.0 / float(np.median(slopes))
    near = min(STANDARD_RATES_HZ, key=lambda r: abs(r - rate))
    rate = near if abs(near - rate) <= 0.01 * near else rate
    return check_rate(rate, f"{streams[0].file}: rate estimated from the time stamps")


def _check_increasing(ticks: NDArray[np.int64], s: Stream, what: str) -> None:
    d = np.diff(ticks)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise InputError(
            f"{s.file}: line {s.lines[i]}: {what} does not increase (sample {i} is at or before sample {i - 1}); "
            "expected one take per file in recording order"
        )


def _ticks(streams: list[Stream], rate_hz: float) -> tuple[list[NDArray[np.int64]], str]:
    """Integer grid position of every sample of every stream, and the method used."""
    if all(s.counter is not None and s.counter_shared for s in streams):
        cs = [s.counter for s in streams]
        if len(cs) > 1:
            # Counters of one take that straddle a wrap were unwrapped from different bases.
            mod = max(counter_modulus(c) for c in cs)
            lo = min(int(c[0]) for c in cs)
            cs = [c - mod if int(c[0]) - lo > mod // 2 else c for c in cs]
        for s, c in zip(streams, cs):
            _check_increasing(c, s, "packet counter")
        return cs, "packet_counter"
    if len(streams) == 1 and streams[0].counter is not None:
        s = streams[0]
        _check_increasing(s.counter, s, "packet counter")
        return [s.counter], "packet_counter"
    if all(s.stamp_s is not None for s in streams):
        period = 1.0 / rate_hz
        starts = [float(s.stamp_s[0]) for s in streams]
        lo = min(starts)
        # Files of one take that straddle a clock wrap were unwrapped from different bases.
        starts = [t - s.stamp_wrap_s if s.stamp_wrap_s and t - lo > s.stamp_wrap_s / 2 else t for s, t in zip(streams, starts)]
        t_ref = min(starts)
        out = []
        for s, t0 in zip(streams, starts):
            _check_increasing(s.stamp_s, s, "time stamp")
            offset = int(round((t0 - t_ref) / period))
            if s.counter is not None:
                _check_increasing(s.counter, s, "packet counter")
                within = s.counter - s.counter[0]
                # A counter that disagrees with the clock by half a sample is not this take's counter.
                drift = (s.stamp_s - s.stamp_s[0]) / period - within
                slope = (drift[-1] - drift[0]) / max(s.n - 1, 1)
                resid = np.abs(drift - slope * np.arange(s.n))
                if np.any(resid > 0.5):
                    i = int(np.argmax(resid > 0.5))
                    raise InputError(
                        f"{s.file}: line {s.lines[i]}: packet counter and time stamp disagree by "
                        f"{resid[i]:.2f} samples; expected both to advance together"
                    )
            else:
                # Fit the period to this file's clock: a few tens of ppm of drift would
                # otherwise move late samples by half a period after ~10^4 samples.
                span = float(s.stamp_s[-1] - s.stamp_s[0])
                steps = round(span / period)
                p = span / steps if steps > 0 else period
                within = np.round((s.stamp_s - s.stamp_s[0]) / p).astype(np.int64)
                _check_increasing(within, s, "time stamp (on the sample grid)")
            out.append(offset + within)
        return out, "time_stamp"
    if len(streams) == 1:
        return [np.arange(streams[0].n, dtype=np.int64)], "row"
    raise InputError(
        f"cannot align {[s.file for s in streams]}: they carry neither a shared packet counter nor time stamps"
    )


def _check_span(s: Stream, ticks: NDArray[np.int64], rate_hz: float) -> None:
    """Refuse a file whose samples spread over far more grid slots than it has samples."""
    if ticks.size < 2:
        return
    span = int(ticks[-1]) - int(ticks[0]) + 1
    if span <= MAX_SPAN_FACTOR * s.n + MAX_GAP_S * rate_hz:
        return
    i = int(np.argmax(np.diff(ticks))) + 1
    raise InputError(
        f"{s.file}: line {s.lines[i]}: the sample counter (or time stamp) jumps by {int(ticks[i] - ticks[i - 1])} "
        f"samples; {s.n} rows would span {span} samples at {rate_hz:g} Hz — a corrupt counter, not lost packets"
    )


def _place(values: np.ndarray, idx: NDArray[np.int64], keep: NDArray[np.bool_], n: int) -> np.ndarray:
    out = np.full((n,) + values.shape[1:], np.nan)
    out[idx[keep]] = values[keep]
    return out


def align(streams: list[Stream], fmt: str, ecs: str | None = None, source: dict[str, Any] | None = None) -> Recording:
    """Put streams on their common tick range and build the :class:`Recording`.

    Parameters
    ----------
    streams : list of Stream
        One per sensor, ids unique.
    fmt : str
        ``source["format"]``.
    ecs : str, optional
        Fusion earth frame convention, ``source["ecs"]``.
    source : dict, optional
        Further metadata merged into ``source``.

    Raises
    ------
    InputError
        If ids repeat, rates disagree, or the files do not overlap in time.
    """
    ids = [s.sensor_id for s in streams]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        files = [s.file for s in streams if s.sensor_id in dup]
        raise InputError(f"sensor id(s) {dup} appear in several files {files}; expected one file per sensor and take")
    rates = {s.rate_hz for s in streams if s.rate_hz is not None}
    if len(rates) > 1:
        raise InputError(f"files of one take disagree on the sample rate: {sorted(rates)} Hz in {[s.file for s in streams]}")
    rate = rates.pop() if rates else estimate_rate(streams)
    ticks, method = _ticks(streams, rate)
    for st, t in zip(streams, ticks):
        _check_span(st, t, rate)
    lo = max(int(t[0]) for t in ticks)
    hi = min(int(t[-1]) for t in ticks)
    if hi < lo:
        spans = {s.file: (int(t[0]), int(t[-1])) for s, t in zip(streams, ticks)}
        raise InputError(f"the files of this take do not overlap in time (sample ranges {spans})")
    n = hi - lo + 1
    if n * len(streams) > MAX_GRID_SAMPLES:
        raise InputError(f"{[s.file for s in streams]}: {n} samples × {len(streams)} sensors on the common grid, more "
                         f"than {MAX_GRID_SAMPLES}; refused")
    rows = []
    for t in ticks:
        idx = t - lo
        rows.append((idx, (idx >= 0) & (idx < n)))

    def stack(name: str) -> Array | None:
        arrs = [getattr(s, name) for s in streams]
        if all(a is None for a in arrs):
            return None
        cols = [
            _place(a, i, k, n) if a is not None else np.full((n, 3), np.nan) for a, (i, k) in zip(arrs, rows)
        ]
        return np.stack(cols, axis=1)

    quat = np.stack([_place(s.quat, i, k, n) for s, (i, k) in zip(streams, rows)], axis=1)
    src: dict[str, Any] = {"format": fmt, "files": [s.file for s in streams]}
    if ecs is not None:
        src["ecs"] = ecs
    src["alignment"] = method
    keys = list(dict.fromkeys(k for s in streams for k in s.extra))
    for key in keys:
        cols = []
        for s, (i, k) in zip(streams, rows):
            a = s.extra.get(key)
            if a is None:
                shape = next(x.extra[key].shape[1:] for x in streams if key in x.extra)
                a = np.full((s.n,) + shape, np.nan)
            cols.append(_place(np.asarray(a, dtype=float), i, k, n))
        src[key] = np.stack(cols, axis=1)
    metas = [s.meta for s in streams]
    for key in dict.fromkeys(k for m in metas for k in m):
        src[key] = [m.get(key) for m in metas]
    if source:
        src.update(source)
    counter = None
    if method == "packet_counter":
        counter = np.arange(lo, hi + 1, dtype=np.int64)
    return Recording(
        time_s=np.arange(n) / rate,
        sensor_ids=tuple(ids),
        quat=quat,
        rate_hz=float(rate),
        acc=stack("acc"),
        gyr=stack("gyr"),
        mag=stack("mag"),
        packet_counter=counter,
        source=src,
    )


def header_rate_hz(info: dict[str, str], key: str, where: str) -> float | None:
    """The sample rate of an export's header field (``"60Hz"``, ``"100.0Hz"``), None when absent.

    Raises
    ------
    InputError
        The field is there but does not start with a number.
    """
    if key not in info:
        return None
    m = re.match(r"\s*([0-9]+(?:\.[0-9]*)?)", info[key])
    if not m:
        raise InputError(f"{where}: header field {key!r}: expected a rate such as '60Hz', got {info[key]!r}")
    return check_rate(float(m.group(1)), f"{where}: header field {key!r}")
