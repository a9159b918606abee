"""In-memory types for one take: a multi-IMU :class:`Recording` and optical :class:`MarkerRecording`.

Arrays are time first. Orientations are ``q_ECS_TRF`` (the orientation of each IMU
case in the earth frame of its sensor fusion), ``[w, x, y, z]``. A sample that was not
received, or was received as NaN, is NaN in every array: it is a *gap*, never a number
(``Recording.valid`` tells which samples are real).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..frames import EarthFrame

__all__ = ["Recording", "MarkerRecording", "Gap", "InputError", "check_quaternions", "check_rate", "RATE_RANGE_HZ"]

Array = NDArray[np.float64]

#: Quaternions whose norm is further than this from 1 are rejected, not renormalised:
#: text exports round to ~1e-6, anything much larger is a wrong column or a corrupt row.
UNIT_NORM_TOLERANCE = 1e-2

#: Sample rates a reader accepts, Hz: wearable IMUs and optical systems run between a
#: few Hz and a few kHz; a rate outside this range is a corrupt header or counter (a
#: ``frameRate="1e12"`` would make every time stamp zero), refused, never rescaled.
RATE_RANGE_HZ = (0.01, 100_000.0)


def check_rate(rate_hz: float, where: str) -> float:
    """``rate_hz`` as a float if it is a plausible sample rate, else :class:`InputError` naming ``where``."""
    try:
        r = float(rate_hz)
    except (TypeError, ValueError):
        raise InputError(f"{where}: sample rate {rate_hz!r}: expected a number of Hz") from None
    lo, hi = RATE_RANGE_HZ
    if not lo <= r <= hi:
        raise InputError(f"{where}: sample rate {r:g} Hz: expected {lo:g} to {hi:g} Hz (a corrupt header or counter?)")
    return r


@dataclass(frozen=True)
class Gap:
    """A run of missing samples of one sensor: indices ``start`` (inclusive) to ``stop`` (exclusive)."""

    sensor: str
    start: int
    stop: int
    start_s: float
    stop_s: float


def check_quaternions(q: Array, where: str, first_line: int | None = None) -> Array:
    """Validate and renormalise quaternions read from a file.

    NaN rows stay NaN (gaps). Rows whose norm deviates from 1 by more than
    :data:`UNIT_NORM_TOLERANCE` raise :class:`InputError` naming ``where`` and the line.

    Parameters
    ----------
    q : numpy.ndarray, shape (N, 4) or (N, S, 4)
    where : str
        File and field description used in error messages.
    first_line : int, optional
        1-based file line of the first sample, to report the offending line number.

    Returns
    -------
    numpy.ndarray
        Unit quaternions (NaN where the input had NaN).
    """
    q = np.asarray(q, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.linalg.norm(q, axis=-1)
    # A row of finite numbers is judged even when its norm overflows (1e200 ...): only a
    # row with a NaN in it is a gap.
    bad = np.all(np.isfinite(q), axis=-1) & ~(np.abs(n - 1.0) <= UNIT_NORM_TOLERANCE)
    if np.any(bad):
        idx = int(np.argwhere(bad)[0][0])
        line = f"line {first_line + idx}" if first_line is not None else f"sample {idx}"
        raise InputError(
            f"{where}: {line}: quaternion norm {n.flat[np.argmax(bad.ravel())]:.4g}, expected a unit "
            f"quaternion [w, x, y, z] (norm 1 ± {UNIT_NORM_TOLERANCE})"
        )
    partial = ~np.all(np.isfinite(q), axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = q / n[..., None]
    out[partial] = np.nan
    return out


@dataclass
class Recording:
    """One take of S IMUs sampled on a common clock.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
        Sample times in seconds, increasing, starting at the take's first sample.
    sensor_ids : tuple of str
        One id per sensor (device id, or file-derived label).
    quat : numpy.ndarray, shape (N, S, 4)
        ``q_ECS_TRF`` per sample and sensor; NaN in gaps.
    rate_hz : float
        Nominal sample rate.
    acc, gyr, mag : numpy.ndarray, shape (N, S, 3), optional
        Accelerometer (m/s², specific force), gyroscope (rad/s) and magnetometer
        (unit in ``source["mag_unit"]``) in the sensor frame TRF.
    packet_counter : numpy.ndarray, shape (N,), optional
        Common packet counter after alignment.
    source : dict
        Free metadata: ``format``, ``files`` (one per sensor), original time stamps,
        anything a reader knows.
    earth : EarthFrame or None
        The earth frame ECS of ``quat`` (:mod:`ergocap.frames`): None as read from a
        sensor export (each sensor's own fusion frame, vertical as the suit's ``ecs``
        says); set by a heading method or a fusion that makes one frame shared.
    """

    time_s: Array
    sensor_ids: tuple[str, ...]
    quat: Array
    rate_hz: float
    acc: Array | None = None
    gyr: Array | None = None
    mag: Array | None = None
    packet_counter: NDArray[np.int64] | None = None
    source: dict[str, Any] = field(default_factory=dict)
    earth: EarthFrame | None = None

    def __post_init__(self) -> None:
        self.time_s = np.asarray(self.time_s, dtype=float)
        self.quat = np.asarray(self.quat, dtype=float)
        self.sensor_ids = tuple(self.sensor_ids)
        n, s = self.time_s.shape[0], len(self.sensor_ids)
        if self.time_s.ndim != 1:
            raise InputError(f"time_s must be 1-D, got shape {self.time_s.shape}")
        if self.quat.shape != (n, s, 4):
            raise InputError(f"quat must have shape (N={n}, S={s}, 4), got {self.quat.shape}")
        if len(set(self.sensor_ids)) != s:
            raise InputError(f"sensor ids must be unique, got {self.sensor_ids}")
        for name in ("acc", "gyr", "mag"):
            a = getattr(self, name)
            if a is not None:
                a = np.asarray(a, dtype=float)
                if a.shape != (n, s, 3):
                    raise InputError(f"{name} must have shape (N={n}, S={s}, 3), got {a.shape}")
                setattr(self, name, a)
        if n > 1 and np.any(np.diff(self.time_s) <= 0):
            i = int(np.argmax(np.diff(self.time_s) <= 0))
            raise InputError(f"time_s must increase strictly; sample {i + 1} is not after sample {i}")
        if not (self.rate_hz > 0):
            raise InputError(f"rate_hz must be positive, got {self.rate_hz}")

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.time_s.shape[0])

    @property
    def valid(self) -> NDArray[np.bool_]:
        """``(N, S)`` mask, True where the orientation sample is real (not a gap)."""
        return np.all(np.isfinite(self.quat), axis=-1)

    def index(self, sensor_id: str) -> int:
        """Column of a sensor id; raises :class:`InputError` naming the known ids."""
        try:
            return self.sensor_ids.index(sensor_id)
        except ValueError:
            raise InputError(f"unknown sensor id {sensor_id!r}; this recording has {list(self.sensor_ids)}") from None

    def gaps(self) -> list[Gap]:
        """Runs of missing orientation samples, per sensor."""
        out: list[Gap] = []
        v = self.valid
        for j, sid in enumerate(self.sensor_ids):
            miss = ~v[:, j]
            if not miss.any():
                continue
            d = np.diff(np.concatenate([[0], miss.astype(np.int8), [0]]))
            for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
                out.append(Gap(sid, int(a), int(b), float(self.time_s[a]), float(self.time_s[b - 1])))
        return out

    def select(self, sensor_ids: list[str] | tuple[str, ...]) -> "Recording":
        """A recording with only the given sensors, in that order."""
        idx = [self.index(s) for s in sensor_ids]
        pick = lambda a: None if a is None else a[:, idx]  # noqa: E731
        files = self.source.get("files")
        source = dict(self.source)
        if isinstance(files, (list, tuple)) and len(files) == len(self.sensor_ids):
            source["files"] = [files[i] for i in idx]
        return replace(
            self, sensor_ids=tuple(sensor_ids), quat=self.quat[:, idx], acc=pick(self.acc),
            gyr=pick(self.gyr), mag=pick(self.mag), source=source,
        )

    def window(self, t0_s: float | None = None, t1_s: float | None = None) -> "Recording":
        """Samples with ``t0_s <= time_s <= t1_s`` (times as in :attr:`time_s`)."""
        lo = -np.inf if t0_s is None else t0_s
        hi = np.inf if t1_s is None else t1_s
        m = (self.time_s >= lo - 1e-9) & (self.time_s <= hi + 1e-9)
        if not m.any():
            raise InputError(
                f"window {t0_s}-{t1_s} s holds no sample; the take spans "
                f"{self.time_s[0]:.3f}-{self.time_s[-1]:.3f} s"
            )
        cut = lambda a: None if a is None else a[m]  # noqa: E731
        # A window knows it is one: a causal stage (a heading re-fusion) must run over the
        # whole take before it is cut, not start afresh at the window.
        source = dict(self.source)
        source["window_s"] = [float(self.time_s[m][0]), float(self.time_s[m][-1])]
        return replace(
            self, time_s=self.time_s[m], quat=self.quat[m], acc=cut(self.acc), gyr=cut(self.gyr),
            mag=cut(self.mag), packet_counter=cut(self.packet_counter), source=source,
        )


@dataclass
class MarkerRecording:
    """Optical marker trajectories of one take.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    labels : tuple of str
        Marker names (M).
    positions_m : numpy.ndarray, shape (N, M, 3)
        Positions in metres in the lab frame GCS; NaN where a marker was not seen.
    rate_hz : float
    source : dict
    """

    time_s: Array
    labels: tuple[str, ...]
    positions_m: Array
    rate_hz: float
    source: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.time_s = np.asarray(self.time_s, dtype=float)
        self.positions_m = np.asarray(self.positions_m, dtype=float)
        self.labels = tuple(self.labels)
        if self.positions_m.shape != (self.time_s.shape[0], len(self.labels), 3):
            raise InputError(
                f"positions_m must have shape (N={self.time_s.shape[0]}, M={len(self.labels)}, 3), "
                f"got {self.positions_m.shape}"
            )

    def marker(self, label: str) -> Array:
        """``(N, 3)`` trajectory of one marker; raises naming the available labels."""
        try:
            return self.positions_m[:, self.labels.index(label)]
        except ValueError:
            raise InputError(f"marker {label!r} not in this recording; it has {list(self.labels)}") from None
