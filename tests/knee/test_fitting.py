"""Primitive fits against points with known parameters."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ergocap.errors import InputError
from ergocap.knee.fitting import fit_line, fit_plane, fit_sphere


def _cap(n, centre, r, half_angle_deg, rng):
    """Points on a spherical cap of the given half-angle about +z (a condyle is such a cap)."""
    cz = rng.uniform(np.cos(np.radians(half_angle_deg)), 1.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - cz**2)
    return centre + r * np.column_stack([s * np.cos(phi), s * np.sin(phi), cz])


def test_sphere_fit_recovers_a_small_noisy_cap_better_than_the_algebraic_first_guess():
    rng = np.random.default_rng(1)
    c, r = np.array([0.012, -0.030, 0.41]), 0.024
    p = _cap(600, c, r, 35.0, rng) + rng.normal(0, 0.0002, (600, 3))
    s = fit_sphere(p)
    assert np.linalg.norm(s.centre - c) < 0.0005
    assert abs(s.radius - r) < 0.0005
    assert 0.00015 < s.rms < 0.00025  # the noise, not a misfit
    # The Kåsa fit alone (the first guess) has a larger geometric residual: the
    # refinement did its job.
    q = p - p.mean(0)
    A = np.column_stack([2 * q, np.ones(len(q))])
    sol = np.linalg.lstsq(A, np.sum(q * q, 1), rcond=None)[0]
    kasa_r = np.sqrt(sol[3] + sol[:3] @ sol[:3])
    kasa_rms = np.sqrt(np.mean((np.linalg.norm(q - sol[:3], axis=1) - kasa_r) ** 2))
    assert s.rms < kasa_rms


def test_sphere_fit_exact_points_and_degenerate_inputs():
    rng = np.random.default_rng(2)
    c = np.array([1.0, 2.0, 3.0])
    p = _cap(50, c, 0.5, 90.0, rng)
    s = fit_sphere(p)
    np.testing.assert_allclose(s.centre, c, atol=1e-9)
    assert s.radius == pytest.approx(0.5, abs=1e-9)
    with pytest.raises(InputError, match="plane"):
        fit_sphere(np.column_stack([rng.normal(size=(20, 2)), np.zeros(20)]))
    with pytest.raises(InputError, match="at least 4"):
        fit_sphere(p[:3])


def test_plane_and_line_fits():
    rng = np.random.default_rng(3)
    R = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    uv = rng.uniform(-0.03, 0.03, (400, 2))
    p = np.column_stack([uv, rng.normal(0, 1e-4, 400)]) @ R.T + [0.1, 0.2, 0.3]
    pl = fit_plane(p)
    assert abs(abs(pl.normal @ R[:, 2]) - 1) < 1e-4
    assert pl.rms == pytest.approx(1e-4, rel=0.15)
    s = rng.uniform(-0.05, 0.05, 200)
    p = np.outer(s, R[:, 0]) + [0.1, 0.2, 0.3] + rng.normal(0, 1e-4, (200, 3))
    ln = fit_line(p)
    assert abs(abs(ln.direction @ R[:, 0]) - 1) < 1e-5
    assert np.linalg.norm(np.cross(ln.point - [0.1, 0.2, 0.3], R[:, 0])) < 1e-4
    with pytest.raises(InputError, match="collinear"):
        fit_plane(np.outer(s, R[:, 0]))
