"""The IMU calibration artifact: versioned JSON that any tool can apply.

Layout (``format = "ergocap.imu_calibration"``, ``version = 1``)::

    {
      "format": "ergocap.imu_calibration", "version": 1, "created": "...",
      "convention": "physical = matrix @ (raw - bias) ...",
      "sensors": {
        "<sensor id>": {
          "accelerometer": {
            "matrix": [[...], [...], [...]],     # 3x3 row-major
            "bias": [bx, by, bz],                # raw units
            "unit": "m/s^2",                     # physical side
            "raw_unit": "m/s^2",                 # what the map expects
            "parameters": {"scale": {"value", "unit", "uncertainty"}, "bias": ..., "theta_yz": ..., ...},
            "method": "ferraris_6_position", "source": {...}, "quality": {...}
          },
          "gyroscope": {...}, "magnetometer": {...}
        }
      },
      "sources": [...]
    }

A tool that knows nothing of the thesis's parameters uses ``matrix``, ``bias`` and
the units only.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from ..io.files import read_json_file
from ..io.recording import InputError, Recording
from .error_model import SensorErrorModel

__all__ = [
    "ImuCalibration", "InstrumentCalibration", "FORMAT", "VERSION", "INSTRUMENTS", "normalize_unit", "recording_unit",
]

FORMAT = "ergocap.imu_calibration"
VERSION = 1

#: Artifact key → :class:`~ergocap.io.recording.Recording` field.
INSTRUMENTS: dict[str, str] = {"accelerometer": "acc", "gyroscope": "gyr", "magnetometer": "mag"}

#: Units a :class:`Recording` array has when its ``source`` does not say otherwise
#: (the documented units of the type). The magnetometer has none: it must be stated.
DEFAULT_UNITS: dict[str, str | None] = {"acc": "m/s^2", "gyr": "rad/s", "mag": None}

_ALIASES = {
    "m/s2": "m/s^2", "m/s²": "m/s^2", "m s^-2": "m/s^2", "ms^-2": "m/s^2", "mps2": "m/s^2",
    "rad/s": "rad/s", "rad s^-1": "rad/s", "rps": "rad/s",
    "deg/s": "deg/s", "°/s": "deg/s", "dps": "deg/s", "deg s^-1": "deg/s",
    "ut": "uT", "µt": "uT", "μt": "uT", "microtesla": "uT", "nt": "nT", "t": "T", "gauss": "G", "g": "g",
    "lsb": "LSB", "counts": "LSB", "raw": "LSB", "a.u.": "a.u.", "au": "a.u.",
}


def normalize_unit(unit: str | None) -> str | None:
    """Canonical spelling of a unit (``"m/s²"`` → ``"m/s^2"``, ``"µT"`` → ``"uT"``); None stays None."""
    if unit is None:
        return None
    u = str(unit).strip()
    if u == "G":  # gauss, not g (the acceleration)
        return "G"
    return _ALIASES.get(u.lower(), u)


def recording_unit(rec: Recording, field_name: str) -> str | None:
    """Unit of ``rec.<field_name>`` (``acc``, ``gyr``, ``mag``): ``source["<field>_unit"]`` or the type's default."""
    return normalize_unit(rec.source.get(f"{field_name}_unit", DEFAULT_UNITS[field_name]))


@dataclass
class InstrumentCalibration:
    """One instrument of one sensor: the error model and where it came from.

    Attributes
    ----------
    model : SensorErrorModel
    method : str
        ``"ferraris_6_position"``, ``"ellipsoid_fit"``, ``"pendulum"`` …
    source : dict
        File(s), windows, sample counts the fit used.
    quality : dict
        Residual figures of the fit (e.g. ``g_norm_after_m_s2`` per pose).
    """

    model: SensorErrorModel
    method: str = ""
    source: dict[str, Any] = field(default_factory=dict)
    quality: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = self.model.to_dict()
        d.update(method=self.method, source=_jsonable(self.source), quality=_jsonable(self.quality))
        return d


@dataclass
class ImuCalibration:
    """Calibrations of the instruments of one or more IMUs.

    Attributes
    ----------
    sensors : dict of str to dict of str to InstrumentCalibration
        ``sensors[sensor_id][instrument]`` with instrument in :data:`INSTRUMENTS`.
    sources : list of dict
        Provenance of the whole artifact (sessions, ergocap version, command).
    created : str
        ISO time stamp (UTC).
    """

    sensors: dict[str, dict[str, InstrumentCalibration]]
    sources: list[dict[str, Any]] = field(default_factory=list)
    created: str = field(default_factory=lambda: datetime.now(timezone.utc).isoformat(timespec="seconds"))

    def __post_init__(self) -> None:
        for sid, inst in self.sensors.items():
            bad = [k for k in inst if k not in INSTRUMENTS]
            if bad:
                raise InputError(f"sensor {sid!r}: unknown instrument(s) {bad}; expected {list(INSTRUMENTS)}")

    # -- access -------------------------------------------------------------------
    def model(self, sensor_id: str, instrument: str) -> SensorErrorModel:
        """The error model of one instrument; raises naming what the artifact has."""
        if sensor_id not in self.sensors:
            raise InputError(f"the IMU calibration has no sensor {sensor_id!r}; it has {list(self.sensors)}")
        if instrument not in self.sensors[sensor_id]:
            raise InputError(
                f"the IMU calibration of sensor {sensor_id!r} has no {instrument}; it has {list(self.sensors[sensor_id])}"
            )
        return self.sensors[sensor_id][instrument].model

    def merged(self, other: "ImuCalibration") -> "ImuCalibration":
        """A new artifact with the instruments of ``other`` added (``other`` wins on overlap)."""
        sensors = {k: dict(v) for k, v in self.sensors.items()}
        for sid, inst in other.sensors.items():
            sensors.setdefault(sid, {}).update(inst)
        return ImuCalibration(sensors, self.sources + other.sources)

    # -- applying -----------------------------------------------------------------
    def _sensor_for(self, rec: Recording, sid: str) -> str:
        if sid in self.sensors:
            return sid
        # A one-sensor calibration applies to a one-sensor recording whatever its id:
        # ids of a bench session and of a trial file rarely match for a lone IMU.
        if len(self.sensors) == 1 and len(rec.sensor_ids) == 1:
            return next(iter(self.sensors))
        raise InputError(
            f"the IMU calibration has no entry for sensor {sid!r} of the recording; it has {list(self.sensors)}"
        )

    def apply(self, rec: Recording, instruments: tuple[str, ...] | None = None) -> Recording:
        """Calibrated copy of a recording: raw ``acc`` / ``gyr`` / ``mag`` → physical.

        Parameters
        ----------
        rec : Recording
            Raw data; the unit of each array is ``rec.source["acc_unit"]`` etc. (defaults:
            m/s², rad/s, magnetometer: must be given).
        instruments : tuple of str, optional
            Restrict to these instruments; by default every one the artifact has for the
            sensor and the recording carries.

        Returns
        -------
        Recording
            Same samples with calibrated arrays, ``source["<field>_unit"]`` set to the
            physical units and ``source["imu_calibration"]`` recording what was done.

        Raises
        ------
        InputError
            If an array's unit is not the calibration's raw unit (e.g. a calibration of
            LSB counts applied to m/s²), the recording was already calibrated, or a
            sensor has no calibration.
        """
        wanted = tuple(INSTRUMENTS) if instruments is None else instruments
        done = dict(rec.source.get("imu_calibration", {}) or {})
        out = {f: (None if getattr(rec, f) is None else getattr(rec, f).copy()) for f in INSTRUMENTS.values()}
        source = dict(rec.source)
        applied: dict[str, list[str]] = {}
        where = rec.source.get("path") or rec.source.get("files") or "recording"
        for j, sid in enumerate(rec.sensor_ids):
            cal_id = self._sensor_for(rec, sid)
            for inst, cal in self.sensors[cal_id].items():
                f = INSTRUMENTS[inst]
                if inst not in wanted or getattr(rec, f) is None:
                    continue
                if inst in done.get(sid, []):
                    raise InputError(f"{where}: sensor {sid!r}: the {inst} is already calibrated; refusing to apply twice")
                have = recording_unit(rec, f)
                need = normalize_unit(cal.model.raw_unit)
                if have is None:
                    raise InputError(
                        f"{where}: field {f!r} has no unit (set source['{f}_unit']); the {inst} calibration expects {need!r}"
                    )
                if have != need:
                    raise InputError(
                        f"{where}: field {f!r} of sensor {sid!r} is in {have!r}, but the {inst} calibration maps "
                        f"{need!r} to {cal.model.unit!r}; refusing to apply it to data in the wrong unit"
                    )
                out[f][:, j] = cal.model.apply(getattr(rec, f)[:, j])
                applied.setdefault(sid, []).append(inst)
        if not applied:
            raise InputError(f"{where}: the IMU calibration has nothing to apply (instruments {list(wanted)})")
        # Units are per recording field; every sensor must have gone to the same unit.
        for f in INSTRUMENTS.values():
            units = {normalize_unit(self.sensors[self._sensor_for(rec, s)][i].model.unit)
                     for s in applied for i in applied[s] if INSTRUMENTS[i] == f}
            if len(units) > 1:
                raise InputError(f"field {f!r}: the calibrations of the sensors give different units {sorted(units)}")
            if units:
                source[f"{f}_unit"] = units.pop()
        for sid, insts in applied.items():
            done[sid] = list(done.get(sid, [])) + insts
        source["imu_calibration"] = done
        return replace(rec, acc=out["acc"], gyr=out["gyr"], mag=out["mag"], source=source)

    # -- JSON -----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "created": self.created,
            "convention": (
                "physical = matrix @ (raw - bias); matrix 3x3 row-major, bias in raw_unit; "
                "matrix = rotation @ diag(1/scale) @ T, T = inverse of thesis Eq. 3 (theta_yz, theta_zy, theta_zx); "
                "scale = sensitivity (raw per physical unit, thesis Eq. 12)"
            ),
            "sensors": {sid: {k: v.to_dict() for k, v in inst.items()} for sid, inst in self.sensors.items()},
            "sources": _jsonable(self.sources),
        }

    def save(self, path: str | Path) -> None:
        """Write indented JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "IMU calibration") -> "ImuCalibration":
        """Parse and validate :meth:`to_dict` output; errors name ``where`` and the field."""
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise InputError(f"{where}: field 'format' is {got!r}, expected {FORMAT!r}")
        if d.get("version") != VERSION:
            raise InputError(f"{where}: field 'version' is {d.get('version')!r}; this ergocap reads version {VERSION}")
        sens = d.get("sensors")
        if not isinstance(sens, dict) or not sens:
            raise InputError(f"{where}: field 'sensors' must be a non-empty object")
        sensors: dict[str, dict[str, InstrumentCalibration]] = {}
        for sid, inst in sens.items():
            if not isinstance(inst, dict):
                raise InputError(f"{where}: field 'sensors.{sid}' must be an object")
            sensors[sid] = {}
            for k, v in inst.items():
                if k not in INSTRUMENTS:
                    raise InputError(f"{where}: field 'sensors.{sid}.{k}': unknown instrument; expected {list(INSTRUMENTS)}")
                try:
                    model = SensorErrorModel.from_dict(v, f"sensors.{sid}.{k}")
                except ValueError as e:
                    raise InputError(f"{where}: {e}") from None
                if not model.unit or not model.raw_unit:
                    raise InputError(f"{where}: field 'sensors.{sid}.{k}': 'unit' and 'raw_unit' are required")
                src, qual, method = v.get("source", {}) or {}, v.get("quality", {}) or {}, v.get("method", "")
                if not isinstance(src, dict) or not isinstance(qual, dict) or not isinstance(method, str):
                    raise InputError(f"{where}: field 'sensors.{sid}.{k}': 'source' and 'quality' must be objects "
                                     "and 'method' a string")
                sensors[sid][k] = InstrumentCalibration(model, method, dict(src), dict(qual))
        sources = d.get("sources", []) or []
        if not isinstance(sources, list):
            raise InputError(f"{where}: field 'sources' must be a list")
        return cls(sensors, list(sources), str(d.get("created", ""))[:64])

    @classmethod
    def load(cls, path: str | Path) -> "ImuCalibration":
        """Read an artifact; :class:`InputError` names the file on any problem."""
        p = Path(path)
        return cls.from_dict(read_json_file(p, "IMU calibration file"), str(p))


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if np.isfinite(f) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    return v
