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
        The largest forward jump of a worker's counter believed at once (lost frames);
        a larger one is believed when the sender's time stamps moved as much, else it
        must be confirmed (``epoch_confirm_frames``) like a restart
        (:class:`~ergocap.io.counters.CounterEpochs`).
    epoch_confirm_frames : int
        Consecutive counters that confirm a sender restart (a counter back to 0, or a
        jump the stream cannot explain): a new epoch, continuing the worker's record. A
        lone out-of-stream counter (a garbage datagram) is dropped.
    max_workers : int
        Workers the engine keeps state for at most; packets of further workers are
        dropped and counted (``dropped_worker_limit``).
    workers : tuple of str or None
        Allow-list of worker names or globs (``["mvn0", "mvn1"]``, ``["suit-*"]``); packets
        of other workers are dropped and counted (``dropped_unknown_worker``). None: all.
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
    epoch_confirm_frames: int = 4
    max_gap_spans: int = 1000
    multi_sensor_packets_are_frames: bool = True
    max_workers: int = 256
    workers: tuple[str, ...] | None = None
    loads: dict[str, Any] | None = None
    ocra: dict[str, Any] = field(default_factory=dict)

    #: Integer settings and their accepted ranges.
    _INTS = {"assembly_frames": (0, 10_000), "late_frames": (0, 10_000_000), "reset_frames": (1, 1 << 40),
             "epoch_confirm_frames": (1, 1000), "max_gap_spans": (0, 10_000_000), "max_workers": (1, 100_000)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "live config") -> "LiveConfig":
        """Build from ``{"rate_hz": …, "zones": [{"angle": …, "bounds_deg": […], "absolute": …}]}``.

        Raises
        ------
        ConfigError
            Unknown keys, or a value of the wrong type or out of range (naming it).
        """
        from ..io.recording import RATE_RANGE_HZ

        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: expected a table of live settings, got {type(data).__name__}")
        known = {"rate_hz", "zones", "unit_tolerance", "assembly_frames", "late_frames", "reset_frames", "max_gap_spans",
                 "multi_sensor_packets_are_frames", "loads", "ocra", "epoch_confirm_frames", "max_workers", "workers"}
        extra = set(data) - known - {"rule", "rules", "alerts"}
        if extra:
            raise ConfigError(f"{where}: unknown keys {sorted(extra)}; expected {sorted(known)}")
        kw: dict[str, Any] = {k: data[k] for k in known - {"zones"} if k in data}
        for k, (lo, hi) in cls._INTS.items():
            if k in kw:
                v = kw[k]
                if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                    raise ConfigError(f"{where}: {k} = {v!r}: expected a whole number from {lo} to {hi}")
        if kw.get("rate_hz") is not None:
            v = kw["rate_hz"]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not RATE_RANGE_HZ[0] <= v <= RATE_RANGE_HZ[1]:
                raise ConfigError(f"{where}: rate_hz = {v!r}: expected a rate in Hz ({RATE_RANGE_HZ[0]:g} to "
                                  f"{RATE_RANGE_HZ[1]:g})")
            kw["rate_hz"] = float(v)
        if "unit_tolerance" in kw:
            v = kw["unit_tolerance"]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 0.5:
                raise ConfigError(f"{where}: unit_tolerance = {v!r}: expected a number in (0, 0.5]")
            kw["unit_tolerance"] = float(v)
        if "multi_sensor_packets_are_frames" in kw and not isinstance(kw["multi_sensor_packets_are_frames"], bool):
            raise ConfigError(f"{where}: multi_sensor_packets_are_frames: expected true or false")
        if "workers" in kw:
            v = kw["workers"]
            if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
                raise ConfigError(f"{where}: workers = {v!r}: expected a list of worker names or globs")
            kw["workers"] = tuple(v)
        for k in ("loads", "ocra"):
            if k in data and not isinstance(data[k], Mapping):
                raise ConfigError(f"{where}: [{k}] must be a table")
        oc = data.get("ocra", {})
        cf = oc.get("chunk_frames", 100)
        if isinstance(cf, bool) or not isinstance(cf, int) or not 1 <= cf <= 1_000_000:
            raise ConfigError(f"{where}: [ocra] chunk_frames = {cf!r}: expected a whole number from 1 to 1000000")
        for key, allowed in (("tables_version", None), ("interpolation", ("linear", "column"))):
            if key in oc and (not isinstance(oc[key], str) or (allowed and oc[key] not in allowed)):
                raise ConfigError(f"{where}: [ocra] {key} = {oc[key]!r}: expected "
                                  + (" or ".join(map(repr, allowed)) if allowed else "a table version name"))
        if "zones" in data:
            zs = []
            if not isinstance(data["zones"], list):
                raise ConfigError(f"{where}: zones must be a list of [[zones]] tables")
            for i, z in enumerate(data["zones"]):
                if not isinstance(z, Mapping) or not isinstance(z.get("angle"), str) \
                        or not isinstance(z.get("bounds_deg"), list) \
                        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in z["bounds_deg"]) \
                        or not isinstance(z.get("absolute", False), bool):
                    raise ConfigError(f"{where}: zones[{i}]: expected angle (a name), bounds_deg (a list of degrees) "
                                      "and optionally absolute (true/false)")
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
