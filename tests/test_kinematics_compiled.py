"""The compiled motion kernel (``kinematics/_compiled.py``) against the array form it replaces for long takes.

The oracle is ``solve(..., compiled=False)``: the array implementation as it was before
the compiled loop existed (``motion.py``, unchanged), run on the same synthetic 17-IMU
recording (smooth joint motion composed down the tree, random mountings, sensor noise)
with gaps, gimbal lock and exact identity frames. numba comes with the ``fast`` and
``cobot`` extras (CI installs ``cobot``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _synthetic import SyntheticSuit  # noqa: E402

from ergocap.body.model import FULL_SUIT, build_body_model  # noqa: E402
from ergocap.calibration import calibrate  # noqa: E402
from ergocap.kinematics import compute_kinematics  # noqa: E402
from ergocap.kinematics import _compiled, motion  # noqa: E402
from ergocap.kinematics.motion import build_model, solve  # noqa: E402
from ergocap.rotations import conjugate, from_euler, multiply  # noqa: E402


@pytest.fixture(scope="module")
def take():
    sim = SyntheticSuit(segments=FULL_SUIT, seed=3)
    suit, body = sim.suit(), build_body_model(FULL_SUIT)
    cal = calibrate(suit, {"npose": sim.recording(0.0, 400)}, body=body)
    model = build_model(body, cal)
    rec = sim.recording(6.0, 3000)
    return sim, suit, body, cal, model, rec


def _quats(model, suit, rec):
    q = motion._ordered_quats(rec, suit, model.segments).copy()
    rng = np.random.default_rng(0)
    q[100:130, 5] = np.nan  # a sensor gap (its chain's positions go NaN, other chains not)
    q[400, :] = np.nan  # a frame with every sensor missing
    q[500] = model.q_TRF_BCS * 0 + np.array([1.0, 0.0, 0.0, 0.0])  # exact identities (zeros in every product)
    # Gimbal lock of every joint: child = parent rotated 90° about each middle axis, exactly.
    qv = solve(model, q[600:601], compiled=False)[0][0]
    for _, _, p, c in model.joints:
        qv[c] = qv[p]
    q[600] = multiply(multiply(conjugate(model.q_VCS_ECS), qv), conjugate(model.q_TRF_BCS))
    q[700:710] = -q[700:710]  # the other hemisphere
    q[800:900] += rng.normal(scale=1e-3, size=q[800:900].shape)  # not unit: the kernel normalises like as_euler
    return q


def test_compiled_kernel_equals_the_array_form(take):
    _, suit, _, _, model, rec = take
    q = _quats(model, suit, rec)
    ref = solve(model, q, compiled=False)
    got = solve(model, q, compiled=True)
    for name, r, g in zip(("q_VCS_BCS", "angles_rad", "positions_m"), ref, got):
        assert r.shape == g.shape, name
        assert np.array_equal(np.isnan(r), np.isnan(g)), f"{name}: different gaps"
        assert np.nanmax(np.abs(r - g)) <= 1e-12, (name, np.nanmax(np.abs(r - g)))
    # the gap stays in its own chain: some positions of the gap frames are finite
    assert np.isfinite(got[2][110]).any() and np.isnan(got[2][110]).any()
    assert np.isnan(got[1][400]).all()


def test_every_block_length_and_offset(take):
    # The kernel works in blocks of 16 frames: takes that end mid-block, single frames and
    # slices that start off a block boundary give the array form's numbers too.
    _, suit, _, _, model, rec = take
    q = _quats(model, suit, rec)
    for start, n in ((0, 1), (0, 15), (0, 16), (0, 17), (95, 40), (398, 5), (599, 3), (801, 31)):
        ref = solve(model, q[start:start + n], compiled=False)
        got = solve(model, q[start:start + n], compiled=True)
        for r, g in zip(ref, got):
            assert np.array_equal(np.isnan(r), np.isnan(g)), (start, n)
            if np.isfinite(r).any():
                assert np.nanmax(np.abs(r - g)) <= 1e-12, (start, n)


def test_a_zero_joint_quaternion_gives_nan_as_the_array_form(take):
    # The compiled decomposition does not normalise (the angles are scale-free); a zero
    # quaternion must still be NaN, not an angle of 0.
    _, suit, _, _, model, rec = take
    q = _quats(model, suit, rec)[:20].copy()
    q[3, 2] = 0.0
    ref = solve(model, q, compiled=False)
    got = solve(model, q, compiled=True)
    assert np.isnan(ref[1][3]).any()
    for r, g in zip(ref, got):
        assert np.array_equal(np.isnan(r), np.isnan(g))


def test_gimbal_lock_and_proper_sequences():
    # Every sequence the decomposition knows, through angles at and near the lock.
    from ergocap.rotations import as_euler
    from ergocap.rotations.euler import SEQUENCES

    _compiled.kernel()
    rng = np.random.default_rng(1)
    for seq in SEQUENCES + tuple(s.upper() for s in SEQUENCES):
        proper = seq[0].lower() == seq[2].lower()
        mid = np.r_[0.0, np.pi, 1e-9, np.pi - 1e-9, rng.uniform(0, np.pi, 50)] if proper else \
            np.r_[np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, rng.uniform(-1.5, 1.5, 50)]
        ang = np.column_stack([rng.uniform(-3, 3, mid.size), mid, rng.uniform(-3, 3, mid.size)])
        q = from_euler(seq, ang)
        ref = as_euler(q, seq)
        got = np.array([_euler_compiled(x, seq) for x in q])
        assert np.max(np.abs(ref - got)) <= 1e-12, seq


def _euler_compiled(q, seq):
    """as_euler of one quaternion through the compiled kernel: a one-joint model on identity frames."""
    from types import SimpleNamespace

    from ergocap.rotations.euler import _parse

    ax, intrinsic = _parse(seq)
    m = SimpleNamespace(joints=[("j", "", 0, 1)], _seq_groups=((seq, np.array([0])),), _path=np.zeros((2, 2)))
    axes, ptr, idx = _compiled.plumbing(m)
    qin = np.array([[[1.0, 0, 0, 0], q]])
    eye = np.array([1.0, 0, 0, 0])
    out = (np.empty((1, 2, 4)), np.empty((1, 3)), np.empty((1, 0, 3)))
    _compiled.kernel()(qin, eye, np.tile(eye, (2, 1)), np.array([0]), np.array([1]), np.eye(3)[None], axes,
                       np.zeros(3, np.int64), np.arange(3), np.ones(3), np.array([0, 0]), np.zeros((2, 3)), ptr, idx,
                       np.zeros(0, np.int64), np.zeros((0, 3)), *out)
    return out[1][0]


def test_atan2_matches_libm_on_its_special_cases():
    _compiled.kernel()
    from numba import njit

    at2 = _compiled._atan2

    @njit
    def many(y, x):
        out = np.empty(y.size)
        for i in range(y.size):
            out[i] = at2(y[i], x[i])
        return out

    z = [0.0, -0.0, 1.0, -1.0, 1e-300, -1e300, np.inf, -np.inf, np.nan, 0.66, 2.414213562373095, 2.4142135623730954]
    y, x = (a.ravel() for a in np.meshgrid(z, z))
    rng = np.random.default_rng(2)
    y = np.r_[y, rng.normal(size=100_000), rng.uniform(-1, 1, 1000) * 1e-9]
    x = np.r_[x, rng.normal(size=100_000), rng.uniform(-1, 1, 1000)]
    got, ref = many(y, x), np.arctan2(y, x)
    fin = np.isfinite(x) & np.isfinite(y)
    assert np.array_equal(np.isnan(got[fin]), np.isnan(ref[fin]))
    assert np.nanmax(np.abs(got[fin] - ref[fin])) <= 4.5e-16
    zero = fin & (got == 0) | (np.abs(np.abs(got) - np.pi) < 1e-15)
    assert np.array_equal(np.signbit(got[zero]), np.signbit(ref[zero]))  # libm's signed zeros and ±π


def test_compute_kinematics_takes_the_compiled_path_for_long_takes(take, monkeypatch):
    _, suit, body, cal, model, rec = take
    monkeypatch.setattr(_compiled, "loaded", lambda: False)  # whatever ran before in this process
    calls = []
    real = motion._solve_compiled
    monkeypatch.setattr(motion, "_solve_compiled", lambda *a: calls.append(1) or real(*a))
    ref = compute_kinematics(rec, suit, cal, body, model=model)  # 51 000 quaternions: the array form
    assert calls == []
    monkeypatch.setattr(motion, "COMPILED_MIN_QUATERNIONS", 1)
    got = compute_kinematics(rec, suit, cal, body, model=model)
    assert calls == [1]  # one call over the whole take, no chunks
    np.testing.assert_allclose(got.angles_rad, ref.angles_rad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.positions_m, ref.positions_m, rtol=0, atol=1e-12)
