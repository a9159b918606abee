"""Automatic frames (Tables 1-2) on synthetic bones whose frames are known exactly."""

from dataclasses import replace

import numpy as np
import pytest

from ergocap.errors import InputError
from ergocap.knee.landmarks import femur_knee_landmarks
from ergocap.knee.partial_frames import PartialFrameConfig, femur_partial_frame, tibia_partial_frame

from .primitives import R_SCAN, T_SCAN, synthetic_femur, synthetic_tibia

# The synthetic shaft starts 47 mm above the distal-most point: slice it from 50 mm.
CFG = PartialFrameConfig(femur_slice_start_m=0.050)
TCFG = PartialFrameConfig(plateau_depth_m=0.008)


@pytest.mark.parametrize("side", ["right", "left"])
def test_femur_frame_of_two_spheres_and_a_tilted_shaft(side):
    b = synthetic_femur(side)
    res = femur_partial_frame(b.mesh, side, CFG, proximal_hint=b.proximal_hint)
    # Long axis: the cylinder's axis, exactly (slice outlines of a regular 96-gon).
    assert res.long_axis.direction @ b.shaft_direction > 1 - 1e-10
    assert res.slices.valid.sum() == 40
    # Condyle spheres: the icosphere vertices lie exactly on them.
    np.testing.assert_allclose(res.lateral_sphere.centre, b.lateral_centre, atol=1e-7)
    np.testing.assert_allclose(res.medial_sphere.centre, b.medial_centre, atol=1e-7)
    assert res.lateral_sphere.radius == pytest.approx(b.lateral_radius, abs=1e-7)
    assert res.medial_sphere.radius == pytest.approx(b.medial_radius, abs=1e-7)
    f = res.frame
    np.testing.assert_allclose(f.origin, 0.5 * (b.lateral_centre + b.medial_centre), atol=1e-7)
    Z = (b.lateral_centre - b.medial_centre) / np.linalg.norm(b.lateral_centre - b.medial_centre)
    np.testing.assert_allclose(f.axes[:, 2], Z, atol=1e-7)
    # Table 1: X = L' ∧ Z (right) / Z ∧ L' (left), normalised; Y completes it (not L' ∧ X).
    L = b.shaft_direction
    X = np.cross(L, Z) if side == "right" else np.cross(Z, L)
    np.testing.assert_allclose(f.axes[:, 0], X / np.linalg.norm(X), atol=1e-7)
    assert f.axes[:, 0] @ (R_SCAN @ [1, 0, 0]) > 0.99  # anterior, found from the posterior condyles
    assert f.axes[:, 1] @ L > np.cos(np.radians(4.0)) - 1e-6  # proximal, orthogonalised off the 4° tilt
    assert f.handedness == (1 if side == "right" else -1)
    # Epicondyles: the transepicondylar extremes, at the spheres' lateral and medial poles.
    lm = femur_knee_landmarks(b.mesh.vertices, f, res.distal_m, L)
    le, me = b.mesh.vertices[lm["lateral_epicondyle"]], b.mesh.vertices[lm["medial_epicondyle"]]
    assert np.linalg.norm(le - (b.lateral_centre + b.lateral_radius * Z)) < 0.0015
    assert np.linalg.norm(me - (b.medial_centre - b.medial_radius * Z)) < 0.0015


def test_femur_frame_does_not_depend_on_the_file_axes_or_the_hint():
    b = synthetic_femur("right")
    a = femur_partial_frame(b.mesh, "right", CFG, proximal_hint=b.proximal_hint).frame
    tilted = b.proximal_hint + 0.3 * (R_SCAN @ [1.0, 0, 0])  # a rough hint, 17° off
    c = femur_partial_frame(b.mesh, "right", CFG, proximal_hint=tilted).frame
    np.testing.assert_allclose(c.axes, a.axes, atol=1e-9)
    np.testing.assert_allclose(c.origin, a.origin, atol=1e-9)


def test_femur_too_short_for_the_slices_is_an_error():
    b = synthetic_femur("right")
    with pytest.raises(InputError, match="too short"):
        femur_partial_frame(b.mesh, "right", replace(CFG, femur_slice_start_m=0.14), proximal_hint=b.proximal_hint)


@pytest.mark.parametrize("side", ["right", "left"])
def test_tibia_frame_of_a_notched_plateau_on_a_shaft(side):
    b = synthetic_tibia(side)
    # The primitives are separate parts (no boolean union): keep them all; the top 8 mm
    # holds the plateau boxes only (the shaft's cap hides 10 mm down, inside them).
    res = tibia_partial_frame(b.mesh, side, TCFG, proximal_hint=b.proximal_hint, drop_fibula=False)
    assert res.long_axis.direction @ b.axes[:, 1] > 1 - 1e-10
    np.testing.assert_allclose(res.frame.axes, b.axes, atol=1e-6)
    np.testing.assert_allclose(res.frame.origin, b.origin, atol=1e-6)
    # The plateau is flat: every plane is the top face; the notch put anterior in front.
    for pl in (res.lateral_plane, res.medial_plane, res.mean_plane):
        assert pl.normal @ b.axes[:, 1] > 1 - 1e-9
        assert pl.rms < 1e-9
    assert res.anterior @ b.axes[:, 0] > 1 - 1e-9
    # With a femoral origin the tibial origin is its projection on the axis (Table 2).
    o_f = T_SCAN + R_SCAN @ np.array([0.004, 0.030, -0.003])
    r2 = tibia_partial_frame(b.mesh, side, TCFG, proximal_hint=b.proximal_hint, femur_origin=o_f, drop_fibula=False)
    np.testing.assert_allclose(r2.frame.origin, T_SCAN + R_SCAN @ np.array([0.0, 0.030, 0.0]), atol=1e-6)
