"""Analytic test bones built with trimesh: spheres, cylinders and boxes with known parameters.

Coordinates of the canonical bone: x anterior, y proximal, z the subject's right (metres).
Each builder returns the mesh moved by a known rigid motion and the truth in the same frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

#: A fixed, unremarkable pose of the test bones in "scanner" coordinates.
R_SCAN = Rotation.from_euler("xyz", [8.0, -6.0, 21.0], degrees=True).as_matrix()
T_SCAN = np.array([0.031, -0.012, 0.207])


def moved(mesh: trimesh.Trimesh, R=R_SCAN, t=T_SCAN) -> trimesh.Trimesh:
    return trimesh.Trimesh(mesh.vertices @ np.asarray(R).T + t, mesh.faces, process=False)


def join(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    """Concatenate (no boolean union: the parts overlap inside, which the frames must tolerate)."""
    return trimesh.util.concatenate(list(meshes))


@dataclass
class SyntheticFemur:
    mesh: trimesh.Trimesh  # in scanner coordinates; "proximal" = R_SCAN @ y
    lateral_centre: np.ndarray
    medial_centre: np.ndarray
    lateral_radius: float
    medial_radius: float
    shaft_direction: np.ndarray  # unit, proximal
    side: str
    proximal_hint: np.ndarray


def synthetic_femur(side: str = "right") -> SyntheticFemur:
    """Two condyle spheres (r 20 and 22 mm, centres 44 mm apart) under a 12 mm shaft tilted 4°.

    The shaft's axis passes 8 mm anterior of the sphere centres, so the posterior
    condyles stand out further behind it than the front does (the anatomy the frame reads).
    """
    zl = 1.0 if side == "right" else -1.0  # the lateral side's z
    cl, cm = np.array([0.0, 0.0, 0.022 * zl]), np.array([0.0, 0.0, -0.022 * zl])
    rl, rm = 0.020, 0.022
    d = np.array([0.0, np.cos(np.radians(4.0)), np.sin(np.radians(4.0)) * zl])
    base = np.array([0.008, 0.025, 0.0])
    shaft = trimesh.creation.cylinder(radius=0.012, segment=[base, base + 0.10 * d / d[1]], sections=96)
    s_l = trimesh.creation.icosphere(subdivisions=4, radius=rl)
    s_l.apply_translation(cl)
    s_m = trimesh.creation.icosphere(subdivisions=4, radius=rm)
    s_m.apply_translation(cm)
    mesh = moved(join(shaft, s_l, s_m))
    return SyntheticFemur(mesh, R_SCAN @ cl + T_SCAN, R_SCAN @ cm + T_SCAN, rl, rm, R_SCAN @ d, side, R_SCAN @ np.array([0, 1.0, 0]))


def _box(lo, hi, edge=0.002) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    b = trimesh.creation.box(extents=hi - lo)
    b.apply_translation(0.5 * (lo + hi))
    v, f = trimesh.remesh.subdivide_to_size(b.vertices, b.faces, max_edge=edge)
    return trimesh.Trimesh(v, f, process=False)


@dataclass
class SyntheticTibia:
    mesh: trimesh.Trimesh
    origin: np.ndarray  # the plateau midpoint projected on the shaft axis
    axes: np.ndarray  # expected columns x (anterior), y (proximal), z (lateral)
    side: str
    proximal_hint: np.ndarray


def synthetic_tibia(side: str = "right") -> SyntheticTibia:
    """A flat plateau (two lobes and an anterior bridge, so notched at the back) on a 15 mm shaft.

    Symmetric about z = 0, so the lateral and medial plateau centroids differ only in z.
    """
    lobe_l = _box([-0.025, -0.010, 0.005], [0.025, 0.0, 0.038])
    lobe_m = _box([-0.025, -0.010, -0.038], [0.025, 0.0, -0.005])
    bridge = _box([-0.010, -0.010, -0.005], [0.025, 0.0, 0.005])
    shaft = trimesh.creation.cylinder(radius=0.015, segment=[[0, -0.120, 0], [0, -0.010, 0]], sections=96)
    mesh = moved(join(lobe_l, lobe_m, bridge, shaft))
    zl = 1.0 if side == "right" else -1.0
    axes = R_SCAN @ np.column_stack([[1.0, 0, 0], [0, 1.0, 0], [0, 0, zl]])
    return SyntheticTibia(mesh, T_SCAN.copy(), axes, side, R_SCAN @ np.array([0, 1.0, 0]))
