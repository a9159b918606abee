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
from ._jit import jit

__all__ = ["FailSafeConfig", "HumanCheck", "Watchdog", "WatchdogEvent", "FAULTS", "check_arm_kernel"]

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


#: Fault codes of :func:`check_arm_kernel` (0: plausible) and their messages (``value``, limit).
FAULTS = {
    1: "human data has NaN (a sensor gap or an uncalibrated segment)",
    2: "arm segment length off by {value_mm:.0f} mm (limit {limit_mm:.0f} mm)",
    3: "arm {value:.2f} m from the robot base (limit {limit:g} m): registration lost",
    4: "arm point jumped at {value:.1f} m/s (limit {limit:g} m/s)",
    5: "the guiding hand has no position: cannot register the arm to the handle",
}


@jit
def check_arm_kernel(arm: Array, t: float, state: Array, ref_len: Array, prev: Array, limits: Array,
                     value: Array) -> int:
    """Plausibility of one registered arm (4, 3) at sample time ``t``; a code of :data:`FAULTS`.

    ``state`` = ``(reference lengths set, previous sample set, previous time)``, with
    ``ref_len`` (3,) and ``prev`` (4, 3) kept between calls; ``limits`` =
    ``(length tolerance m, range m, speed m/s)``; the offending value goes to ``value[0]``.
    """
    for i in range(4):
        for k in range(3):
            if not np.isfinite(arm[i, k]):
                state[1] = 0.0
                return 1
    dl = 0.0
    for i in range(3):
        L = np.sqrt((arm[i + 1, 0] - arm[i, 0]) ** 2 + (arm[i + 1, 1] - arm[i, 1]) ** 2
                    + (arm[i + 1, 2] - arm[i, 2]) ** 2)
        if state[0] == 0.0:
            ref_len[i] = L
        dl = max(dl, abs(L - ref_len[i]))
    state[0] = 1.0
    if dl > limits[0]:
        value[0] = dl
        return 2
    rmax = 0.0
    for i in range(4):
        rmax = max(rmax, np.sqrt(arm[i, 0] ** 2 + arm[i, 1] ** 2 + arm[i, 2] ** 2))
    if rmax > limits[1]:
        value[0] = rmax
        return 3
    code = 0
    dt = t - state[2]
    if state[1] != 0.0 and dt > 0.0:
        vmax = 0.0
        for i in range(4):
            vmax = max(vmax, np.sqrt((arm[i, 0] - prev[i, 0]) ** 2 + (arm[i, 1] - prev[i, 1]) ** 2
                                     + (arm[i, 2] - prev[i, 2]) ** 2) / dt)
        if vmax > limits[2]:
            value[0] = vmax
            code = 4
    for i in range(4):
        for k in range(3):
            prev[i, k] = arm[i, k]
    state[1] = 1.0
    state[2] = t
    return code


class HumanCheck:
    """Plausibility of each human sample (right arm in RCS, shoulder → hand tip rows).

    Segment lengths are compared with the first good sample's (:attr:`ref_lengths`);
    speeds with the previous sample.
    """

    def __init__(self, config: FailSafeConfig) -> None:
        self.config = config
        self._state = np.zeros(3)
        self.ref_lengths = np.zeros(3)
        self._prev = np.zeros((4, 3))
        self._limits = np.array([config.length_tolerance_m, config.max_range_m, config.max_speed_m_s])
        self._value = np.zeros(1)
        self.last_code = 0

    def reset(self) -> None:
        """Forget the previous sample (a jump across a reset is not a jump)."""
        self._state[1] = 0.0

    def code(self, arm_RCS: Array, sample_time_s: float) -> int:
        """The fault code of :data:`FAULTS` (0: plausible); the 100 Hz hot path."""
        self.last_code = check_arm_kernel(arm_RCS, sample_time_s, self._state, self.ref_lengths, self._prev,
                                          self._limits, self._value)
        return self.last_code

    def message(self, code: int) -> str | None:
        """The reason of a fault code, with its value and limit."""
        if code == 0:
            return None
        c, v = self.config, float(self._value[0])
        lim = {2: c.length_tolerance_m, 3: c.max_range_m, 4: c.max_speed_m_s}.get(code, 0.0)
        return FAULTS[code].format(value=v, value_mm=v * 1e3, limit=lim, limit_mm=lim * 1e3)

    def __call__(self, arm_RCS: Array, sample_time_s: float) -> str | None:
        """None when plausible, else the reason."""
        return self.message(self.code(arm_RCS, sample_time_s))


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
        self._max_age_s = config.max_age_ms * 1e-3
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
        if fault is None and not self.tripped and self.alpha == 1.0 and age_s <= self._max_age_s:
            self._last = now  # the common case, armed and fresh: nothing to ramp
            return 1.0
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
