"""Time alignment with a known lag, and the error figures of ergocap.validation.compare."""

import numpy as np
import pytest

from ergocap import rotations as rot
from ergocap.validation.align import (
    align_by_angular_speed,
    angular_speed,
    estimate_lag,
    normalized_xcorr,
    refine_lag,
)
from ergocap.validation.compare import compare_angles, on_optical_clock, rmse_zero_mean, wrap


def movement(t):
    """A smooth, non-periodic 3-D rotation (rotation vector), bursts of motion with pauses."""
    env = np.clip(np.sin(0.35 * t) + 0.3, 0, None) * (1 + 0.5 * np.sin(1.7 * t + 0.4))
    rv = np.stack([
        0.9 * np.sin(2.1 * t) + 0.3 * np.sin(5.3 * t + 1.0),
        0.6 * np.sin(1.3 * t + 0.5) * np.cos(0.7 * t),
        0.4 * np.sin(3.7 * t + 2.0),
    ], axis=-1)
    return rot.from_rotvec(env[:, None] * rv)


@pytest.mark.parametrize("lag_s", [0.7371, -1.2345, 0.0])
def test_angular_speed_alignment_recovers_a_known_lag(lag_s):
    """Different rates, starts, lengths, world frames and a constant sensor-to-segment rotation."""
    rng = np.random.default_rng(3)
    # The "true" body motion on a common clock τ; the optical system samples it at 100 Hz
    # from τ = 2 s, the IMU at 120 Hz from τ = 2 + lag (so t_optical = t_imu + lag).
    t_opt = np.arange(0, 14.0, 1 / 100)
    t_imu = np.arange(0, 17.0, 1 / 120)
    tau_opt = 2.0 + t_opt
    tau_imu = 2.0 + lag_s + t_imu
    q_world_imu = rot.from_axis_angle([0, 0, 1.0], 1.1)                  # ECS vs GCS heading
    q_TRF_BCS = rot.from_axis_angle([0.4, -0.6, 0.2] / np.linalg.norm([0.4, -0.6, 0.2]), 2.0)
    q_opt = movement(tau_opt)                                             # q_GCS_BCS
    q_imu = rot.multiply(rot.multiply(q_world_imu, movement(tau_imu)), rot.conjugate(q_TRF_BCS))  # q_ECS_TRF
    q_opt = rot.normalize(q_opt + rng.normal(scale=2e-3, size=q_opt.shape))  # marker noise
    e = align_by_angular_speed(t_imu, q_imu, t_opt, q_opt)
    assert e.lag_s == pytest.approx(lag_s, abs=0.005)
    assert e.correlation > 0.95
    assert e.overlap_s > 10


def test_several_segments_are_averaged():
    t = np.arange(0, 12, 1 / 120)
    qa, qb = movement(t + 3.0), movement(1.3 * t)
    lag = 0.42
    e = align_by_angular_speed(t, [qa, qb], t + lag, [qa, qb])
    assert e.lag_s == pytest.approx(lag, abs=1e-3)
    assert e.correlation == pytest.approx(1.0, abs=1e-6)


def test_estimate_lag_on_scalar_signals_with_subsample_lag():
    t_a = np.arange(0, 20, 0.01)
    f = lambda t: np.exp(-((t - 7.3) ** 2)) + 0.6 * np.exp(-((t - 12.1) ** 2) / 0.5) + 0.2 * np.sin(0.9 * t)  # noqa: E731
    lag = 1.2345
    t_b = np.arange(3, 18, 1 / 120)
    e = estimate_lag(t_a, f(t_a), t_b, f(t_b - lag), rate_hz=100)
    assert e.lag_s == pytest.approx(lag, abs=2e-3)
    assert e.correlation > 0.999
    # A window that excludes the true lag finds something else, with a worse correlation.
    e2 = estimate_lag(t_a, f(t_a), t_b, f(t_b - lag), rate_hz=100, max_lag_s=0.5)
    assert abs(e2.lag_s) <= 0.5 + 1e-9 and e2.correlation < e.correlation


def test_normalized_xcorr_matches_brute_force_pearson():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=50), rng.normal(size=70)
    shifts, r, n = normalized_xcorr(a, b, min_overlap=5)
    for k in (-30, -3, 0, 7, 40):
        i = np.arange(max(0, -k), min(len(a), len(b) - k))
        expect = np.corrcoef(a[i], b[i + k])[0, 1]
        j = int(np.flatnonzero(shifts == k)[0])
        assert r[j] == pytest.approx(expect, abs=1e-9)
        assert n[j] == len(i)
    assert np.isnan(r[0]) and np.isnan(r[-1])  # overlaps shorter than min_overlap


def test_refine_lag_stays_in_the_window_and_sharpens():
    t = np.arange(0, 15, 1 / 120)
    x = np.sin(1.1 * t) * np.exp(-((t - 7) ** 2) / 20)
    lag = 0.3121
    e = refine_lag(t, x, t, np.interp(t - lag, t, x), lag0_s=0.28, search_s=0.1)
    assert e.lag_s == pytest.approx(lag, abs=2e-3)


def test_angular_speed_of_a_constant_rate_rotation():
    t = np.arange(0, 2, 0.01)
    q = rot.from_axis_angle([0, 1.0, 0], 2.5 * t)
    tm, s = angular_speed(q, t, lowpass_hz=None)
    np.testing.assert_allclose(s, 2.5, rtol=1e-9)
    np.testing.assert_allclose(tm, 0.5 * (t[1:] + t[:-1]))


def test_rmse_zero_mean_ignores_a_constant_offset_and_wraps():
    rng = np.random.default_rng(1)
    b = rng.uniform(-3, 3, 500)
    assert rmse_zero_mean(wrap(b + 2.9), b) == pytest.approx(0.0, abs=1e-12)
    noise = rng.normal(scale=0.05, size=500)
    assert rmse_zero_mean(b + 0.3 + noise, b) == pytest.approx(np.std(noise), rel=1e-9)
    assert np.isnan(rmse_zero_mean([np.nan], [0.0]))


def test_compare_angles_on_shifted_clocks():
    t_opt = np.arange(0, 10, 1 / 120)
    lag = 0.8
    t_imu = np.arange(0, 12, 1 / 100)
    truth = lambda t: 1.2 * np.sin(1.3 * t) + 0.2 * t  # noqa: E731
    imu = {"right_elbow_flexion": truth(t_imu + lag) + 0.1}   # IMU time t is optical time t + lag
    opt = {"right_elbow_flexion": truth(t_opt)}
    c = compare_angles(t_imu, imu, t_opt, opt, lag)["right_elbow_flexion"]
    assert c.rmse_rad < 1e-3
    assert c.offset_rad == pytest.approx(0.1, abs=1e-3)
    assert c.correlation > 0.999
    y = on_optical_clock(t_imu, imu["right_elbow_flexion"], t_opt, lag)
    assert np.isfinite(y[t_opt >= lag]).all() and np.isnan(y[t_opt < lag - 0.01]).all()
