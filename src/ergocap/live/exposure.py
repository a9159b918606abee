"""Posture exposure: time in each zone of each joint angle, live and batch, one model.

A zone set (:class:`ZoneSpec`) is bound to the angle order of a kinematics model
(:class:`ExposureModel`); :func:`exposure_batch` counts a whole take, and the live
pipeline adds each tick's frames of every worker into one count matrix per model
(:class:`ExposureStore`): the same classification, so the totals are equal.

The default zones (:func:`default_zones`) are the awkward-posture thresholds of the
OCRA tables (thesis Table 8) for every angle OCRA classifies — so the live dashboard and
the OCRA index use the same limits — and REBA's posture classes for the trunk, neck,
elbow flexion and knees, which OCRA does not classify.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..io.jsonable import jsonable

__all__ = ["ZoneSpec", "default_zones", "DEFAULT_ZONES", "ExposureModel", "Exposure", "exposure_batch", "ExposureStore"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ZoneSpec:
    """Posture zones of one joint angle.

    Attributes
    ----------
    angle : str
        Angle name without unit (``"right_shoulder_flexion"``).
    bounds_deg : tuple of float
        Increasing zone boundaries; ``len(bounds_deg) + 1`` zones. A value equal to a
        bound belongs to the zone above it (``value >= bound``).
    absolute : bool
        Zone the magnitude ``|angle|`` (wrist flexion/extension, trunk bending both ways).
    source : str
        Where the bounds come from (shown with the zones).
    levels : tuple of int, optional
        Risk level of each zone (0 = neutral, higher = more awkward), for colouring and
        traffic lights; default: how many zones away from the one holding 0°.
    """

    angle: str
    bounds_deg: tuple[float, ...]
    absolute: bool = False
    source: str = field(default="", compare=False)  # metadata: two specs with the same bounds are equal
    levels: tuple[int, ...] | None = field(default=None, compare=False)

    def zone_levels(self) -> list[int]:
        """:attr:`levels`, or the default (distance in zones from the zone that holds 0°)."""
        if self.levels is not None:
            return list(self.levels)
        n0 = sum(1 for b in self.bounds_deg if b <= 0.0)
        return [abs(i - n0) for i in range(len(self.bounds_deg) + 1)]

    def names(self) -> list[str]:
        """The zones in words, e.g. ``["below 20°", "20° to 60°", "60° or more"]`` (``"…either way"``
        for an absolute zone)."""
        b = [f"{x:g}°".replace("-", "−") for x in self.bounds_deg]
        if not b:
            return ["any angle"]
        out = [f"below {b[0]}"] + [f"{b[i]} to {b[i + 1]}" for i in range(len(b) - 1)] + [f"{b[-1]} or more"]
        return [f"{n} either way" for n in out] if self.absolute else out

    def labels(self) -> list[str]:
        """Human-readable zone names, e.g. ``["<20", "20-60", ">=60"]``."""
        b = [f"{x:g}" for x in self.bounds_deg]
        pre = "|a|" if self.absolute else ""
        if not b:
            return ["all"]
        return [f"{pre}<{b[0]}"] + [f"{b[i]}-{b[i + 1]}" for i in range(len(b) - 1)] + [f"{pre}>={b[-1]}"]


def default_zones(tables: Any = None) -> tuple[ZoneSpec, ...]:
    """Zones from the OCRA tables' awkward postures, and REBA's classes where OCRA has none.

    For each DOF with static OCRA postures (shoulder flexion/extension and abduction,
    forearm pronation/supination, wrist flexion/extension and deviation) the bounds are
    the table's thresholds, signed (``-20°`` for shoulder extension ≥ 20°), or absolute
    when both directions share one threshold. Elbow flexion (OCRA counts its movements,
    not a static angle), trunk, neck and knees take REBA's posture classes.

    Parameters
    ----------
    tables : OcraTables, optional
        Default :func:`ergocap.ergonomics.ocra_tables.get_tables`.
    """
    from ..ergonomics.ocra_tables import get_tables

    tb = tables or get_tables()
    by_dof: dict[tuple[str, str], list[float]] = {}
    for m in tb.posture_movements.value:
        if m.kind == "static" and m.dof is not None:
            by_dof.setdefault((m.joint, m.dof), []).append(m.sign * m.threshold_deg)
    ocra_src = f"OCRA {tb.version}: {tb.posture_movements.source}"
    out: list[ZoneSpec] = []
    for side in ("right", "left"):
        for (joint, dof), th in by_dof.items():
            th = sorted(set(th))
            if len(th) == 2 and th[0] == -th[1]:
                out.append(ZoneSpec(f"{side}_{joint}_{dof}", (th[1],), absolute=True, source=ocra_src))
            else:
                out.append(ZoneSpec(f"{side}_{joint}_{dof}", tuple(th), source=ocra_src))
        out.append(ZoneSpec(f"{side}_elbow_flexion", (60.0, 100.0), source="REBA lower arm (60-100° neutral)",
                            levels=(1, 0, 1)))
    reba = "REBA (Hignett & McAtamney 2000) posture classes"
    out += [ZoneSpec("trunk_flexion", (0.0, 20.0, 60.0), source=reba, levels=(1, 1, 2, 3)),
            ZoneSpec("neck_flexion", (20.0,), source=reba, levels=(0, 1)),
            *(ZoneSpec(f"{s}_knee_flexion", (30.0, 60.0), source=reba, levels=(0, 1, 2)) for s in ("right", "left"))]
    return tuple(out)


#: :func:`default_zones` of the default OCRA tables.
DEFAULT_ZONES: tuple[ZoneSpec, ...] = default_zones()


@dataclass(frozen=True)
class ExposureModel:
    """Zones bound to the angle order of a kinematics model.

    Attributes
    ----------
    specs : tuple of ZoneSpec
        The specs whose angle the model computes.
    cols : numpy.ndarray of int, shape (A,)
        Column of each spec's angle in ``angles_rad``.
    offsets : numpy.ndarray of int, shape (A,)
        First slot of each spec in the flat zone array.
    n_slots : int
    """

    specs: tuple[ZoneSpec, ...]
    cols: NDArray[np.int64]
    offsets: NDArray[np.int64]
    n_slots: int
    _bounds: Array = field(repr=False, default=None)  # (A, Bmax) rad, padded with +inf
    _abs: NDArray[np.bool_] = field(repr=False, default=None)

    @classmethod
    def build(cls, specs: Iterable[ZoneSpec], angle_names: Sequence[str]) -> "ExposureModel":
        """Keep the specs whose angle is in ``angle_names``."""
        names = list(angle_names)
        kept = [z for z in specs if z.angle in names]
        nb = max((len(z.bounds_deg) for z in kept), default=0)
        bounds = np.full((len(kept), max(nb, 1)), np.inf)
        for i, z in enumerate(kept):
            bounds[i, : len(z.bounds_deg)] = np.radians(z.bounds_deg)
        sizes = [len(z.bounds_deg) + 1 for z in kept]
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int) if kept else np.zeros(0, dtype=int)
        return cls(
            specs=tuple(kept),
            cols=np.array([names.index(z.angle) for z in kept], dtype=int),
            offsets=offsets,
            n_slots=int(sum(sizes)),
            _bounds=bounds,
            _abs=np.array([z.absolute for z in kept], dtype=bool),
        )

    def classify(self, angles_rad: Array) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Zone slot of each spec for ``(N, D)`` angles: ``(slots (N, A), valid (N, A))``."""
        a = angles_rad[:, self.cols]
        a = np.where(self._abs, np.abs(a), a)
        valid = np.isfinite(a)
        with np.errstate(invalid="ignore"):
            z = (a[..., None] >= self._bounds).sum(axis=-1)
        return self.offsets + z, valid


@dataclass
class Exposure:
    """Frames in each posture zone, and the frames that could not be classified.

    Attributes
    ----------
    specs : tuple of ZoneSpec
    zone_frames : numpy.ndarray of int, shape (n_slots,)
        Frames in each zone, specs one after the other (``ExposureModel.offsets``).
    covered_frames : numpy.ndarray of int, shape (A,)
        Frames in which the angle had a value.
    uncovered_frames : numpy.ndarray of int, shape (A,)
        Frames in which it had none: a sensor gap, an invalid quaternion, a lost frame.
    rate_hz : float
    """

    specs: tuple[ZoneSpec, ...]
    zone_frames: NDArray[np.int64]
    covered_frames: NDArray[np.int64]
    uncovered_frames: NDArray[np.int64]
    rate_hz: float

    def to_dict(self) -> dict[str, Any]:
        """Seconds per zone and coverage per angle, JSON-ready."""
        out: dict[str, Any] = {}
        off = 0
        dt = 1.0 / self.rate_hz if self.rate_hz else float("nan")
        for i, z in enumerate(self.specs):
            n = len(z.bounds_deg) + 1
            cov, unc = int(self.covered_frames[i]), int(self.uncovered_frames[i])
            out[z.angle] = {
                "bounds_deg": list(z.bounds_deg),
                "absolute": z.absolute,
                "zones": z.labels(),
                "levels": z.zone_levels(),
                "source": z.source,
                "time_s": [float(x) * dt for x in self.zone_frames[off : off + n]],
                "covered_s": cov * dt,
                "uncovered_s": unc * dt,
                "coverage": cov / (cov + unc) if cov + unc else 0.0,
            }
            off += n
        return out


    def times_dict(self) -> dict[str, dict[str, Any]]:
        """The running part of :meth:`to_dict` alone (``time_s``, ``covered_s``, ``uncovered_s``,
        ``coverage`` per angle), for a message sent many times a second: the zones'
        bounds, labels and levels do not change and travel once (the dashboard's model)."""
        dt = 1.0 / self.rate_hz if self.rate_hz else float("nan")
        zf = np.round(self.zone_frames * dt, 4).tolist()  # 0.1 ms: frames × period without its rounding noise
        cov, unc = self.covered_frames.tolist(), self.uncovered_frames.tolist()
        out: dict[str, dict[str, Any]] = {}
        off = 0
        for i, z in enumerate(self.specs):
            n = len(z.bounds_deg) + 1
            c, u = cov[i], unc[i]
            out[z.angle] = {"time_s": zf[off : off + n], "covered_s": c * dt, "uncovered_s": u * dt,
                            "coverage": c / (c + u) if c + u else 0.0}
            off += n
        if not math.isfinite(dt):  # no rate yet: no seconds (JSON has no NaN)
            return jsonable(out)
        return out


def exposure_batch(angles_rad: Array, angle_names: Sequence[str], zones: Iterable[ZoneSpec], rate_hz: float) -> Exposure:
    """Posture exposure of a whole take (the batch twin of the live accumulator).

    Parameters
    ----------
    angles_rad : numpy.ndarray, shape (N, D)
        E.g. ``compute_kinematics(...).angles_rad``; NaN where not covered.
    angle_names : sequence of str
    zones : iterable of ZoneSpec
        E.g. :data:`DEFAULT_ZONES` or a live config's ``zones``.
    rate_hz : float

    Returns
    -------
    Exposure
    """
    m = ExposureModel.build(zones, angle_names)
    slots, valid = m.classify(np.asarray(angles_rad, dtype=float))
    zf = np.bincount(slots[valid], minlength=m.n_slots).astype(np.int64)
    cov = valid.sum(axis=0).astype(np.int64)
    return Exposure(m.specs, zf, cov, len(angles_rad) - cov, float(rate_hz))


class ExposureStore:
    """Zone, covered and uncovered frame counts of every worker of one exposure model, one row each.

    One matrix per model lets :meth:`ergocap.live.LivePipeline.flush` add a whole tick's frames with
    three ``bincount`` calls, whatever the number of workers, instead of three array
    operations per frame. Rows are never reused (a recalibrated worker takes a new one).
    """

    __slots__ = ("zone", "cov", "unc", "rows")

    def __init__(self, n_slots: int, n_specs: int, capacity: int = 16) -> None:
        self.zone = np.zeros((capacity, n_slots), dtype=np.int64)
        self.cov = np.zeros((capacity, n_specs), dtype=np.int64)
        self.unc = np.zeros((capacity, n_specs), dtype=np.int64)
        self.rows = 0

    def new_row(self) -> int:
        """A fresh row of zero counts; its index stays valid as the matrix grows."""
        if self.rows == self.zone.shape[0]:  # grow by doubling; workers read their row by index
            self.zone = np.concatenate([self.zone, np.zeros_like(self.zone)])
            self.cov = np.concatenate([self.cov, np.zeros_like(self.cov)])
            self.unc = np.concatenate([self.unc, np.zeros_like(self.unc)])
        self.rows += 1
        return self.rows - 1

    def add(self, rows: NDArray[np.int64], slots: NDArray[np.int64], valid: NDArray[np.bool_]) -> None:
        """Count ``(B, A)`` zone slots of frames of the workers in ``rows (B,)``."""
        cap, ns = self.zone.shape
        na = self.cov.shape[1]
        r = rows[:, None]
        if valid.all():
            self.zone += np.bincount((r * ns + slots).ravel(), minlength=cap * ns).reshape(cap, ns)
            self.cov += np.bincount(rows, minlength=cap)[:, None]
            return
        self.zone += np.bincount((r * ns + slots)[valid], minlength=cap * ns).reshape(cap, ns)
        flat = r * na + np.arange(na)
        self.cov += np.bincount(flat[valid], minlength=cap * na).reshape(cap, na)
        self.unc += np.bincount(flat[~valid], minlength=cap * na).reshape(cap, na)
