"""Magnetometer ellipsoid fit: simulated truth, coverage refusal, BROAD spread."""

import numpy as np
import pytest

from ergocap.imu_calibration.magnetometer import calibrate_magnetometer, fit_ellipsoid
from ergocap.io.recording import InputError, Recording
from ergocap.rotations import conjugate, normalize, rotate


def _sim(n=4000, planar=False, seed=1):
    rng = np.random.default_rng(seed)
    if planar:
        ang = rng.uniform(0, 2 * np.pi, n)
        q = np.column_stack([np.cos(ang / 2), np.zeros(n), np.zeros(n), np.sin(ang / 2)])
    else:
        q = normalize(rng.normal(size=(n, 4)))
    h = np.array([0.0, 19.0, -46.0])  # ENU field, µT
    body = rotate(conjugate(q), h)
    S = np.array([[1.12, 0.06, -0.03], [0.06, 0.9, 0.02], [-0.03, 0.02, 1.04]])
    b = np.array([12.0, -30.0, 5.0])
    raw = body @ S.T + b + rng.normal(0, 0.2, body.shape)
    return raw, S, b, np.linalg.norm(h)


def test_ellipsoid_recovers_hard_and_soft_iron():
    raw, S, b, H = _sim()
    fit = fit_ellipsoid(raw, model="ellipsoid")
    assert np.allclose(fit.center, b, atol=0.05)
    WS = fit.matrix @ S
    # W S must be a multiple of the identity (symmetric square root: no extra rotation).
    assert np.allclose(WS / WS[0, 0], np.eye(3), atol=2e-3)
    cal = np.linalg.norm((raw - fit.center) @ fit.matrix.T, axis=1)
    assert cal.std() < 0.25 < np.linalg.norm(raw - b, axis=1).std()
    assert fit.model == "ellipsoid" and fit.coverage > 0.8


def test_outliers_are_rejected():
    raw, S, b, H = _sim()
    raw[:300] += np.array([40.0, 0, 0])  # a magnet nearby for a while
    fit = fit_ellipsoid(raw, model="ellipsoid")
    assert np.allclose(fit.center, b, atol=0.1)
    assert fit.inliers[:300].mean() < 0.1


def test_planar_turn_is_refused():
    raw, *_ = _sim(planar=True)
    with pytest.raises(InputError, match="cover"):
        fit_ellipsoid(raw)


def test_recording_api_and_nan():
    raw, S, b, H = _sim(n=600)
    n = len(raw)
    rec = Recording(np.arange(n) / 100, ("m",), np.full((n, 1, 4), np.nan), 100.0, mag=raw[:, None],
                    source={"mag_unit": "uT"})
    res = calibrate_magnetometer(rec)
    row = res.per_sensor[0]
    assert row["norm_sd_after"] < 0.3 * row["norm_sd_before"]
    out = res.calibration.apply(rec)
    assert out.source["mag_unit"] == "uT"
    raw[10, 1] = np.nan
    rec2 = Recording(np.arange(n) / 100, ("m",), np.full((n, 1, 4), np.nan), 100.0, mag=raw[:, None], source={"mag_unit": "uT"})
    with pytest.raises(InputError, match="sample 10.*mag"):
        calibrate_magnetometer(rec2)
    rec3 = Recording(np.arange(n) / 100, ("m",), np.full((n, 1, 4), np.nan), 100.0, mag=raw[:, None])
    with pytest.raises(InputError, match="unit"):
        calibrate_magnetometer(rec3)


def test_broad_spread_does_not_grow(shared_data):
    from ergocap.fusion import read_broad

    rec = read_broad(shared_data / "broad" / "02_undisturbed_slow_rotation_B.hdf5")
    row = calibrate_magnetometer(rec).per_sensor[0]
    assert row["norm_sd_after"] <= row["norm_sd_before"]
    assert 40 < row["field_strength"] < 50  # Berlin, ~49 µT total field; the lab lowers it
