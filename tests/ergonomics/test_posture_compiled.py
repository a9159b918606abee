"""The compiled RULA/REBA scorers (``ergonomics._compiled``, what ``serve`` runs) = the array
form (``rula_scores``/``reba_scores``), exactly: grand score and valid flag of every frame
and side, on measured poses, on a simulated full-body suit and on random poses with gaps,
infinities and angles on the thresholds, for the default options and for every option set
away from its default."""

from __future__ import annotations

import numpy as np
import pytest

from ergocap.body.model import build_body_model
from ergocap.ergonomics import _compiled
from ergocap.ergonomics.reba import RebaConfig, reba_scores
from ergocap.ergonomics.rula import RulaConfig, rula_scores
from ergocap.kinematics.motion import build_model, solve
from ergocap.live.engine import identity_calibration
from ergocap.live.sources.sim import SimSource

RULA_OPTIONS = [{}, {"shoulder_raised": True}, {"arm_supported": True}, {"across_midline": True},
                {"legs_supported": False}, {"muscle_use_a": 1, "force_a": 2}, {"muscle_use_b": 1, "force_b": 3},
                {"neutral_tol_deg": 0.0, "abducted_deg": 45.0, "wrist_deviation_deg": 5.0, "twist_deg": 20.0,
                 "side_bend_deg": 5.0, "twist_end_range_deg": 30.0}]
REBA_OPTIONS = [{}, {"unilateral": True}, {"sitting": True}, {"load": 3, "coupling": 2, "activity": 3},
                {"shoulder_raised": True, "arm_supported": True}, {"rotated_deg": 10.0, "neutral_tol_deg": 0.0},
                {"arm_supported": True, "load": 1}]


def _agree(angles: np.ndarray, names: tuple[str, ...]) -> int:
    """Compare every side and option set; returns the frames scored (to show the data scores)."""
    scored = 0
    for scorer, sides_kernel, Config, options in ((rula_scores, _compiled.rula_sides, RulaConfig, RULA_OPTIONS),
                                                  (reba_scores, _compiled.reba_sides, RebaConfig, REBA_OPTIONS)):
        for opts in options:
            configs = [Config(side=s, **opts) for s in ("right", "left")]
            score, valid = sides_kernel(angles, names, configs)
            assert score.dtype == np.int8 and score.shape == valid.shape == (2, angles.shape[0])
            for k, c in enumerate(configs):
                ref = scorer(angles, names, c)
                assert np.array_equal(ref.valid, valid[k]), (scorer.__name__, c)
                assert np.array_equal(ref.score, score[k]), (scorer.__name__, c, np.flatnonzero(ref.score != score[k])[:5])
                scored += int(valid[k].sum())
    return scored


@pytest.fixture(scope="module", autouse=True)
def _kernels():
    assert _compiled.preload()  # numba is a declared dependency of the tests (extra fast, in dev)


def test_measured_drinking_trial(drinking):
    p, rec = drinking
    kin = p.kinematics(rec)  # upper limb: neck, trunk and legs absent, scored as assumed
    assert kin.angles_rad.shape[0] > 1000
    assert _agree(kin.angles_rad, kin.angle_names) > 1000


def test_simulated_full_body_suit():
    sim = SimSource(n_workers=2, rate_hz=100.0)  # 17 segments, physically simulated work motion
    segments = tuple(sim.make_packet(0, 0, 0.0).sensors)
    body = build_body_model(segments)
    model = build_model(body, identity_calibration(body.segments, "TRF"))
    order = [segments.index(s) for s in body.segments]
    q = np.stack([sim.make_packet(w, k, 0.0).quat[order] for w in range(2) for k in range(0, 3000, 3)])
    _, ang, _ = solve(model, q)
    assert np.isfinite(ang).all()
    assert _agree(ang, model.angle_names) > 4000


def test_random_poses_with_gaps_and_thresholds():
    rng = np.random.default_rng(15)
    names = tuple(sorted({t.format(s=s) for s in ("right", "left") for t in _compiled.RULA_SLOTS + _compiled.REBA_SLOTS}))
    n = 20_000
    a = np.radians(rng.uniform(-150.0, 150.0, (n, len(names))))
    # Angles exactly on the rules' thresholds (in degrees as np.degrees gives them back).
    thresholds = np.array([-60, -20, -10, -5, 0, 5, 10, 15, 20, 30, 45, 60, 90, 100], dtype=float)
    on = rng.random(a.shape) < 0.35
    a[on] = np.radians(rng.choice(thresholds, on.sum()))
    bad = rng.random(a.shape) < 0.003
    a[bad] = rng.choice([np.nan, np.inf, -np.inf, 1e308], bad.sum())  # 1e308 rad: an infinite angle in degrees
    with np.errstate(over="ignore"):
        assert _agree(a, names) > 100_000
    # Suits that lack body parts (scored from the assumed neutral angles) and one-armed ones.
    for keep in (lambda m: not m.startswith("neck"), lambda m: "knee" not in m and "trunk" not in m,
                 lambda m: not m.startswith("left"), lambda m: "elbow" not in m):
        cols = [i for i, m in enumerate(names) if keep(m)]
        with np.errstate(over="ignore"):
            assert _agree(a[:, cols], tuple(names[i] for i in cols)) > 0


def test_bad_chunk_shape_is_refused():
    with pytest.raises(ValueError, match="angle chunk"):
        _compiled.rula_sides(np.zeros((3, 2)), ("neck_flexion",), [RulaConfig()])
