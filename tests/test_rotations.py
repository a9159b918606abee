"""Rotations against scipy.spatial.transform.Rotation (the oracle) and property tests."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from ergocap import rotations as rot

RNG = np.random.default_rng(7)


def _sp(q):
    """ergocap [w,x,y,z] -> scipy Rotation (scalar last)."""
    return Rotation.from_quat(np.roll(q, -1, axis=-1))


def _ours(r):
    return np.roll(r.as_quat(), 1, axis=-1)


def _same_rotation(a, b, atol=1e-9):
    d = np.abs(np.sum(rot.normalize(a) * rot.normalize(b), axis=-1))
    assert np.all(np.abs(d - 1) < atol), d.min()


quats = arrays(np.float64, (4,), elements=st.floats(-1, 1, allow_nan=False)).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


def test_gravity_in_sensor_frame():
    # A sensor lying on its side: its y axis points up. Its orientation in ECS (z up) is a
    # +90 deg rotation about x (y_TRF -> z_ECS). Gravity (down in ECS) seen by the sensor is -y.
    q_ECS_TRF = rot.from_axis_angle([1, 0, 0], np.pi / 2)
    g_ECS = np.array([0, 0, -9.81])
    g_TRF = rot.rotate(rot.conjugate(q_ECS_TRF), g_ECS)
    np.testing.assert_allclose(g_TRF, [0, -9.81, 0], atol=1e-12)
    # The specific force an accelerometer at rest reads is +9.81 along the up axis.
    np.testing.assert_allclose(rot.rotate(q_ECS_TRF, [0, 9.81, 0]), [0, 0, 9.81], atol=1e-12)


def test_known_rotation_and_composition_order():
    # q_A_B: 90 deg about z maps x_B to y_A; q_B_C: 90 deg about x maps y_C to z_B.
    q_A_B = rot.from_axis_angle([0, 0, 1], np.pi / 2)
    q_B_C = rot.from_axis_angle([1, 0, 0], np.pi / 2)
    q_A_C = rot.multiply(q_A_B, q_B_C)
    v_C = np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(rot.rotate(q_A_C, v_C), rot.rotate(q_A_B, rot.rotate(q_B_C, v_C)), atol=1e-12)
    np.testing.assert_allclose(rot.rotate(q_A_C, v_C), [0, 0, 1], atol=1e-12)  # y_C -> z_B, z is kept by Rz
    np.testing.assert_allclose(rot.rotate(q_A_C, [0, 0, 1]), [1, 0, 0], atol=1e-12)  # z_C -> -y_B -> x_A
    np.testing.assert_allclose(rot.as_matrix(q_A_B) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_against_scipy_batched():
    q = rot.normalize(RNG.normal(size=(50, 3, 4)))
    v = RNG.normal(size=(50, 3, 3))
    r = _sp(q.reshape(-1, 4))
    np.testing.assert_allclose(rot.rotate(q, v).reshape(-1, 3), r.apply(v.reshape(-1, 3)), atol=1e-12)
    np.testing.assert_allclose(rot.as_matrix(q).reshape(-1, 3, 3), r.as_matrix(), atol=1e-12)
    _same_rotation(rot.from_matrix(r.as_matrix()), q.reshape(-1, 4))
    np.testing.assert_allclose(rot.as_rotvec(q).reshape(-1, 3), r.as_rotvec(), atol=1e-10)
    _same_rotation(rot.from_rotvec(r.as_rotvec()), q.reshape(-1, 4))
    q2 = rot.normalize(RNG.normal(size=(50, 3, 4)))
    prod = rot.multiply(q, q2).reshape(-1, 4)
    _same_rotation(prod, _ours(r * _sp(q2.reshape(-1, 4))))
    np.testing.assert_allclose(rot.angle(q).reshape(-1), r.magnitude(), atol=1e-10)


@pytest.mark.parametrize("seq", [s.upper() for s in rot.SEQUENCES] + list(rot.SEQUENCES))
def test_euler_all_sequences_match_scipy(seq):
    q = rot.normalize(RNG.normal(size=(200, 4)))
    ours = rot.as_euler(q, seq)
    ref = _sp(q).as_euler(seq)
    np.testing.assert_allclose(ours, ref, atol=1e-9)
    _same_rotation(rot.from_euler(seq, ours), q)
    _same_rotation(rot.from_euler(seq, ref), _ours(Rotation.from_euler(seq, ref)))


@pytest.mark.parametrize("seq", ["ZXY", "zyx", "ZXZ", "xyx"])
def test_euler_gimbal_lock_reconstructs(seq):
    proper = seq[0].lower() == seq[2].lower()
    mid = [0.0, np.pi] if proper else [np.pi / 2, -np.pi / 2]
    for m in mid:
        q = rot.from_euler(seq, [0.3, m, -0.5])
        a = rot.as_euler(q, seq)
        _same_rotation(rot.from_euler(seq, a), q, atol=1e-7)


@given(quats, quats, arrays(np.float64, (3,), elements=st.floats(-10, 10)))
@settings(max_examples=200, deadline=None)
def test_properties(a, b, v):
    a, b = rot.normalize(a), rot.normalize(b)
    # The product is a homomorphism: rotating by a⊗b equals rotating by b then by a.
    np.testing.assert_allclose(rot.rotate(rot.multiply(a, b), v), rot.rotate(a, rot.rotate(b, v)), atol=1e-9)
    # Rotations preserve length; the conjugate inverts.
    np.testing.assert_allclose(np.linalg.norm(rot.rotate(a, v)), np.linalg.norm(v), atol=1e-9)
    np.testing.assert_allclose(rot.rotate(rot.conjugate(a), rot.rotate(a, v)), v, atol=1e-9)
    # Round trips through every representation.
    _same_rotation(rot.from_matrix(rot.as_matrix(a)), a)
    _same_rotation(rot.from_rotvec(rot.as_rotvec(a)), a)
    for seq in ("ZXY", "zyx", "YXY"):
        _same_rotation(rot.from_euler(seq, rot.as_euler(a, seq)), a, atol=1e-8)


def test_markley_mean_is_sign_invariant_and_matches_scipy():
    base = rot.from_axis_angle([0.2, 1, 0.3], 1.1)
    noise = rot.from_rotvec(RNG.normal(scale=0.05, size=(500, 3)))
    q = rot.multiply(base, noise)
    flipped = q * np.where(RNG.random(500) < 0.5, -1, 1)[:, None]
    m = rot.markley_mean(flipped)
    _same_rotation(m, _ours(_sp(q).mean()), atol=1e-10)
    assert rot.angle(rot.relative(m, base)) < 0.01
    # Weights: all weight on one sample returns it.
    w = np.zeros(500)
    w[3] = 1
    _same_rotation(rot.markley_mean(q, w), q[3])
    # NaN rows are ignored, not propagated.
    q_nan = q.copy()
    q_nan[::7] = np.nan
    assert np.all(np.isfinite(rot.markley_mean(q_nan)))
    with pytest.raises(ValueError):
        rot.markley_mean(np.full((3, 4), np.nan))


def test_axis_mean_of_back_and_forth_motion():
    axis = np.array([0.3, -0.2, 0.93])
    axis /= np.linalg.norm(axis)
    samples = axis * np.where(np.arange(400) % 2, 1, -1)[:, None] + RNG.normal(scale=0.05, size=(400, 3))
    assert np.linalg.norm(samples.mean(axis=0)) < 0.05  # the arithmetic mean fails
    res = rot.axis_mean(samples, reference=[0, 0, 1])
    assert np.degrees(np.arccos(np.dot(res.axis, axis))) < 1.0
    assert res.planarity > 0.95
    assert rot.axis_mean(samples, reference=[0, 0, -1]).axis[2] < 0


def test_rotation_axis_from_consecutive_orientations():
    # Spin about a fixed body axis: Eq. 11 recovers it in the body frame.
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    q0 = rot.from_axis_angle([0, 1, 0], 0.7)
    t = np.linspace(0, 2, 201)
    q = rot.multiply(q0, rot.from_axis_angle(np.tile(axis, (201, 1)), np.sin(3 * t)))
    axes, ang = rot.rotation_axes(q, min_angle_rad=1e-4)
    good = np.isfinite(axes[:, 0])
    np.testing.assert_allclose(np.abs(axes[good] @ axis), 1.0, atol=1e-9)
    w = rot.angular_velocity_body(q, t[1] - t[0])
    expected = 3 * np.cos(3 * (t[:-1] + t[1:]) / 2)
    np.testing.assert_allclose(w @ axis, expected, atol=2e-3)


def test_interpolate_slerp():
    t = np.array([0.0, 1.0])
    q = np.stack([rot.identity(), rot.from_axis_angle([0, 0, 1], 1.0)])
    out = rot.interpolate(t, q, [0.0, 0.25, 1.0, 1.5])
    np.testing.assert_allclose(rot.angle(out[:3]), [0, 0.25, 1.0], atol=1e-12)
    assert np.all(np.isnan(out[3]))
