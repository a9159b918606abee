"""Settings of the live engine: rates, frame assembly, posture zones, the loads and OCRA tables."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError
from ..io.files import read_mapping_file
from .exposure import DEFAULT_ZONES, ZoneSpec

__all__ = ["LiveConfig"]


@dataclass
class LiveConfig:
    """Settings of the live engine (loaded from TOML/JSON, or built in code).

    Attributes
    ----------
    rate_hz : float or None
        Nominal frame rate; ``None`` takes the source's, else estimates it from the
        first frames' counters and time stamps.
    zones : tuple of ZoneSpec
        Posture zones (default :data:`~ergocap.live.exposure.DEFAULT_ZONES`, the OCRA thresholds).
    unit_tolerance : float
        Largest accepted ``| |q| - 1 |``; larger is a gap (``ergocap.io`` uses 1e-2 too).
    assembly_frames : int
        Per-sensor packets: a frame still missing sensors is completed (with gaps) once a
        counter this many frames newer has arrived.
    late_frames : int
        How far behind the newest counter a late frame is still accepted; older ones
        are counted as ``late_dropped``.
    reset_frames : int
        A counter this far *behind* the newest is a sender restart (or wrap), not a
        late packet: the worker's counter base restarts.
    max_gap_spans : int
        Gap spans kept per worker for the report (the totals are always complete).
    multi_sensor_packets_are_frames : bool
        A packet with two or more sensors is a whole suit frame: sensors it lacks are
        gaps at once (a sensor that stopped), instead of waiting ``assembly_frames``.
        Single-sensor packets are always assembled by counter.
    loads : dict or None
        The ``[loads]`` table (:class:`~ergocap.live.loads_stage.LoadsSettings`): an F/T
        stream and what the joint-moment stage needs; None: no loads stage.
    ocra : dict
        The ``[ocra]`` table: ``chunk_frames``, ``tables_version``, ``interpolation``
        (:class:`~ergocap.live.ocra_stage.OcraStage`).
    """

    rate_hz: float | None = None
    zones: tuple[ZoneSpec, ...] = DEFAULT_ZONES
    unit_tolerance: float = 1e-2
    assembly_frames: int = 2
    late_frames: int = 200
    reset_frames: int = 2000
    max_gap_spans: int = 1000
    multi_sensor_packets_are_frames: bool = True
    loads: dict[str, Any] | None = None
    ocra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "live config") -> "LiveConfig":
        """Build from ``{"rate_hz": …, "zones": [{"angle": …, "bounds_deg": […], "absolute": …}]}``."""
        known = {"rate_hz", "zones", "unit_tolerance", "assembly_frames", "late_frames", "reset_frames", "max_gap_spans",
                 "multi_sensor_packets_are_frames", "loads", "ocra"}
        extra = set(data) - known - {"rule", "rules", "alerts"}
        if extra:
            raise ConfigError(f"{where}: unknown keys {sorted(extra)}; expected {sorted(known)}")
        kw: dict[str, Any] = {k: data[k] for k in known - {"zones"} if k in data}
        for k in ("loads", "ocra"):
            if k in data and not isinstance(data[k], Mapping):
                raise ConfigError(f"{where}: [{k}] must be a table")
        if "zones" in data:
            zs = []
            for i, z in enumerate(data["zones"]):
                try:
                    b = tuple(float(x) for x in z["bounds_deg"])
                    zs.append(ZoneSpec(str(z["angle"]), b, bool(z.get("absolute", False)), source=f"{where}: zones[{i}]"))
                except (KeyError, TypeError, ValueError) as e:
                    raise ConfigError(f"{where}: zones[{i}]: expected angle and bounds_deg (list of degrees): {e}") from None
                if not all(math.isfinite(x) for x in b):
                    raise ConfigError(f"{where}: zones[{i}] ({z['angle']}): bounds_deg must be finite numbers")
                if any(b[j + 1] <= b[j] for j in range(len(b) - 1)):
                    raise ConfigError(f"{where}: zones[{i}] ({z['angle']}): bounds_deg must increase")
            kw["zones"] = tuple(zs)
        return cls(**kw)

    @classmethod
    def load(cls, path: str | Path) -> "LiveConfig":
        """Read a TOML or JSON file (the same file may also hold the alert rules)."""
        return cls.from_dict(read_mapping_file(path, "config file"), where=str(path))
