"""Heading alignment (``ergocap.calibration.heading``) on physically simulated IMUs.

Four sensors move independently in one ENU frame with a magnetic field of 65° dip; their
"recorded" orientations are the truth turned about the vertical by known, different
offsets (as each fusion's own heading would be). Raw gyroscope (body rates, with noise and
bias), accelerometer (gravity + linear acceleration + noise) and magnetometer (field +
noise) are generated from the truth, so re-fusion sees what real sensors would send.
"""

import numpy as np
import pytest

from ergocap.calibration import align_headings
from ergocap.calibration.heading import field_dip_rad
from ergocap.io.recording import InputError, Recording
from ergocap.rotations import conjugate, from_axis_angle, from_rotvec, multiply, rotate
from ergocap.validation.diagnostics import heading_and_tilt

RATE_HZ = 100.0
OFFSETS_DEG = (0.0, 25.0, 45.0, 70.0)
DIP = np.radians(65.0)
FIELD_ENU = 0.9 * np.array([0.0, np.cos(DIP), -np.sin(DIP)])  # north = +y, pointing down


def _trajectory(rng, n, rate_hz):
    """Smooth arm-like motion: 2 s still, then body rates from a few random sinusoids (≤ ~3 rad/s)."""
    t = np.arange(n) / rate_hz
    w = np.zeros((n, 3))
    for k in range(3):
        for f in rng.uniform(0.2, 1.2, 3):
            w[:, k] += rng.uniform(0.3, 1.0) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    w[t < 2.0] = 0.0
    q = np.empty((n, 4))
    q[0] = from_rotvec(rng.normal(size=3) * 0.5)
    steps = from_rotvec(w[:-1] / rate_hz)
    for i in range(1, n):
        q[i] = multiply(q[i - 1], steps[i - 1])
    return q / np.linalg.norm(q, axis=1, keepdims=True), w


def simulate(seed=0, n_s=20.0, field_per_sensor=None):
    rng = np.random.default_rng(seed)
    n = int(n_s * RATE_HZ)
    S = len(OFFSETS_DEG)
    q_true = np.empty((n, S, 4))
    gyr, acc, mag = (np.empty((n, S, 3)) for _ in range(3))
    for j in range(S):
        q, w = _trajectory(rng, n, RATE_HZ)
        q_true[:, j] = q
        gyr[:, j] = w + rng.normal(0, 0.005, (n, 3)) + rng.normal(0, 0.005, 3)  # noise + constant bias
        lin = rng.normal(0, 0.3, (n, 3))  # linear acceleration of the limb, m/s²
        acc[:, j] = rotate(conjugate(q), np.array([0, 0, 9.81]) + lin) + rng.normal(0, 0.05, (n, 3))
        field = FIELD_ENU if field_per_sensor is None else field_per_sensor[j]
        mag[:, j] = rotate(conjugate(q), np.broadcast_to(field, (n, 3))) + rng.normal(0, 0.01, (n, 3))
    # What each sensor's own fusion reported: the truth in a frame yawed by its offset.
    rec_q = np.stack([multiply(from_axis_angle([0, 0, 1.0], np.radians(o)), q_true[:, j]) for j, o in enumerate(OFFSETS_DEG)], 1)
    rec = Recording(np.arange(n) / RATE_HZ, tuple(f"s{j}" for j in range(S)), rec_q, RATE_HZ, acc=acc, gyr=gyr, mag=mag,
                    source={"ecs": "ENU", "mag_unit": "a.u."})
    return rec, q_true


def frame_headings_deg(q, q_true):
    """Heading of each sensor's earth frame against the true ENU (median over the moving part)."""
    out = []
    for j in range(q.shape[1]):
        h, _ = heading_and_tilt(multiply(q[:, j], conjugate(q_true[:, j])))
        out.append(np.degrees(np.angle(np.median(np.exp(1j * h[int(3 * RATE_HZ):])))))
    return np.array(out)


@pytest.fixture(scope="module")
def sim():
    return simulate()


@pytest.mark.parametrize("method", ["vqf9d", "vqf9d_online"])
def test_refusion_removes_known_yaw_offsets_between_sensors(sim, method):
    rec, q_true = sim
    before = frame_headings_deg(rec.quat, q_true)
    assert np.allclose(before, OFFSETS_DEG, atol=0.1)
    out, qual = align_headings(rec, method)
    after = frame_headings_deg(out.quat, q_true)
    rel = np.angle(np.exp(1j * np.radians(after - after[0])), deg=True)
    assert np.max(np.abs(rel)) < 1.0, rel  # every sensor in one heading
    assert np.max(np.abs(after)) < 2.0, after  # and that heading is magnetic north
    assert qual.consistent and qual.dip_spread_deg < 2.0
    assert all(abs(d - 65.0) < 2.0 for d in qual.dip_deg.values())
    assert out.source["heading_alignment"]["method"] == method and out.source["ecs"] == "ENU"
    np.testing.assert_array_equal(out.time_s, rec.time_s)


def test_dip_needs_no_orientation(sim):
    rec, _ = sim
    d = field_dip_rad(rec.acc[:200, 1], rec.mag[:200, 1])  # the still start: acc is gravity alone
    assert abs(np.degrees(np.median(d)) - 65.0) < 1.0


def test_a_sensor_in_another_field_is_flagged_and_strict_refuses():
    # Sensor 2 sits near iron: its local field is turned 30° towards the vertical.
    tilted = rotate(from_axis_angle([1.0, 0, 0], np.radians(-30)), FIELD_ENU)
    rec, _ = simulate(seed=1, n_s=8.0, field_per_sensor=[FIELD_ENU, FIELD_ENU, tilted, FIELD_ENU])
    _, qual = align_headings(rec)
    assert not qual.consistent
    assert "s2" in qual.problems[0] and qual.dip_spread_deg > 15.0
    with pytest.raises(InputError, match="do not see one magnetic field"):
        align_headings(rec, strict=True)


def test_without_raw_data_the_heading_is_not_observable_and_it_says_so(sim):
    rec, _ = sim
    from dataclasses import replace

    with pytest.raises(InputError, match="needs mag"):
        align_headings(replace(rec, mag=None))
    with pytest.raises(InputError, match="expected one of"):
        align_headings(rec, "magic")
    same, qual = align_headings(replace(rec, mag=None), "none")
    assert same.mag is None and qual.method == "none"
