"""Fail-safe: stale, NaN or impossible human data ramps τ_null to zero within the ramp, and says so."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ergocap.errors import ConfigError
from ergocap.robot import FailSafeConfig, Watchdog
from ergocap.robot.failsafe import HumanCheck

ARM = np.array([[0.8, 0.4, 0.9], [0.8, 0.4, 0.6], [0.8, 0.4, 0.35], [0.8, 0.4, 0.17]])


def _armed(cfg: FailSafeConfig) -> Watchdog:
    wd = Watchdog(cfg)
    t = 0.0
    while wd.alpha < 1.0:
        wd.update(t, 0.005, None)
        t += 1e-3
    assert t < (cfg.rearm_ms + cfg.ramp_up_ms) * 1e-3 + 0.01
    wd._t = t
    return wd


def test_stale_data_trips_and_ramps_to_zero_within_the_ramp():
    cfg = FailSafeConfig()
    events = []
    wd = _armed(cfg)
    wd.on_event = events.append
    t = wd._t
    age = 0.0
    alphas = []
    while True:
        a = wd.update(t, age, None)
        alphas.append(a)
        if age > cfg.max_age_ms * 1e-3 and a == 0.0:
            break
        t += 1e-3
        age += 1e-3
    trip = next(i for i, a in enumerate(alphas) if a < 1.0)
    assert trip == pytest.approx(51, abs=1)  # the first cycle with data older than 50 ms
    assert len(alphas) - 1 - trip <= cfg.ramp_down_ms  # zero within the ramp (10 cycles of 1 ms)
    assert np.all(np.diff(alphas[trip - 1:]) < 0)  # a ramp, not a step
    assert [e.kind for e in events] == ["tripped"] and "old" in events[0].reason
    assert wd.trips == 1


def test_one_cycle_ramp_is_a_step_at_the_next_cycle():
    wd = _armed(FailSafeConfig(ramp_down_ms=1.0))
    assert wd.update(wd._t, math.inf, None) == 0.0


def test_rearms_only_after_good_data_for_rearm_ms_then_ramps_up():
    cfg = FailSafeConfig(rearm_ms=100.0, ramp_up_ms=50.0)
    wd = _armed(cfg)
    t = wd._t
    for _ in range(20):
        wd.update(t, 1.0, None)
        t += 1e-3
    assert wd.alpha == 0.0 and wd.tripped
    n = 0
    while wd.alpha < 1.0:
        wd.update(t, 0.002, None)
        t += 1e-3
        n += 1
    assert 100 + 50 - 2 <= n <= 100 + 50 + 2
    assert [e.kind for e in wd.events][-2:] == ["tripped", "rearmed"]


@pytest.mark.parametrize("case,code,word", [("nan", 1, "NaN"), ("length", 2, "length"), ("range", 3, "registration"),
                                            ("jump", 4, "jumped")])
def test_implausible_arms(case, code, word):
    chk = HumanCheck(FailSafeConfig())
    assert chk.code(ARM, 0.0) == 0
    assert chk.code(ARM + [0.001, 0, 0], 0.01) == 0  # 0.1 m/s: plausible
    bad = ARM.copy()
    if case == "nan":
        bad[2, 1] = np.nan
    elif case == "length":
        bad[3] += [0.0, 0.0, -0.05]  # hand 5 cm longer
    elif case == "range":
        bad = bad + [5.0, 0.0, 0.0]
    else:
        bad = bad + [0.2, 0.0, 0.0]  # 20 cm in 10 ms: 20 m/s
    got = chk.code(bad, 0.02)
    assert got == code
    assert word in chk.message(got)


def test_config_validation():
    with pytest.raises(ConfigError, match="max_age_ms"):
        FailSafeConfig(max_age_ms=0)
    with pytest.raises(ConfigError, match="unknown"):
        FailSafeConfig.from_dict({"max_age": 50})
    assert FailSafeConfig.from_dict({"max_age_ms": 20}).max_age_ms == 20.0
