"""Standard frames on full bones (thesis 5.2, Tables 3-4) and the landmarks they need.

Femur (Table 3): ``Z_Cf`` from the medial to the lateral epicondyle, ``X_Cf`` normal to
the plane of the two epicondyles and the greater trochanter, anterior; origin at the
epicondyles' midpoint. The femoral head (a sphere fit) is found too: it fixes which side
is medial, checks the side the caller gave, and gives the ISB hip centre.

Tibia (Table 4): ``Y_Ct`` from the malleoli's midpoint to the plateau's midpoint, ``X_Ct``
normal to the plane of the two malleoli and the plateau midpoint, anterior; origin at
the projection of the femoral origin on ``Y_Ct``. The lateral malleolus is on the
fibula (a separate mesh, or the second connected part of the tibia's); without one its proxy is the most lateral point of the distal tibia
(the fibular notch), which turns ``X_Ct`` towards the knee's axes by some degrees (how
much, on the one leg that has a fibula, is in ``docs/knee.md``).

Landmarks are automatic, each the extreme of the bone in a direction of its own frame
(``ergocap.knee.landmarks``), where the thesis picked them by hand in Geomagic.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .fitting import Sphere, fit_line
from .frame import Frame, frame_y_first, frame_z_first
from .landmarks import LandmarkConfig, extreme_vertex, femur_knee_landmarks
from .mesh_io import split_tibia_fibula, vertex_normals
from .partial_frames import (FemurPartialFrame, PartialFrameConfig, TibiaPartialFrame, _robust_sphere,
                             femur_partial_frame, tibia_partial_frame, vertex_areas)
from .slicing import cut_to_knee, extent_along, principal_axis, slice_centroids

__all__ = ["FemurStandardFrame", "TibiaStandardFrame", "femur_standard_frame", "tibia_standard_frame",
           "FullBoneConfig"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FullBoneConfig:
    """Where on a full bone the landmarks are searched (metres, fractions of its length)."""

    knee_part_m: float = 0.100  # the knee end, cut off to reuse the partial-bone frame's spheres and plateau
    head_fraction: float = 0.20  # proximal share of the femur holding head and trochanter
    head_cap_m: float = 0.025  # head points: within this of the top of the head
    malleolus_height_m: float = 0.025  # distal tibia searched for the fibular notch (no fibula)
    frames: PartialFrameConfig = field(default_factory=PartialFrameConfig)
    landmarks: LandmarkConfig = field(default_factory=LandmarkConfig)


@dataclass(frozen=True)
class FemurStandardFrame:
    """Table 3 frame of a full femur and its landmarks (mesh coordinates, metres)."""

    frame: Frame
    side: str
    lateral_epicondyle: Array
    medial_epicondyle: Array
    greater_trochanter: Array
    head: Sphere
    knee: FemurPartialFrame  # the automatic frame of its distal part (spheres, anterior)
    long_axis: Array

    def to_dict(self) -> dict:
        return {"bone": "femur", "side": self.side, "frame": self.frame.to_dict(),
                "lateral_epicondyle_m": self.lateral_epicondyle.tolist(),
                "medial_epicondyle_m": self.medial_epicondyle.tolist(),
                "greater_trochanter_m": self.greater_trochanter.tolist(),
                "head": {"centre_m": self.head.centre.tolist(), "radius_m": self.head.radius, "rms_m": self.head.rms}}


@dataclass(frozen=True)
class TibiaStandardFrame:
    """Table 4 frame of a full tibia and its landmarks (mesh coordinates, metres)."""

    frame: Frame
    side: str
    lateral_malleolus: Array
    medial_malleolus: Array
    plateau_midpoint: Array
    lateral_malleolus_from: str  # "fibula" or "tibia (fibular notch proxy)"
    knee: TibiaPartialFrame
    long_axis: Array

    def to_dict(self) -> dict:
        return {"bone": "tibia", "side": self.side, "frame": self.frame.to_dict(),
                "lateral_malleolus_m": self.lateral_malleolus.tolist(), "medial_malleolus_m": self.medial_malleolus.tolist(),
                "plateau_midpoint_m": self.plateau_midpoint.tolist(), "lateral_malleolus_from": self.lateral_malleolus_from}


def femur_standard_frame(mesh, side: str, proximal_hint: ArrayLike = (0.0, 0.0, 1.0),
                         config: FullBoneConfig | None = None) -> FemurStandardFrame:
    """Table 3 frame of a full femur.

    Raises
    ------
    InputError
        The femoral head is on the lateral side for the given ``side`` (the mesh is of
        the other leg), or no head can be fitted.
    """
    cfg = config or FullBoneConfig()
    L = principal_axis(mesh, proximal_hint)
    knee = femur_partial_frame(cut_to_knee(mesh, "femur", cfg.knee_part_m, L), side, cfg.frames, L)
    V = np.asarray(mesh.vertices)
    lo, hi = extent_along(V, L)
    lat = knee.frame.axes[:, 2]
    prox = V @ L > hi - cfg.head_fraction * (hi - lo)
    # The mid-shaft axis (slices over its middle), extended to the proximal end: the
    # distal axis alone misses it by centimetres on a bowed femur.
    sl = slice_centroids(mesh, L, np.linspace(lo + 0.3 * (hi - lo), lo + 0.7 * (hi - lo), 30))
    shaft = fit_line(sl.centroids[sl.valid])
    c = shaft.point + shaft.direction * ((hi - 0.5 * cfg.head_fraction * (hi - lo) - shaft.point @ L) / (shaft.direction @ L))
    m = (V - c) @ lat
    if -m[prox].min() < m[prox].max():
        raise InputError(f"femur: the proximal end reaches further laterally ({1e3 * m[prox].max():.0f} mm) than medially "
                         f"({1e3 * -m[prox].min():.0f} mm) for a {side} leg: the head is on the wrong side "
                         "(is it the other leg?)")
    N = vertex_normals(V, mesh.faces)
    W = vertex_areas(V, mesh.faces)
    # The head: around the proximal-most point of the medial half (the top of the head).
    top = V[extreme_vertex(V, L, prox & (m < 0), "femoral head")]
    head_pts = np.linalg.norm(V - top, axis=1) < cfg.head_cap_m
    if head_pts.sum() < 20:
        raise InputError("femur: too few points on the femoral head to fit a sphere")
    head, _ = _robust_sphere(V[head_pts], N[head_pts], W[head_pts], 0.002, iterations=8, min_radial=0.3)
    if not 0.010 < head.radius < 0.040:
        raise InputError(f"femur: the femoral head fit has a radius of {1e3 * head.radius:.0f} mm (expected 10-40 mm)")
    gt = V[extreme_vertex(V, lat, prox & (V @ L > hi - cfg.landmarks.trochanter_fraction * (hi - lo)), "greater trochanter")]
    epi = femur_knee_landmarks(V, knee.frame, lo, L, cfg.landmarks)
    le, me = V[epi["lateral_epicondyle"]], V[epi["medial_epicondyle"]]
    frame = frame_z_first(0.5 * (le + me), le, me, gt, side)
    return FemurStandardFrame(frame, side, le, me, gt, head, knee, L)


def tibia_standard_frame(mesh, side: str, proximal_hint: ArrayLike = (0.0, 0.0, 1.0), fibula=None,
                         femur_origin: ArrayLike | None = None, config: FullBoneConfig | None = None) -> TibiaStandardFrame:
    """Table 4 frame of a full tibia (with its fibula when given).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    side : {"right", "left"}
    proximal_hint : array_like, shape (3,)
    fibula : trimesh.Trimesh, optional
        Its distal-most point is the lateral malleolus. By default the second connected
        part of ``mesh``, if it has one (the shared legs' tibia files hold the fibula).
    femur_origin : array_like, shape (3,), optional
        The femoral origin, projected on ``Y_Ct`` for the origin (else the plateau midpoint).
    config : FullBoneConfig, optional
    """
    cfg = config or FullBoneConfig()
    mesh, fib_part = split_tibia_fibula(mesh)
    fibula = fibula if fibula is not None else fib_part
    L = principal_axis(mesh, proximal_hint)
    knee = tibia_partial_frame(cut_to_knee(mesh, "tibia", cfg.knee_part_m, L), side, cfg.frames, L, femur_origin)
    V = np.asarray(mesh.vertices)
    lo, hi = extent_along(V, L)
    lat = knee.frame.axes[:, 2]
    mm = V[int(np.argmin(V @ L))]  # the tip of the medial malleolus is the tibia's distal-most point
    if fibula is not None:
        F = np.asarray(fibula.vertices)
        lm = F[int(np.argmin(F @ L))]
        src = "fibula"
    else:
        lm = V[extreme_vertex(V, lat, V @ L < lo + cfg.malleolus_height_m, "fibular notch")]
        src = "tibia (fibular notch proxy)"
    if (lm - mm) @ lat <= 0:
        raise InputError(f"tibia: the distal-most point is not medial of the lateral malleolus for a {side} leg "
                         "(is it the other leg?)")
    mid = 0.5 * (knee.lateral_centroid + knee.medial_centroid)
    axes = frame_y_first(mid, lm, mm, mid, side).axes
    target = np.asarray(femur_origin, float) if femur_origin is not None else mid
    y = axes[:, 1]
    frame = Frame(mid + y * ((target - mid) @ y), axes)
    return TibiaStandardFrame(frame, side, lm, mm, mid, src, knee, L)
