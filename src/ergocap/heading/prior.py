"""The heading stage's fitted artifact: each sensor's magnetometer offset and field, from a session.

A magnetometer's hard-iron offset is a property of the device (and what is strapped
next to it), not of a recording; it is observable only while the sensor turns. A
calibration session turns the sensors (functional movements), so the offsets are fitted
there, pooled over its recordings (one field per recording, one offset per sensor, the
model of :mod:`ergocap.heading.magnetic`), and every later recording of the session
starts from them. The artifact also keeps each sensor's field strength and dip in the
session, against which a later recording's field is checked (a sensor next to steel sees
a weaker or steeper field: its magnetometer cannot tell the common heading there).

Versioned JSON (``format = "ergocap.heading_prior"``), stored on its own or inside the
body calibration (``BodyCalibration.heading``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..io.files import read_json_file
from ..io.recording import Recording
from ..rotations import as_matrix, angular_velocity_body
from .config import HeadingConfig
from .magnetic import dip_rad, field_residual

__all__ = ["PRIOR_FORMAT", "PRIOR_VERSION", "SensorPrior", "MagnetometerPrior", "fit_magnetometer_prior", "sensor_rates"]

PRIOR_FORMAT = "ergocap.heading_prior"
PRIOR_VERSION = 1

Array = NDArray[np.float64]


@dataclass
class SensorPrior:
    """Session knowledge about one sensor's magnetometer.

    Attributes
    ----------
    sensor_id : str
        Device id it was fitted for (checked when applied).
    hard_iron : numpy.ndarray, shape (3,)
        Sensor-fixed offset ``b`` in the magnetometer's unit (TRF).
    info : numpy.ndarray, shape (3, 3)
        Its information matrix in samples (per-sample information of a fully turning
        sensor is the identity): large along well-observed directions.
    field_strength : float
        Median ``|M|`` over the session's recordings (magnetometer unit).
    dip_rad : float
        Median dip of ``M`` below the horizontal.
    n_recordings : int
        Recordings whose field entered the fit.
    excitation_s : float
        Middle eigenvalue of the data's information about ``b``, in seconds of a sensor
        turned through all orientations: a turn about one axis observes the two directions
        across it, so this says whether the session turned the sensor at all; below the
        weight of the zero prior the offset stays near zero.
    """

    sensor_id: str
    hard_iron: Array
    info: Array
    field_strength: float
    dip_rad: float
    n_recordings: int
    excitation_s: float = 0.0


@dataclass
class MagnetometerPrior:
    """Per-segment :class:`SensorPrior` of one session.

    Attributes
    ----------
    sensors : dict of str to SensorPrior
        Keyed by segment name.
    unit : str
        Magnetometer unit of the data it was fitted on.
    sources : list of str
        Recordings it was fitted on.
    excluded : list of str
        ``"<recording>: <segment>: <reason>"`` for fields left out of the fit.
    """

    sensors: dict[str, SensorPrior] = field(default_factory=dict)
    unit: str = "a.u."
    sources: list[str] = field(default_factory=list)
    excluded: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "format": PRIOR_FORMAT, "version": PRIOR_VERSION, "unit": self.unit,
            "sensors": {
                k: {"sensor_id": v.sensor_id, "hard_iron": [float(x) for x in v.hard_iron],
                    "info": [[float(x) for x in r] for r in v.info], "field_strength": float(v.field_strength),
                    "dip_deg": float(np.degrees(v.dip_rad)), "n_recordings": int(v.n_recordings),
                    "excitation_s": float(v.excitation_s)}
                for k, v in self.sensors.items()
            },
            "sources": list(self.sources), "excluded": list(self.excluded),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "heading prior") -> "MagnetometerPrior":
        """Parse and validate :meth:`to_dict` output."""
        if not isinstance(d, dict) or d.get("format") != PRIOR_FORMAT:
            raise InputError(f"{where}: field 'format' is {d.get('format') if isinstance(d, dict) else d!r}, expected {PRIOR_FORMAT!r}")
        if d.get("version") != PRIOR_VERSION:
            raise InputError(f"{where}: field 'version' is {d.get('version')!r}; this ergocap reads version {PRIOR_VERSION}")
        sensors = {}
        for k, v in (d.get("sensors") or {}).items():
            try:
                b = np.asarray(v["hard_iron"], dtype=float)
                info = np.asarray(v["info"], dtype=float)
                sp = SensorPrior(str(v["sensor_id"]), b, info, float(v["field_strength"]), float(np.radians(v["dip_deg"])),
                                 int(v["n_recordings"]), float(v.get("excitation_s", 0.0)))
            except (KeyError, TypeError, ValueError) as e:
                raise InputError(f"{where}: sensors.{k}: {e}") from None
            if b.shape != (3,) or info.shape != (3, 3) or not (np.all(np.isfinite(b)) and np.all(np.isfinite(info))):
                raise InputError(f"{where}: sensors.{k}: expected hard_iron of 3 numbers and info 3x3")
            sensors[k] = sp
        return cls(sensors, str(d.get("unit", "a.u.")), list(d.get("sources", [])), list(d.get("excluded", [])))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "MagnetometerPrior":
        return cls.from_dict(read_json_file(path, "heading prior"), where=f"heading prior {path}")


def sensor_rates(q: Array, rate_hz: float) -> Array:
    """``|ω|`` per sample from consecutive orientations (rad/s), last sample repeated; NaN in gaps."""
    n = len(q)
    out = np.full(n, np.nan)
    if n < 2:
        return out
    w = np.linalg.norm(angular_velocity_body(q, 1.0 / rate_hz), axis=-1)
    out[: len(w)] = w
    out[len(w):] = w[-1] if len(w) else np.nan
    return out


def _usable(q: Array, m: Array, rate: Array, cfg: HeadingConfig) -> NDArray[np.bool_]:
    ok = np.all(np.isfinite(q), axis=-1) & np.all(np.isfinite(m), axis=-1) & (np.linalg.norm(m, axis=-1) > 0)
    return ok & ~(rate > cfg.max_rate_rad_s)


def fit_magnetometer_prior(
    recordings: Sequence[Recording],
    segments: Sequence[Sequence[str | None]],
    config: HeadingConfig,
    reference: str,
    iterations: int = 4,
) -> MagnetometerPrior:
    """Fit each sensor's hard-iron offset and field over a session's recordings.

    Parameters
    ----------
    recordings : sequence of Recording
        With ``quat`` (the fusion's own ``q_ECS_TRF``) and ``mag``.
    segments : sequence of sequence of str or None
        Per recording, the segment of each column (``None`` for unused columns).
    config : HeadingConfig
        Gate, rate limit, consistency tolerances and the weight of the zero prior (which
        keeps directions the session never turned about at zero).
    reference : str
        Segment of the reference sensor: a recording in which another sensor's field
        strength or dip differs from the reference's beyond the tolerances does not enter
        that sensor's fit.
    iterations : int
        Gate-and-refit rounds.

    Returns
    -------
    MagnetometerPrior
    """
    if not recordings:
        raise InputError("fit_magnetometer_prior: no recordings")
    names = sorted({s for segs in segments for s in segs if s is not None})
    prior = MagnetometerPrior(unit=str(recordings[0].source.get("mag_unit", "a.u.")),
                              sources=[str(r.source.get("path", f"recording {i}")) for i, r in enumerate(recordings)])
    # Per recording and segment: (R, m) of the usable samples.
    data: dict[str, list[tuple[int, Array, Array]]] = {s: [] for s in names}
    for k, (rec, segs) in enumerate(zip(recordings, segments)):
        if rec.mag is None:
            raise InputError(f"{prior.sources[k]}: the heading prior needs magnetometer data ('mag')")
        for j, s in enumerate(segs):
            if s is None:
                continue
            q, m = rec.quat[:, j], rec.mag[:, j]
            ok = _usable(q, m, sensor_rates(q, rec.rate_hz), config)
            if ok.sum() >= 10:
                data[s].append((k, as_matrix(q[ok]), m[ok]))
    lam = config.hard_iron_prior_weight_s * float(np.median([r.rate_hz for r in recordings]))
    fits = {s: _pooled_fit(data[s], config, lam, iterations) for s in names if data[s]}
    # Consistency with the reference sensor, per recording: a field that differs is not the
    # session's field (local disturbance); the sensor's offset is refitted without it.
    ref_fields = fits[reference][1] if reference in fits else {}
    for s in list(fits):
        if s == reference:
            continue
        bad = []
        for k, M in fits[s][1].items():
            Mr = ref_fields.get(k)
            if Mr is None:
                continue
            ratio = np.linalg.norm(M) / np.linalg.norm(Mr)
            ddip = np.degrees(abs(dip_rad(M) - dip_rad(Mr)))
            if abs(ratio - 1) > config.field_tolerance or ddip > config.dip_tolerance_deg:
                prior.excluded.append(f"{prior.sources[k]}: {s}: field {ratio:.2f}x the {reference}'s, dip {ddip:.0f}° apart")
                bad.append(k)
        if bad:
            kept = [it for it in data[s] if it[0] not in bad]
            if kept:
                fits[s] = _pooled_fit(kept, config, lam, iterations)
            else:
                fits.pop(s)
    for s, (b, Ms, info, _) in fits.items():
        k0 = min(Ms)
        sid = recordings[k0].sensor_ids[list(segments[k0]).index(s)]
        vals = np.array(list(Ms.values()))
        rate = float(recordings[k0].rate_hz)
        excitation_s = float(np.linalg.eigvalsh(info - lam * np.eye(3))[1]) / rate
        prior.sensors[s] = SensorPrior(sid, b, info, float(np.median(np.linalg.norm(vals, axis=1))),
                                       float(np.median([dip_rad(M) for M in vals])), len(Ms), max(excitation_s, 0.0))
    return prior


def _pooled_fit(items: list[tuple[int, Array, Array]], config: HeadingConfig, lam: float,
                iterations: int) -> tuple[Array, dict[int, Array], Array, float]:
    """One sensor's offset ``b`` shared by its recordings, one field ``M_k`` per recording.

    Returns ``b``, ``{recording index: M_k}``, the information matrix of ``b`` (the
    Schur complement of the field block, plus the zero prior ``lam``) and the number of
    accepted samples.
    """
    K = len(items)
    ws = [np.ones(len(m)) for _, _, m in items]
    for _ in range(iterations):
        A = np.zeros((3 + 3 * K, 3 + 3 * K))
        r = np.zeros(3 + 3 * K)
        A[:3, :3] = lam * np.eye(3)
        for i, ((_, R, m), w) in enumerate(zip(items, ws)):
            sl = slice(3 + 3 * i, 6 + 3 * i)
            W = w.sum() + 1e-9
            St = np.einsum("n,nji->ij", w, R)
            A[:3, :3] += W * np.eye(3)
            A[:3, sl] = St
            A[sl, :3] = St.T
            A[sl, sl] = W * np.eye(3)
            r[:3] += w @ m
            r[sl] = w @ np.einsum("nij,nj->ni", R, m)
        th = np.linalg.solve(A, r)
        b, Ms = th[:3], th[3:].reshape(K, 3)
        for i, (_, R, m) in enumerate(items):
            ws[i] = (field_residual(R, m, b, Ms[i]) < config.gate * np.linalg.norm(Ms[i])).astype(float)
    info = A[:3, :3] - A[:3, 3:] @ np.linalg.solve(A[3:, 3:], A[3:, :3])
    return b, {k: Ms[i] for i, (k, _, _) in enumerate(items)}, info, float(sum(w.sum() for w in ws))
