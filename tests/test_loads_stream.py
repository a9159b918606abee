"""The loads stage's derivative filter as a stream: block splits, scipy's own filter, short takes.

Batch joint loads are :class:`~ergocap.loads.LoadsStream` over the whole take and the
live stage calls the same stream frame by frame, so these properties are what make
live = batch for the moments.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_filter

from ergocap.body import build_body_model
from ergocap.loads import (
    POLYORDER, LoadsConfig, LoadsStream, build_loads_model, com_positions, compute_loads, savgol_window, solve,
)
from ergocap.rotations import conjugate, from_axis_angle, identity, multiply

from .test_loads import ARM, _kinematics

RATE = 100.0


def _swing(n: int, seed: int = 0):
    """A flexion-abduction swing of the whole arm with noise, as a kinematics result."""
    body = build_body_model(ARM, 1.75)
    t = np.arange(n) / RATE
    rng = np.random.default_rng(seed)
    a = 0.8 * np.sin(2 * np.pi * 0.4 * t) + 0.01 * rng.standard_normal(n)
    b = 0.3 * np.sin(2 * np.pi * 0.7 * t + 0.5)
    q = identity((n, 4))
    qa = from_axis_angle(np.array([0, -1.0, 0]), a)
    qb = from_axis_angle(np.array([-1.0, 0, 0]), b)
    q[:, 1:] = multiply(qb, qa)[:, None]
    # Sign flips (q and -q are one rotation) at random samples: the stream must undo them.
    flip = rng.random(n) < 0.05
    q[flip, 1:] *= -1
    return body, _kinematics(body, t, q)


def _stream(body, kin, cfg, blocks):
    model = build_loads_model(body, cfg, None)
    com = com_positions(model, kin.q_VCS_BCS, kin.positions_m, kin.point_names)
    st = LoadsStream(model, RATE, cfg.cutoff_hz, with_wrench=False)
    out = np.full((kin.time_s.size, len(model.names)), np.nan)
    a = 0
    for b in blocks:
        r = st.update(kin.q_VCS_BCS[a:b], com[a:b])
        out[r.start:r.start + len(r)] = r.torques_Nm
        a = b
    r = st.finish()
    out[r.start:r.start + len(r)] = r.torques_Nm
    assert st.rows_out == kin.time_s.size
    return out


def test_any_block_split_gives_the_batch_moments():
    body, kin = _swing(900)
    cfg = LoadsConfig(mass_kg=75)
    batch = compute_loads(kin, body, cfg).torques_Nm
    rng = np.random.default_rng(3)
    for _ in range(4):
        cuts = np.sort(rng.choice(np.arange(1, 900), size=int(rng.integers(5, 80)), replace=False))
        got = _stream(body, kin, cfg, [*cuts.tolist(), 900])
        np.testing.assert_allclose(got, batch, atol=1e-9, rtol=0)
    np.testing.assert_allclose(_stream(body, kin, cfg, list(range(1, 901))), batch, atol=1e-9, rtol=0)  # frame by frame


def test_moments_equal_the_kernel_on_scipys_savitzky_golay_derivatives():
    # Independent oracle: scipy.signal.savgol_filter (mode="interp": centred fits inside,
    # the edge windows' polynomial evaluated off-centre), on the continuous quaternions.
    body, kin = _swing(600, seed=1)
    cfg = LoadsConfig(mass_kg=70)
    model = build_loads_model(body, cfg, None)
    com = com_positions(model, kin.q_VCS_BCS, kin.positions_m, kin.point_names)
    q = kin.q_VCS_BCS.copy()
    d = np.sum(q[1:] * q[:-1], axis=-1)
    q[1:][np.cumsum(d < 0, axis=0) % 2 == 1] *= -1
    w, dt = savgol_window(RATE, cfg.cutoff_hz), 1 / RATE
    sg = lambda x, k: savgol_filter(x, w, POLYORDER, deriv=k, delta=dt, axis=0, mode="interp")  # noqa: E731
    omega = 2 * multiply(conjugate(q), sg(q, 1))[..., 1:]
    alpha = 2 * multiply(conjugate(q), sg(q, 2))[..., 1:]
    ref, _ = solve(model, q, omega, alpha, sg(com, 2), None)
    got = compute_loads(kin, body, cfg).torques_Nm
    h = w // 2
    np.testing.assert_allclose(got[h:-h], ref[h:-h], atol=1e-9, rtol=0)  # centred fits: the same dot products
    # Edges: scipy fits the window's polynomial by least squares, ergocap uses the equivalent
    # off-centre coefficients; second derivatives amplify their round-off differences.
    np.testing.assert_allclose(got, ref, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("n", [3, 6, 7, 8, 12, 30, 31, 32])
def test_takes_shorter_than_the_window_use_a_window_as_long_as_the_take(n):
    body, kin = _swing(n, seed=2)
    cfg = LoadsConfig(mass_kg=75)
    got = compute_loads(kin, body, cfg).torques_Nm
    if n < POLYORDER + 2:
        assert np.isnan(got).all()  # too few samples for a quintic: no moments, never a guess
        return
    model = build_loads_model(body, cfg, None)
    com = com_positions(model, kin.q_VCS_BCS, kin.positions_m, kin.point_names)
    q = kin.q_VCS_BCS.copy()
    d = np.sum(q[1:] * q[:-1], axis=-1)
    q[1:][np.cumsum(d < 0, axis=0) % 2 == 1] *= -1
    w = min(savgol_window(RATE, cfg.cutoff_hz), n if n % 2 else n - 1)
    sg = lambda x, k: savgol_filter(x, w, POLYORDER, deriv=k, delta=1 / RATE, axis=0, mode="interp")  # noqa: E731
    ref, _ = solve(model, q, 2 * multiply(conjugate(q), sg(q, 1))[..., 1:], 2 * multiply(conjugate(q), sg(q, 2))[..., 1:],
                   sg(com, 2), None)
    np.testing.assert_allclose(got, ref, atol=1e-6, rtol=1e-5)
    np.testing.assert_allclose(_stream(body, kin, cfg, list(range(1, n + 1))), got, atol=1e-9, rtol=0)


def test_a_gap_spreads_over_its_window_only():
    body, kin = _swing(500, seed=4)
    kin.q_VCS_BCS[250] = np.nan
    kin.positions_m[250] = np.nan
    got = compute_loads(kin, body, LoadsConfig(mass_kg=75)).torques_Nm
    h = savgol_window(RATE, 6.0) // 2
    bad = ~np.isfinite(got).all(axis=1)
    assert set(np.flatnonzero(bad)) == set(range(250 - h, 250 + h + 1))
