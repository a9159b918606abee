"""Segment–segment distance: the closed form against coal's capsules and against brute force."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from ergocap.robot.distance import least_distance, segment_closest_points


def _capsule(p, q, radius):
    """A coal capsule (centred, along its local z) spanning the segment p–q."""
    d = q - p
    L = np.linalg.norm(d)
    z = d / L
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1)
    return coal.Capsule(radius, L), coal.Transform3s(R, (p + q) / 2)


def _coal_distance(p1, q1, p2, q2, r=1e-3):
    s1, t1 = _capsule(p1, q1, r)
    s2, t2 = _capsule(p2, q2, r)
    res = coal.DistanceResult()
    d = coal.distance(s1, t1, s2, t2, coal.DistanceRequest(), res)
    return d + 2 * r, res.getNearestPoint1(), res.getNearestPoint2()


def test_segment_distance_matches_coal_capsules_on_random_pairs():
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(2000):
        p1, q1, p2, q2 = rng.normal(size=(4, 3)) * 0.5
        d, s, t, c1, c2 = segment_closest_points(p1, q1, p2, q2)
        dc, _, _ = _coal_distance(p1, q1, p2, q2)
        if dc < 2e-3:  # capsules overlapping: coal's signed distance no longer adds back
            continue
        worst = max(worst, abs(d - dc))
        # Witness points: on their segments and at the reported distance.
        assert 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0
        np.testing.assert_allclose(c1, p1 + s * (q1 - p1), atol=1e-12)
        assert abs(np.linalg.norm(np.subtract(c1, c2)) - d) < 1e-12
    assert worst < 1e-9


def test_witness_points_agree_with_coal():
    rng = np.random.default_rng(4)
    for _ in range(200):
        p1, q1, p2, q2 = rng.normal(size=(4, 3))
        d, _, _, c1, c2 = segment_closest_points(p1, q1, p2, q2)
        dc, n1, n2 = _coal_distance(p1, q1, p2, q2, r=1e-9)
        if dc > 1e-3:
            np.testing.assert_allclose(c1, n1, atol=1e-6)
            np.testing.assert_allclose(c2, n2, atol=1e-6)


def test_brute_force_minimum_is_never_below_the_closed_form():
    rng = np.random.default_rng(5)
    u = np.linspace(0, 1, 401)
    for _ in range(100):
        p1, q1, p2, q2 = rng.normal(size=(4, 3))
        d = segment_closest_points(p1, q1, p2, q2)[0]
        a = p1 + u[:, None] * (q1 - p1)
        b = p2 + u[:, None] * (q2 - p2)
        brute = np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1)).min()
        assert d <= brute + 1e-12
        assert brute - d < 0.01 * np.linalg.norm(q1 - p1 + q2 - p2)  # grid spacing bound


@pytest.mark.parametrize("case", ["parallel", "collinear_gap", "crossing", "point_segment", "two_points"])
def test_degenerate_pairs(case):
    if case == "parallel":
        d, *_ = segment_closest_points([0, 0, 0], [1, 0, 0], [0.5, 0.3, 0], [2, 0.3, 0])
        assert d == pytest.approx(0.3, abs=1e-12)
    elif case == "collinear_gap":
        d, *_ = segment_closest_points([0, 0, 0], [1, 0, 0], [1.5, 0, 0], [2, 0, 0])
        assert d == pytest.approx(0.5, abs=1e-12)
    elif case == "crossing":
        d, s, t, *_ = segment_closest_points([-1, 0, 0], [1, 0, 0], [0, -1, 0.2], [0, 1, 0.2])
        assert (d, s, t) == pytest.approx((0.2, 0.5, 0.5), abs=1e-12)
    elif case == "point_segment":
        d, s, t, *_ = segment_closest_points([0, 0, 0], [0, 0, 0], [1, -1, 1], [1, 1, 1])
        assert d == pytest.approx(np.sqrt(2), abs=1e-12) and t == pytest.approx(0.5)
    else:
        d, *_ = segment_closest_points([0, 0, 0], [0, 0, 0], [3, 4, 0], [3, 4, 0])
        assert d == pytest.approx(5.0)


def test_least_distance_picks_the_nearest_of_six_pairs():
    robot = [[0, 0, 0.333], [0.1, 0, 0.65], [0.45, 0, 0.6]]
    arm = [[0.8, 0.4, 1.3], [0.6, 0.3, 1.05], [0.45, 0.1, 0.9], [0.4, 0.02, 0.75]]
    d, i, j, s, t, pr, ph = least_distance(robot, arm)
    pairs = [segment_closest_points(robot[a], robot[a + 1], arm[b], arm[b + 1])[0] for a in range(2) for b in range(3)]
    assert d == pytest.approx(min(pairs), abs=1e-15)
    assert pairs[3 * i + j] == d
