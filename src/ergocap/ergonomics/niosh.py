"""Revised NIOSH lifting equation (Waters et al. 1993; NIOSH Pub. 94-110, rev. 2021), metric.

``RWL = LC · HM · VM · DM · AM · FM · CM`` and ``LI = load / RWL``; the composite index
of several lifts is not implemented (each lift is scored on its own). Tables from
``shared/reference/ergonomics_tables.md`` §4 ([A], public domain).

Task file::

    [[lifts]]
    name = "tote to conveyor"
    load_kg = 8
    horizontal_cm = 20       # H, hands to mid-ankles
    vertical_cm = 75         # V, hands height at the origin
    travel_cm = 20           # D, vertical travel
    asymmetry_deg = 90       # A
    frequency_per_min = 10
    duration = "long"        # "short" (<= 1 h), "moderate" (1-2 h), "long" (2-8 h)
    coupling = "fair"        # "good", "fair", "poor"
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..io.files import read_toml_file
from ..errors import ConfigError

__all__ = ["LiftingTask", "lifting_index", "load_lifting_tasks", "FM_TABLE", "SOURCE"]

SOURCE = "Revised NIOSH lifting equation, Waters et al. 1993; NIOSH Pub. 94-110 (rev. 9/2021, public domain)"
LC_KG = 23.0

_FM_F = (0.2, 0.5, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)
#: FM by frequency row (lifts/min, _FM_F) × (short V<75, short V>=75, moderate V<75, moderate V>=75, long V<75, long V>=75).
FM_TABLE = np.array([
    [1.00, 1.00, 0.95, 0.95, 0.85, 0.85], [0.97, 0.97, 0.92, 0.92, 0.81, 0.81], [0.94, 0.94, 0.88, 0.88, 0.75, 0.75],
    [0.91, 0.91, 0.84, 0.84, 0.65, 0.65], [0.88, 0.88, 0.79, 0.79, 0.55, 0.55], [0.84, 0.84, 0.72, 0.72, 0.45, 0.45],
    [0.80, 0.80, 0.60, 0.60, 0.35, 0.35], [0.75, 0.75, 0.50, 0.50, 0.27, 0.27], [0.70, 0.70, 0.42, 0.42, 0.22, 0.22],
    [0.60, 0.60, 0.35, 0.35, 0.18, 0.18], [0.52, 0.52, 0.30, 0.30, 0.00, 0.15], [0.45, 0.45, 0.26, 0.26, 0.00, 0.13],
    [0.41, 0.41, 0.00, 0.23, 0.00, 0.00], [0.37, 0.37, 0.00, 0.21, 0.00, 0.00], [0.00, 0.34, 0.00, 0.00, 0.00, 0.00],
    [0.00, 0.31, 0.00, 0.00, 0.00, 0.00], [0.00, 0.28, 0.00, 0.00, 0.00, 0.00],
])
_DUR = {"short": 0, "moderate": 1, "long": 2}
_CM = {"good": (1.00, 1.00), "fair": (0.95, 1.00), "poor": (0.90, 0.90)}


@dataclass(frozen=True)
class LiftingTask:
    """One lift, metric units (see the module docstring)."""

    load_kg: float
    horizontal_cm: float
    vertical_cm: float
    travel_cm: float
    asymmetry_deg: float
    frequency_per_min: float
    duration: str
    coupling: str
    name: str = "lift"


def _fm(f: float, duration: str, v_cm: float) -> float:
    # The manual does not interpolate between rows: the next higher tabulated frequency applies.
    if f > _FM_F[-1]:
        return 0.0
    row = int(np.searchsorted(_FM_F, max(f, 0.2) - 1e-12))
    return float(FM_TABLE[row, 2 * _DUR[duration] + (1 if v_cm >= 75 else 0)])


def lifting_index(task: LiftingTask) -> dict[str, Any]:
    """RWL, LI and every multiplier of one lift.

    Returns
    -------
    dict
        ``rwl_kg``, ``lifting_index``, ``lc_kg``, ``hm``, ``vm``, ``dm``, ``am``, ``fm``,
        ``cm``, ``interpretation`` and ``source``.
    """
    t = task
    hm = 1.0 if t.horizontal_cm < 25 else (0.0 if t.horizontal_cm > 63 else 25.0 / t.horizontal_cm)
    vm = 0.0 if t.vertical_cm > 175 else max(0.0, 1 - 0.003 * abs(t.vertical_cm - 75))
    dm = 1.0 if t.travel_cm < 25 else (0.0 if t.travel_cm > 175 else 0.82 + 4.5 / t.travel_cm)
    dm = min(dm, 1.0)
    am = 0.0 if t.asymmetry_deg > 135 else 1 - 0.0032 * t.asymmetry_deg
    fm = _fm(t.frequency_per_min, t.duration, t.vertical_cm)
    cm = _CM[t.coupling][1 if t.vertical_cm >= 75 else 0]
    rwl = LC_KG * hm * vm * dm * am * fm * cm
    li = t.load_kg / rwl if rwl > 0 else float("inf")
    interp = "nominal" if li <= 1 else ("increased risk" if li <= 3 else "many workers at elevated risk")
    return {"name": t.name, "rwl_kg": rwl, "lifting_index": li, "lc_kg": LC_KG, "hm": hm, "vm": vm, "dm": dm,
            "am": am, "fm": fm, "cm": cm, "interpretation": interp, "inputs": asdict(t), "source": SOURCE}


_KEYS = {"name", "load_kg", "horizontal_cm", "vertical_cm", "travel_cm", "asymmetry_deg", "frequency_per_min",
         "duration", "coupling"}


def _lift(d: Mapping[str, Any], where: str) -> LiftingTask:
    if not isinstance(d, Mapping):
        raise ConfigError(f"{where}: expected a [[lifts]] table, got {type(d).__name__}")
    bad = sorted(set(d) - _KEYS)
    if bad:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(map(repr, bad))} (allowed: {', '.join(sorted(_KEYS))})")
    vals: dict[str, Any] = {}
    for k in ("load_kg", "horizontal_cm", "vertical_cm", "travel_cm", "asymmetry_deg", "frequency_per_min"):
        if k not in d:
            raise ConfigError(f"{where}: missing required key {k!r}")
        v = d[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ConfigError(f"{where}.{k}: expected a finite number >= 0, got {v!r}")
        vals[k] = float(v)
    if vals["horizontal_cm"] <= 0:
        raise ConfigError(f"{where}.horizontal_cm: must be > 0, got {vals['horizontal_cm']:g}: H is the horizontal "
                          "distance from the mid-point between the ankles to the hands, never 0 (the equation takes "
                          "values under 25 cm as 25 cm)")
    if vals["load_kg"] <= 0:
        raise ConfigError(f"{where}.load_kg: must be > 0, got {vals['load_kg']:g}")
    if vals["asymmetry_deg"] > 180:
        raise ConfigError(f"{where}.asymmetry_deg: must be <= 180, got {vals['asymmetry_deg']:g}")
    dur = d.get("duration", "long")
    if not isinstance(dur, str) or dur not in _DUR:
        raise ConfigError(f"{where}.duration: must be one of {', '.join(_DUR)}, got {dur!r}")
    cp = d.get("coupling", "fair")
    if not isinstance(cp, str) or cp not in _CM:
        raise ConfigError(f"{where}.coupling: must be one of {', '.join(_CM)}, got {cp!r}")
    name = d.get("name", "lift")
    if not isinstance(name, str):
        raise ConfigError(f"{where}.name: expected a string, got {name!r}")
    return LiftingTask(duration=dur, coupling=cp, name=name, **vals)


def load_lifting_tasks(path: str | Path) -> list[LiftingTask]:
    """Read ``[[lifts]]`` tables from a TOML file (unknown keys and bad values raise ConfigError)."""
    path = Path(path)
    d = read_toml_file(path, "lifting task file")
    bad = sorted(set(d) - {"lifts"})
    if bad:
        raise ConfigError(f"{path}: unknown top-level key(s) {', '.join(map(repr, bad))} (expected [[lifts]])")
    lifts = d.get("lifts")
    if not isinstance(lifts, list) or not lifts:
        raise ConfigError(f"{path}: at least one [[lifts]] table is required")
    return [_lift(x, f"{path}: [[lifts]] #{i + 1}") for i, x in enumerate(lifts)]
