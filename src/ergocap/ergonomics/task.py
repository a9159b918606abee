"""Task description files (TOML) for the OCRA index and the NIOSH lifting equation.

Every key is checked: an unknown key, a wrong type or an impossible value raises
:class:`ergocap.errors.ConfigError` naming the file and the key. The OCRA form::

    table_version = "iso11228-3:2007"        # or "ocra-updated:2008"
    force_interpolation = "linear"           # or "column" (optional)
    force_from_torques = "external"          # or "total": which joint torques become %MVC (docs/ergonomics.md)
    [shift]
    hours_without_adequate_recovery = 4      # or recovery_multiplier = 0.6
    duration_min = 480                       # optional: checks the tasks fit the shift
    [[tasks]]
    name = "assembly"
    net_duration_min = 440
    cycle_time_s = 30                        # or "measured": the period detected in the recording
    [tasks.right]                            # and/or [tasks.left]
    technical_actions = 20
    force_multiplier = 0.65                  # or borg = 2, or mvc_pct = 20, or a recording
    posture_multiplier = 0.7                 # or measured from a recording
    repetitiveness_multiplier = 0.7          # or same_actions_share = 0.6
    additional_multiplier = 1.0              # or additional_factors_share = 0.3
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError
from ..io.files import read_toml_file
from .ocra_tables import TABLES

__all__ = ["LimbTask", "OcraTask", "Shift", "TaskFile", "load_task", "task_from_dict", "MIN_ACTION_S",
           "FORCE_FROM_TORQUES"]

#: Shortest duration of one technical action accepted (s): more actions than
#: ``cycle_time_s / MIN_ACTION_S`` in a cycle cannot be performed (240 per minute, far
#: beyond the OCRA checklist's top class of > 70 per minute).
MIN_ACTION_S = 0.25

_GRIPS = ("pinch", "palmar", "hook")


@dataclass
class LimbTask:
    """What one upper limb does in one task.

    Attributes
    ----------
    technical_actions : int
        Technical actions per cycle ``n_TC``.
    force_multiplier, posture_multiplier, repetitiveness_multiplier, additional_multiplier : float or None
        Given directly (they then override any measurement).
    borg : float or None
        Time-weighted mean CR-10 rating of the cycle.
    borg_peak_share : float or None
        Share of the cycle at Borg >= 5 (the peak rule).
    mvc_pct : float or None
        Time-weighted mean %MVC, measured elsewhere.
    same_actions_share : float or None
        Share of the cycle spent repeating the same technical actions (ReM).
    additional_factors_share : float or None
        Share of the cycle with additional factors present (AdM).
    additional_factors : list of str
        Which ones (vibration, gloves, precision, cold, …), for the report.
    grips : dict
        ``{"pinch"|"palmar"|"hook": share of the cycle}`` (the hand part of PoM).
    """

    technical_actions: int
    force_multiplier: float | None = None
    posture_multiplier: float | None = None
    repetitiveness_multiplier: float | None = None
    additional_multiplier: float | None = None
    borg: float | None = None
    borg_peak_share: float | None = None
    mvc_pct: float | None = None
    same_actions_share: float | None = None
    additional_factors_share: float | None = None
    additional_factors: list[str] = field(default_factory=list)
    grips: dict[str, float] = field(default_factory=dict)


@dataclass
class OcraTask:
    """One repetitive task of the shift.

    Attributes
    ----------
    cycle_time_s : float or None
        None for ``cycle_time_s = "measured"``: the recording's detected period sets it
        (:meth:`TaskFile.with_cycle_time`), so the action frequency is the one measured.
    """

    name: str
    net_duration_min: float
    cycle_time_s: float | None
    limbs: dict[str, LimbTask]


@dataclass
class Shift:
    """Shift organisation (recovery and duration)."""

    hours_without_adequate_recovery: float | None = None
    recovery_multiplier: float | None = None
    duration_multiplier: float | None = None
    duration_min: float | None = None


#: Which part of the joint torques a recording's %MVC is computed from (``force_from_torques``):
#: ``external`` — the moments of the external wrench at the hand alone, against the EN 1005-3
#: limits derived for a force at the hand (the default; the arm's own weight is reported
#: beside it); ``total`` — the whole Newton-Euler moment, as thesis 3.4.4 did.
FORCE_FROM_TORQUES = ("external", "total")


@dataclass
class TaskFile:
    """A parsed OCRA task file.

    Attributes
    ----------
    force_from_torques : {"external", "total"}
        See :data:`FORCE_FROM_TORQUES`.
    """

    table_version: str
    shift: Shift
    tasks: list[OcraTask]
    force_interpolation: str = "linear"
    source: str = ""
    force_from_torques: str = "external"

    def with_cycle_time(self, task_name: str, cycle_time_s: float) -> "TaskFile":
        """A copy in which task ``task_name`` has this cycle time (a measured one).

        Raises
        ------
        ConfigError
            An unknown task, a cycle time that is not positive, or one too short for the
            task's technical actions.
        """
        import copy

        out = copy.deepcopy(self)
        t = next((t for t in out.tasks if t.name == task_name), None)
        if t is None:
            raise ConfigError(f"{self.source}: no task {task_name!r}")
        if not (math.isfinite(cycle_time_s) and cycle_time_s > 0):
            raise ConfigError(f"{self.source}: task {task_name!r}: cycle time {cycle_time_s!r} s must be positive")
        for side, lt in t.limbs.items():
            if lt.technical_actions * MIN_ACTION_S > cycle_time_s:
                raise ConfigError(f"{self.source}: task {task_name!r}.{side}: {lt.technical_actions} technical actions do "
                                  f"not fit the measured {cycle_time_s:.2f} s cycle")
        t.cycle_time_s = float(cycle_time_s)
        return out

    @property
    def measured_cycle(self) -> bool:
        """Whether the first task's cycle time is to be measured from the recording."""
        return self.tasks[0].cycle_time_s is None


_TOP = {"table_version", "force_interpolation", "force_from_torques", "shift", "tasks"}
_SHIFT = {"hours_without_adequate_recovery", "recovery_multiplier", "duration_multiplier", "duration_min"}
_TASK = {"name", "net_duration_min", "cycle_time_s", "right", "left"}
_MULTS = ("force_multiplier", "posture_multiplier", "repetitiveness_multiplier", "additional_multiplier")
_LIMB = {"technical_actions", *_MULTS, "borg", "borg_peak_share", "mvc_pct", "same_actions_share",
         "additional_factors_share", "additional_factors", "grips"}


class _Ctx:
    def __init__(self, src: str) -> None:
        self.src = src

    def err(self, where: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.src}: {where}: {msg}")

    def keys(self, d: Any, allowed: set[str], where: str) -> Mapping[str, Any]:
        if not isinstance(d, Mapping):
            raise self.err(where, f"expected a table, got {type(d).__name__}")
        bad = sorted(set(d) - allowed)
        if bad:
            raise self.err(where, f"unknown key{'s' if len(bad) > 1 else ''} {', '.join(map(repr, bad))} "
                                  f"(allowed: {', '.join(sorted(allowed))})")
        return d

    def num(self, d: Mapping, key: str, where: str, lo: float | None = None, hi: float | None = None,
            lo_open: bool = False, required: bool = False) -> float | None:
        if key not in d:
            if required:
                raise self.err(where, f"missing required key {key!r}")
            return None
        v = d[key]
        try:
            # math.isfinite and float() overflow on a TOML integer past float range (10**400).
            ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
        except OverflowError:
            ok = False
        if not ok:
            raise self.err(f"{where}.{key}", f"expected a finite number, got {str(v)[:40]!r}")
        v = float(v)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise self.err(f"{where}.{key}", f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            raise self.err(f"{where}.{key}", f"must be <= {hi:g}, got {v:g}")
        return v


def _limb(c: _Ctx, d: Any, where: str, cycle_time_s: float | None) -> LimbTask:
    d = c.keys(d, _LIMB, where)
    if "technical_actions" not in d:
        raise c.err(where, "missing required key 'technical_actions'")
    na = d["technical_actions"]
    if isinstance(na, bool) or not isinstance(na, int):
        raise c.err(f"{where}.technical_actions", f"expected a whole number, got {na!r}")
    if na < 1:
        raise c.err(f"{where}.technical_actions", f"must be >= 1, got {na}")
    if cycle_time_s is not None and na * MIN_ACTION_S > cycle_time_s:
        raise c.err(f"{where}.technical_actions",
                    f"{na} actions do not fit a {cycle_time_s:g} s cycle (at most {int(cycle_time_s / MIN_ACTION_S)}: "
                    f"a technical action takes at least {MIN_ACTION_S} s)")
    lt = LimbTask(technical_actions=na)
    for k in _MULTS:
        setattr(lt, k, c.num(d, k, where, 0.0, 1.0, lo_open=(k != "force_multiplier")))
    lt.borg = c.num(d, "borg", where, 0.0, 10.0)
    lt.borg_peak_share = c.num(d, "borg_peak_share", where, 0.0, 1.0)
    lt.mvc_pct = c.num(d, "mvc_pct", where, 0.0, 100.0)
    lt.same_actions_share = c.num(d, "same_actions_share", where, 0.0, 1.0)
    lt.additional_factors_share = c.num(d, "additional_factors_share", where, 0.0, 1.0)
    af = d.get("additional_factors", [])
    if not isinstance(af, list) or not all(isinstance(x, str) for x in af):
        raise c.err(f"{where}.additional_factors", f"expected a list of names, got {af!r}")
    lt.additional_factors = list(af)
    g = c.keys(d.get("grips", {}), set(_GRIPS), f"{where}.grips")
    lt.grips = {k: c.num(g, k, f"{where}.grips", 0.0, 1.0) for k in g}  # type: ignore[misc]
    return lt


def task_from_dict(d: Mapping[str, Any], source: str = "<task>") -> TaskFile:
    """Validate a parsed task mapping (see the module docstring for the keys).

    Raises
    ------
    ConfigError
        Naming ``source`` and the offending key.
    """
    c = _Ctx(source)
    c.keys(d, _TOP, "top level")
    ver = d.get("table_version", "iso11228-3:2007")
    if not isinstance(ver, str) or ver not in TABLES:
        raise c.err("table_version", f"unknown {ver!r}; known: {', '.join(TABLES)}")
    interp = d.get("force_interpolation", "linear")
    if interp not in ("linear", "column"):
        raise c.err("force_interpolation", f"must be 'linear' or 'column', got {interp!r}")
    fft = d.get("force_from_torques", "external")
    if fft not in FORCE_FROM_TORQUES:
        raise c.err("force_from_torques", f"must be one of {', '.join(map(repr, FORCE_FROM_TORQUES))}, got {fft!r}")
    sd = c.keys(d.get("shift", {}), _SHIFT, "[shift]")
    shift = Shift(
        hours_without_adequate_recovery=c.num(sd, "hours_without_adequate_recovery", "[shift]", 0.0, 8.0),
        recovery_multiplier=c.num(sd, "recovery_multiplier", "[shift]", 0.0, 1.0),
        duration_multiplier=c.num(sd, "duration_multiplier", "[shift]", 0.0, 2.0, lo_open=True),
        duration_min=c.num(sd, "duration_min", "[shift]", 0.0, 24 * 60.0, lo_open=True),
    )
    if shift.hours_without_adequate_recovery is None and shift.recovery_multiplier is None:
        raise c.err("[shift]", "give hours_without_adequate_recovery (0-8) or recovery_multiplier")
    tl = d.get("tasks")
    if not isinstance(tl, list) or not tl:
        raise c.err("[[tasks]]", "at least one [[tasks]] table is required")
    tasks: list[OcraTask] = []
    for i, t in enumerate(tl):
        where = f"[[tasks]] #{i + 1}"
        if isinstance(t, Mapping) and isinstance(t.get("name"), str) and t["name"]:
            where += f" ({t['name']})"
        t = c.keys(t, _TASK, where)
        name = t.get("name", f"task{i + 1}")
        if not isinstance(name, str) or not name:
            raise c.err(f"{where}.name", f"expected a non-empty string, got {name!r}")
        where = f"[[tasks]] #{i + 1} ({name})"  # noqa: F841 - same label as above once validated
        dur = c.num(t, "net_duration_min", where, 0.0, 24 * 60.0, lo_open=True, required=True)
        if t.get("cycle_time_s") == "measured":
            if i > 0:
                raise c.err(f"{where}.cycle_time_s", "only the first task (the one the recording shows) can be "
                                                     "'measured'; give the others in seconds")
            ct = None
        else:
            ct = c.num(t, "cycle_time_s", where, 0.0, None, lo_open=True, required=True)
        assert dur is not None
        limbs = {s: _limb(c, t[s], f"{where}.{s}", ct) for s in ("right", "left") if s in t}
        if not limbs:
            raise c.err(where, "needs a [tasks.right] and/or [tasks.left] table")
        tasks.append(OcraTask(name, dur, ct, limbs))
    total = sum(t.net_duration_min for t in tasks)
    if total > 24 * 60:
        raise c.err("[[tasks]]", f"net durations add up to {total:g} min, more than a day")
    if shift.duration_min is not None and total > shift.duration_min:
        raise c.err("[[tasks]]", f"net durations add up to {total:g} min, more than [shift] duration_min "
                                 f"= {shift.duration_min:g}")
    return TaskFile(ver, shift, tasks, interp, source, fft)


def load_task(path: str | Path) -> TaskFile:
    """Read and validate an OCRA task file.

    Raises
    ------
    InputError, ConfigError
        Unreadable TOML, unknown keys or impossible values, naming the file and key.
    """
    path = Path(path)
    return task_from_dict(read_toml_file(path, "task file"), str(path))
