"""Slicing, cutting, rigid registration and the platonic distance against analytic answers."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from ergocap.knee.frame import Frame, frame_y_first, frame_z_first, platonic_distance
from ergocap.knee.mesh_io import components, patch_faces, patch_normal, read_mesh, split_tibia_fibula, vertex_normals, write_mesh
from ergocap.knee.procrustes import apply_rigid, generalised_procrustes, invert_rigid, kabsch
from ergocap.knee.slicing import cut_mesh, cut_to_knee, principal_axis, slice_centroids

from .primitives import moved


def test_slices_of_a_tilted_cylinder_lie_on_its_axis_and_match_trimesh():
    R = Rotation.from_euler("xyz", [5, -3, 40], degrees=True).as_matrix()
    cyl = moved(trimesh.creation.cylinder(radius=0.013, height=0.2, sections=128), R, [0.1, 0, 0])
    axis = R[:, 2]
    h = np.arange(-0.08, 0.08, 0.002) + axis @ [0.1, 0, 0]
    s = slice_centroids(cyl, axis, h)
    assert s.valid.all()
    off = np.cross(s.centroids - [0.1, 0, 0], axis)
    assert np.abs(off).max() < 1e-12
    assert s.perimeter_m == pytest.approx(np.full(len(h), 128 * 2 * 0.013 * np.sin(np.pi / 128)), rel=1e-9)
    # trimesh's plane-by-plane sections give the same outlines (an independent slicer).
    tilted = axis + np.array([0.05, 0.02, 0.0])
    tilted /= np.linalg.norm(tilted)
    ours = slice_centroids(cyl, tilted, h)
    lines, to3d, _ = trimesh.intersections.mesh_multiplane(cyl, [0, 0, 0], tilted, h)
    for k, (seg, T) in enumerate(zip(lines, to3d)):
        L = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        c = (T @ np.r_[L @ (0.5 * (seg[:, 0] + seg[:, 1])) / L.sum(), 0, 1])[:3]
        np.testing.assert_allclose(ours.centroids[k], c, atol=1e-12)
        assert ours.perimeter_m[k] == pytest.approx(L.sum(), rel=1e-12)
    miss = slice_centroids(cyl, axis, [5.0])
    assert not miss.valid[0] and np.isnan(miss.centroids[0]).all()


def test_cut_and_principal_axis_of_a_long_bone():
    cyl = trimesh.creation.cylinder(radius=0.015, height=0.4, sections=64)
    v, f = trimesh.remesh.subdivide_to_size(cyl.vertices, cyl.faces, max_edge=0.005)
    cyl = trimesh.Trimesh(v, f, process=False)
    ax = principal_axis(cyl, (0, 0, 1))
    assert ax @ [0, 0, 1] > 1 - 1e-9
    part = cut_to_knee(cyl, "femur", 0.1, (0, 0, 1))  # the distal 100 mm
    assert part.vertices[:, 2].min() == pytest.approx(-0.2)
    assert -0.1 - 0.006 < part.vertices[:, 2].max() <= -0.1 + 1e-12  # ragged by one triangle at most
    top = cut_mesh(cyl, [0, 0, 1], [0, 0, 0.15], keep="above")
    assert top.vertices[:, 2].min() >= 0.15 - 1e-12


def test_rigid_registration_and_procrustes():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(8, 3))
    Rs = Rotation.random(5, random_state=5).as_matrix()
    ts = rng.normal(size=(5, 3))
    B = np.einsum("nij,pj->npi", Rs, A) + ts[:, None]
    R, t = kabsch(np.broadcast_to(A, B.shape), B)
    np.testing.assert_allclose(R, Rs, atol=1e-12)
    np.testing.assert_allclose(t, ts, atol=1e-12)
    Ri, ti = invert_rigid(R[0], t[0])
    np.testing.assert_allclose(apply_rigid(Ri, ti, B[0]), A, atol=1e-12)
    # A reflected target still gets a proper rotation.
    Rm, _ = kabsch(A, A * [1, 1, -1])
    assert np.linalg.det(Rm) == pytest.approx(1.0)
    ref, R, t = generalised_procrustes(B + rng.normal(0, 1e-3, B.shape))
    assert np.abs(apply_rigid(R, t, B) - ref).max() < 5e-3


def test_platonic_distance_is_the_rms_over_platonic_solid_vertices():
    """Eq. 1 against its definition: RMS distance of an icosahedron's and a cube's vertices."""
    rng = np.random.default_rng(6)
    ico = trimesh.creation.icosahedron().vertices
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    for _ in range(5):
        Ra, Rb = Rotation.random(2, random_state=rng.integers(1 << 30)).as_matrix()
        a, b = Frame(rng.normal(size=3) * 0.01, Ra), Frame(rng.normal(size=3) * 0.01, Rb)
        Rad = 0.05
        for solid in (ico, cube):
            p = Rad * solid / np.linalg.norm(solid, axis=1, keepdims=True)
            rms = np.sqrt(np.mean(np.sum((a.parent(p) - b.parent(p)) ** 2, 1)))
            assert platonic_distance(a, b, Rad) == pytest.approx(rms, rel=1e-9)


def test_table_frames_right_and_left():
    # A right leg in ISB axes: x anterior, y up, z right = lateral.
    f = frame_z_first([0, 0, 0], [0, 0, 0.04], [0, 0, -0.04], [0.01, 0.4, 0.05], "right")
    np.testing.assert_allclose(f.axes[:, 2], [0, 0, 1], atol=1e-12)
    assert f.axes[:, 0] @ [1, 0, 0] > 0.99 and f.handedness == 1
    # The mirrored (left) leg: lateral is -z, the triad is left-handed, x still anterior.
    g = frame_z_first([0, 0, 0], [0, 0, -0.04], [0, 0, 0.04], [0.01, 0.4, -0.05], "left")
    assert g.axes[:, 0] @ [1, 0, 0] > 0.99 and g.axes[:, 2] @ [0, 0, -1] > 0.99 and g.handedness == -1
    t = frame_y_first([0, 0.4, 0], [0.0, 0, 0.035], [0.0, 0, -0.035], [0, 0.4, 0], "right")
    np.testing.assert_allclose(t.axes, np.eye(3), atol=1e-12)


def test_mesh_io_mm_on_disk_m_inside_and_vertex_order(tmp_path):
    s = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    v = s.vertices[::-1].copy()  # a non-trivial order that must survive
    f = (len(v) - 1) - s.faces
    write_mesh(tmp_path / "b.ply", v, f)
    raw = trimesh.load(tmp_path / "b.ply", process=False)
    np.testing.assert_allclose(raw.vertices, v * 1e3, rtol=1e-6)  # millimetres in the file
    back = read_mesh(tmp_path / "b.ply")
    np.testing.assert_allclose(back.vertices, v, atol=1e-9)
    np.testing.assert_array_equal(back.faces, f)
    n = vertex_normals(back.vertices, back.faces)
    radial = back.vertices / np.linalg.norm(back.vertices, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", n, radial).min() > 0.99
    pn = patch_normal(back.vertices, back.faces, patch_faces(back.vertices, back.faces, 0, 0.005))
    assert pn @ radial[0] > 0.99


def test_components_split_a_tibia_file_holding_the_fibula():
    tib = trimesh.creation.cylinder(radius=0.02, height=0.35, sections=64)
    fib = moved(trimesh.creation.cylinder(radius=0.007, height=0.3, sections=32), np.eye(3), [0.04, 0, -0.02])
    both = trimesh.util.concatenate([fib, tib])
    parts = components(both)
    assert len(parts) == 2 and parts[0].area == pytest.approx(tib.area)
    t, f = split_tibia_fibula(both)
    assert t.area == pytest.approx(tib.area) and f.area == pytest.approx(fib.area)
