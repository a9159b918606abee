"""Fail-safe of the null-space command: stale, missing or impossible human data ramps it to zero.

The null-space torque pushes the robot's links away from where the suit says the arm
is; if that is wrong it pushes for no reason. Every robot cycle the watchdog looks at
the newest human sample (its age on the controller clock; NaN; segment lengths against
the first good sample; point speeds between consecutive samples, which catch jumps) and
scales ``τ_null`` by ``α ∈ [0, 1]``:

- a fault drops ``α`` linearly to 0 within ``ramp_down_ms`` (default 10 ms: one cycle of
  the 100 Hz suit stream, ten robot cycles — a step would break the robot's torque-rate
  limit of 1 N·m per ms at the gain ``h = 3``; set 1 ms for a step at the next cycle);
- once the data is good again for ``rearm_ms``, ``α`` ramps back up over ``ramp_up_ms``.

Each trip and re-arm is an event with its reason (``on_event``: the CLI prints it on
stderr) and counted. The check of a sample runs once per new counter (100 Hz), the ramp
every cycle (a few float operations).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError

__all__ = ["FailSafeConfig", "HumanCheck", "Watchdog", "WatchdogEvent"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FailSafeConfig:
    """Limits of the human data and the ramp times.

    Attributes
    ----------
    max_age_ms : float
        Newest sample older than this (controller clock) is a fault.
    ramp_down_ms, ramp_up_ms : float
        Time for ``α`` to go 1 → 0 on a fault, and 0 → 1 after re-arming.
    rearm_ms : float
        Good data needed for this long before ramping up again.
    length_tolerance_m : float
        Allowed change of a right-arm segment length against the first good sample (the
        kinematics stage's segments are rigid, so any change means broken data).
    max_speed_m_s : float
        Fastest plausible arm-point speed between consecutive samples (jumps above).
    max_range_m : float
        Arm points farther than this from the robot base mean a broken registration.
    """

    max_age_ms: float = 50.0
    ramp_down_ms: float = 10.0
    ramp_up_ms: float = 300.0
    rearm_ms: float = 200.0
    length_tolerance_m: float = 0.03
    max_speed_m_s: float = 8.0
    max_range_m: float = 3.0

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"fail-safe config: {k} = {v!r}: expected a positive number")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, where: str = "failsafe") -> "FailSafeConfig":
        if not data:
            return cls()
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"{where}: unknown keys {sorted(unknown)}; expected {sorted(cls.__dataclass_fields__)}")
        try:
            return cls(**{k: float(v) for k, v in data.items()})
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: every value must be a number") from None


@dataclass(frozen=True)
class WatchdogEvent:
    """A trip (``"tripped"``) or re-arm (``"rearmed"``) at controller time ``time_s``."""

    time_s: float
    kind: str
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {"time_s": self.time_s, "kind": self.kind, "reason": self.reason}


class HumanCheck:
    """Plausibility of one human sample (right arm in RCS, shoulder → hand tip rows)."""

    def __init__(self, config: FailSafeConfig) -> None:
        self.config = config
        self.ref_lengths: Array | None = None
        self._prev: Array | None = None
        self._prev_t = 0.0

    def reset(self) -> None:
        self._prev = None

    def __call__(self, arm_RCS: Array, sample_time_s: float) -> str | None:
        """None when plausible, else the reason."""
        c = self.config
        if not np.isfinite(arm_RCS).all():
            self._prev = None
            return "human data has NaN (a sensor gap or an uncalibrated segment)"
        seg = arm_RCS[1:] - arm_RCS[:-1]
        lengths = np.sqrt((seg * seg).sum(1))
        if self.ref_lengths is None:
            self.ref_lengths = lengths.copy()
        dl = np.abs(lengths - self.ref_lengths).max()
        if dl > c.length_tolerance_m:
            return f"arm segment length off by {dl * 1000:.0f} mm (limit {c.length_tolerance_m * 1000:.0f} mm)"
        r = float(np.sqrt((arm_RCS * arm_RCS).sum(1)).max())
        if r > c.max_range_m:
            return f"arm {r:.2f} m from the robot base (limit {c.max_range_m} m): registration lost"
        reason = None
        if self._prev is not None:
            dt = sample_time_s - self._prev_t
            if dt > 0:
                d = arm_RCS - self._prev
                v = float(np.sqrt((d * d).sum(1)).max()) / dt
                if v > c.max_speed_m_s:
                    reason = f"arm point jumped at {v:.1f} m/s (limit {c.max_speed_m_s} m/s)"
        self._prev = arm_RCS.copy()
        self._prev_t = sample_time_s
        return reason


class Watchdog:
    """``α`` of the null-space command, updated every robot cycle; never blocks.

    Parameters
    ----------
    config : FailSafeConfig
    on_event : callable, optional
        Called with each :class:`WatchdogEvent` (the CLI prints them).
    """

    def __init__(self, config: FailSafeConfig, on_event: Callable[[WatchdogEvent], None] | None = None) -> None:
        self.config = config
        self.on_event = on_event
        self.alpha = 0.0  # nothing is trusted before the first good sample
        self.tripped = True
        self.reason = "no human data yet"
        self.trips = 0
        self.events: list[WatchdogEvent] = []
        self._good_since: float | None = None
        self._last: float | None = None
        self._down = 1e3 / config.ramp_down_ms  # per second
        self._up = 1e3 / config.ramp_up_ms

    def _event(self, now: float, kind: str, reason: str) -> None:
        ev = WatchdogEvent(now, kind, reason)
        if len(self.events) < 10000:
            self.events.append(ev)
        if self.on_event is not None:
            self.on_event(ev)

    def update(self, now: float, age_s: float, fault: str | None) -> float:
        """One cycle: the newest sample's age and its check result → ``α``."""
        dt = 0.0 if self._last is None else min(max(now - self._last, 0.0), 0.1)
        self._last = now
        if fault is None and age_s > self.config.max_age_ms * 1e-3:
            fault = ("no human data yet" if math.isinf(age_s)
                     else f"human data {age_s * 1e3:.0f} ms old (limit {self.config.max_age_ms:g} ms)")
        if fault is not None:
            self._good_since = None
            if not self.tripped:
                self.tripped = True
                self.trips += 1
                self.reason = fault
                self._event(now, "tripped", fault)
            # First cycle of a fault already steps down: zero within ramp_down_ms.
            self.alpha = max(0.0, self.alpha - max(dt, 1e-3) * self._down)
            return self.alpha
        if self.tripped:
            if self._good_since is None:
                self._good_since = now
            if now - self._good_since >= self.config.rearm_ms * 1e-3:
                self.tripped = False
                self._event(now, "rearmed", f"human data good for {self.config.rearm_ms:g} ms")
                self.reason = ""
            return self.alpha if not self.tripped else max(0.0, self.alpha - dt * self._down)
        self.alpha = min(1.0, self.alpha + dt * self._up)
        return self.alpha
