"""Automatic frames on partial bones, as a knee MRI holds them (thesis 5.1, Tables 1-2).

Femur (Table 1): the long axis ``L'`` is the SVD line through the centroids of 2 mm
slices of the shaft; two spheres fitted to the posterior-distal surfaces of the condyles
give ``Z_f`` (medial centre → lateral centre) and the origin (their midpoint);
``X_f = L' ∧ Z_f`` (right leg) points anteriorly.

Tibia (Table 2): the long axis ``L''`` the same way, distally from the plateau; ``B'``
from the medial to the lateral plateau centroid; ``X_t = Y_t ∧ B'`` (right leg); the
origin is the projection of the femoral origin on the axis (the plateau midpoint's
projection when no femur is given).

Choices the thesis leaves open, made here and tested on the 80 SSM knees and the three
full legs:

* The slices start ``slice_start_m`` above the distal-most point of the femur (below
  the proximal-most point of the tibia) and stop ``end_margin_m`` short of the cut, so
  where the segmentation ends does not matter; at most ``n_slices``.
* Which way is anterior comes from the bone, not the file's axes. Femur: the posterior
  condyles stand further from the shaft axis than the trochlea. Tibia: the plateau's
  outline has its notch (the posterior intercondylar area) at the back. Lateral then
  follows from the side of the leg.
* Table 1 prints ``Y_f = L' ∧ X_f``, which is parallel to ``Z_f``, not proximal; the
  proximal axis used is ``Y_f = Z_f ∧ X_f`` (right) / ``X_f ∧ Z_f`` (left), as Table 3 has.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .fitting import Line, Plane, Sphere, fit_line, fit_plane, fit_sphere
from .frame import Frame, check_side, lateral_direction, unit
from .mesh_io import split_tibia_fibula, vertex_normals
from .slicing import Slices, extent_along, slice_centroids

__all__ = [
    "PartialFrameConfig", "FemurPartialFrame", "TibiaPartialFrame", "femur_partial_frame", "tibia_partial_frame",
    "vertex_areas",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PartialFrameConfig:
    """Parameters of the automatic frames (metres).

    Attributes
    ----------
    slice_step_m : float
        Slice spacing (thesis: 2 mm).
    n_slices : int or None
        At most this many slices (thesis: 40); None keeps every slice up to the cut.
    femur_slice_start_m, tibia_slice_start_m : float
        First slice above the femur's distal-most point / below the tibia's proximal-most
        point. The femur default skips the epiphysis, which the stability study (5.3,
        Fig. 2) shows biases the axis.
    end_margin_m : float
        No slice closer than this to the cut end of the bone.
    min_slices : int
        Fewer usable slices is an error (the bone is too short for the slice start).
    condyle_height_m : float
        Height of the distal femur searched for the condyle surfaces.
    plateau_depth_m : float
        Depth below the tibia's top searched for the plateau.
    axis_iterations : int
        Re-slice normal to the new axis this many times.
    sphere_band_m : float
        Surface points within this distance of a fitted condyle sphere are refitted.
    condyle_radius_m : tuple of float
        A condyle sphere outside this range of radii is a failed fit (an error).
    """

    slice_step_m: float = 0.002
    n_slices: int | None = 40
    femur_slice_start_m: float = 0.040
    tibia_slice_start_m: float = 0.025
    end_margin_m: float = 0.003
    min_slices: int = 6
    condyle_height_m: float = 0.040
    plateau_depth_m: float = 0.015
    axis_iterations: int = 3
    sphere_band_m: float = 0.002
    condyle_radius_m: tuple[float, float] = (0.008, 0.060)


def vertex_areas(vertices: ArrayLike, faces: ArrayLike) -> Array:
    """A third of the area of the faces around each vertex (weights independent of mesh density)."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    a = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return np.bincount(f.ravel(), weights=np.repeat(a / 3.0, 3), minlength=len(v))


@dataclass(frozen=True)
class _Axis:
    line: Line
    slices: Slices
    lo_m: float  # extent of the bone along the axis
    hi_m: float


def _long_axis(mesh, hint: Array, start_from: str, cfg: PartialFrameConfig, start_m: float) -> _Axis:
    """Iterate: slice normal to the current axis, fit the line through the centroids."""
    axis = unit(hint, "proximal hint")
    for _ in range(max(1, cfg.axis_iterations)):
        lo, hi = extent_along(mesh.vertices, axis)
        if start_from == "distal":
            first, last = lo + start_m, hi - cfg.end_margin_m
            h = np.arange(first, last + 1e-12, cfg.slice_step_m)
        else:
            first, last = hi - start_m, lo + cfg.end_margin_m
            h = np.arange(first, last - 1e-12, -cfg.slice_step_m)
        if cfg.n_slices is not None:
            h = h[: cfg.n_slices]
        sl = slice_centroids(mesh, axis, h)
        if sl.valid.sum() < cfg.min_slices:
            raise InputError(
                f"bone too short for the long axis: {int(sl.valid.sum())} slices between {1e3 * start_m:.0f} mm from its "
                f"{start_from} end and its cut ({1e3 * (hi - lo):.0f} mm long along the axis); at least {cfg.min_slices} needed")
        line = fit_line(sl.centroids[sl.valid])
        d = line.direction if line.direction @ axis > 0 else -line.direction
        axis = d
        line = Line(line.point, d, line.rms)
    lo, hi = extent_along(mesh.vertices, axis)
    return _Axis(line, sl, lo, hi)


def _transverse_major(points: Array, axis: Array) -> Array:
    """Unit major direction of ``points`` in the plane normal to ``axis``."""
    q = points - points.mean(0)
    q = q - np.outer(q @ axis, axis)
    w, e = np.linalg.eigh(q.T @ q)
    d = e[:, -1]
    return unit(d - (d @ axis) * axis, "transverse major axis")


def _robust_sphere(points: Array, normals: Array, weights: Array, band_m: float, iterations: int = 3,
                   min_radial: float = 0.7) -> tuple[Sphere, NDArray[np.bool_]]:
    """Fit a sphere, then refit on the points near it whose normals point away from its centre.

    ``min_radial`` is the least cosine between a point's normal and the radius through
    it; a voxel-step (staircase) segmentation needs it low, its normals are axis-aligned.
    """
    keep = np.ones(len(points), bool)
    s = fit_sphere(points, weights)
    for _ in range(iterations):
        r = points - s.centre
        d = np.linalg.norm(r, axis=1)
        radial = np.einsum("ij,ij->i", r, normals) / np.maximum(d, 1e-12)
        new = (np.abs(d - s.radius) < max(band_m, 2.5 * s.rms)) & (radial > min_radial)
        if new.sum() < 10 or np.array_equal(new, keep):
            break
        keep = new
        s = fit_sphere(points[keep], weights[keep])
    return s, keep


@dataclass(frozen=True)
class FemurPartialFrame:
    """The automatic femur frame and what it was built from (all in the mesh's frame, metres)."""

    frame: Frame
    side: str
    long_axis: Line
    slices: Slices
    lateral_sphere: Sphere
    medial_sphere: Sphere
    anterior: Array
    distal_m: float  # distal-most extent along the long axis
    proximal_m: float

    def to_dict(self) -> dict:
        return {"bone": "femur", "side": self.side, "frame": self.frame.to_dict(),
                "long_axis": {"point_m": self.long_axis.point.tolist(), "direction": self.long_axis.direction.tolist(),
                              "rms_m": self.long_axis.rms, "n_slices": int(self.slices.valid.sum())},
                "lateral_sphere": _sphere_dict(self.lateral_sphere), "medial_sphere": _sphere_dict(self.medial_sphere),
                "length_along_axis_m": self.proximal_m - self.distal_m}


@dataclass(frozen=True)
class TibiaPartialFrame:
    """The automatic tibia frame and its plateau (all in the mesh's frame, metres)."""

    frame: Frame
    side: str
    long_axis: Line
    slices: Slices
    lateral_centroid: Array
    medial_centroid: Array
    lateral_plane: Plane
    medial_plane: Plane
    mean_plane: Plane
    anterior: Array
    distal_m: float
    proximal_m: float
    origin_from: str = field(default="plateau")

    def to_dict(self) -> dict:
        return {"bone": "tibia", "side": self.side, "frame": self.frame.to_dict(), "origin_from": self.origin_from,
                "long_axis": {"point_m": self.long_axis.point.tolist(), "direction": self.long_axis.direction.tolist(),
                              "rms_m": self.long_axis.rms, "n_slices": int(self.slices.valid.sum())},
                "lateral_plateau_centroid_m": self.lateral_centroid.tolist(),
                "medial_plateau_centroid_m": self.medial_centroid.tolist(),
                "lateral_plane": _plane_dict(self.lateral_plane), "medial_plane": _plane_dict(self.medial_plane),
                "mean_plane": _plane_dict(self.mean_plane), "length_along_axis_m": self.proximal_m - self.distal_m}


def _sphere_dict(s: Sphere) -> dict:
    return {"centre_m": s.centre.tolist(), "radius_m": s.radius, "rms_m": s.rms}


def _plane_dict(p: Plane) -> dict:
    return {"point_m": p.point.tolist(), "normal": p.normal.tolist(), "rms_m": p.rms}


def femur_partial_frame(mesh, side: str = "right", config: PartialFrameConfig | None = None,
                        proximal_hint: ArrayLike = (0.0, 0.0, 1.0)) -> FemurPartialFrame:
    """Automatic frame of a (partial) distal femur (thesis Table 1).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Distal femur, vertices in metres.
    side : {"right", "left"}
    config : PartialFrameConfig, optional
    proximal_hint : array_like, shape (3,)
        Roughly proximal in the mesh's coordinates (only picks which end is the knee and
        seeds the axis iteration; +z in MRI/CT patient frames and in the knee SSM).

    Returns
    -------
    FemurPartialFrame

    Raises
    ------
    InputError
        Too short a bone for the slices, or condyles that cannot be fitted.
    """
    cfg = config or PartialFrameConfig()
    check_side(side)
    ax = _long_axis(mesh, np.asarray(proximal_hint, float), "distal", cfg, cfg.femur_slice_start_m)
    L = ax.line.direction
    V = np.asarray(mesh.vertices)
    N = vertex_normals(V, mesh.faces)
    W = vertex_areas(V, mesh.faces)
    h = V @ L
    region = h < ax.lo_m + cfg.condyle_height_m
    P = V[region]
    # Shaft axis point at the level of the condyles.
    s = ax.line.point + L * ((ax.lo_m + 0.5 * cfg.condyle_height_m) - ax.line.point @ L)
    ml0 = _transverse_major(P, L)
    ap0 = unit(np.cross(L, ml0), "AP direction")
    a = (P - s) @ ap0
    # Posterior condyles protrude further from the shaft axis than the trochlea.
    anterior = -ap0 if a.max() > -a.min() else ap0
    lateral = lateral_direction(anterior, L, side)
    m = (P - s) @ lateral
    split = 0.5 * (m.max() + m.min())
    n = N[region]
    distal_or_posterior = (n @ -L > -0.2) & (n @ -anterior > -0.2) & ((n @ -L + n @ -anterior) > 0.7)
    articular = distal_or_posterior & (np.abs(n @ lateral) < 0.6)
    spheres = {}
    for name, half in (("lateral", m > split), ("medial", m <= split)):
        sel = half & articular
        if sel.sum() < 20:
            raise InputError(f"femur: too few points on the {name} condyle ({int(sel.sum())}) to fit a sphere")
        spheres[name], _ = _robust_sphere(P[sel], n[sel], W[region][sel], cfg.sphere_band_m)
        if not cfg.condyle_radius_m[0] < spheres[name].radius < cfg.condyle_radius_m[1]:
            raise InputError(f"femur: the {name} condyle sphere has a radius of {1e3 * spheres[name].radius:.0f} mm "
                             f"(expected {1e3 * cfg.condyle_radius_m[0]:.0f}-{1e3 * cfg.condyle_radius_m[1]:.0f} mm): "
                             "the condyles are not where the long axis says the distal end is")
    cl, cm = spheres["lateral"].centre, spheres["medial"].centre
    Z = unit(cl - cm, "condyle axis")
    if side == "right":
        X = unit(np.cross(L, Z), "femur X")
        Y = np.cross(Z, X)
    else:
        X = unit(np.cross(Z, L), "femur X")
        Y = np.cross(X, Z)
    frame = Frame.from_axes(0.5 * (cl + cm), X, Y, Z)
    return FemurPartialFrame(frame, side, ax.line, ax.slices, spheres["lateral"], spheres["medial"], anterior,
                             ax.lo_m, ax.hi_m)


def _posterior_by_notch(P: Array, ml: Array, ap: Array) -> Array:
    """Of ``±ap``, the one on which the plateau outline is notched at the midline (posterior)."""
    c = P.mean(0)
    x, y = (P - c) @ ml, (P - c) @ ap
    xc, hw = 0.5 * (x.max() + x.min()), 0.5 * (x.max() - x.min())
    mid = np.abs(x - xc) < 0.08 * hw
    lobes = np.abs(np.abs(x - xc) - 0.45 * hw) < 0.08 * hw
    if mid.sum() == 0 or lobes.sum() == 0:
        raise InputError("tibia: cannot read the plateau outline (too few points at its midline)")
    depth = {s: (s * y[lobes]).max() - (s * y[mid]).max() for s in (1.0, -1.0)}
    return ap if depth[1.0] > depth[-1.0] else -ap


def tibia_partial_frame(mesh, side: str = "right", config: PartialFrameConfig | None = None,
                        proximal_hint: ArrayLike = (0.0, 0.0, 1.0),
                        femur_origin: ArrayLike | None = None, drop_fibula: bool = True) -> TibiaPartialFrame:
    """Automatic frame of a (partial) proximal tibia (thesis Table 2).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Proximal tibia, metres. A second connected part (the fibula) is left out.
    side : {"right", "left"}
    config : PartialFrameConfig, optional
    proximal_hint : array_like, shape (3,)
        Roughly proximal in the mesh's coordinates.
    femur_origin : array_like, shape (3,), optional
        The femoral origin ``O_f``; the tibial origin is its projection on the axis
        (Table 2). Without it, the projection of the plateau midpoint.
    drop_fibula : bool
        Keep only the largest connected part of the mesh (a segmentation's tibia file
        often holds the fibula too).

    Returns
    -------
    TibiaPartialFrame
    """
    cfg = config or PartialFrameConfig()
    check_side(side)
    if drop_fibula:  # a fibula in the same file would pull the slice centroids laterally
        mesh, _ = split_tibia_fibula(mesh)
    ax = _long_axis(mesh, np.asarray(proximal_hint, float), "proximal", cfg, cfg.tibia_slice_start_m)
    L = ax.line.direction
    V = np.asarray(mesh.vertices)
    h = V @ L
    top = h > ax.hi_m - cfg.plateau_depth_m
    ml0 = _transverse_major(V[top], L)
    ap0 = unit(np.cross(L, ml0), "AP direction")
    anterior = -_posterior_by_notch(V[top], ml0, ap0)
    lateral = lateral_direction(anterior, L, side)
    # The plateau surface: faces near the top that face proximally, weighted by area
    # (independent of how the surface is triangulated).
    F = np.asarray(mesh.faces)
    tri = V[F]
    fc = tri.mean(1)
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fa = 0.5 * np.linalg.norm(fn, axis=1)
    plateau = (fc @ L > ax.hi_m - cfg.plateau_depth_m) & (fn @ L > 0.6 * 2 * fa)
    P, w = fc[plateau], fa[plateau]
    if len(P) < 20:
        raise InputError(f"tibia: too few upward-facing faces on the plateau ({len(P)})")
    m = (P - P.mean(0)) @ lateral
    split = 0.5 * (m.max() + m.min())
    lat, med = m > split, m <= split
    cl, cm = w[lat] @ P[lat] / w[lat].sum(), w[med] @ P[med] / w[med].sum()

    def up(p: Plane) -> Plane:
        return p if p.normal @ L > 0 else Plane(p.point, -p.normal, p.rms)

    planes = [up(fit_plane(P[s], w[s])) for s in (lat, med, np.ones(len(P), bool))]
    B = unit(cl - cm, "plateau axis")
    Y = L
    if side == "right":
        X = unit(np.cross(Y, B), "tibia X")
        Z = np.cross(X, Y)
    else:
        X = unit(np.cross(B, Y), "tibia X")
        Z = np.cross(Y, X)
    src = "femur" if femur_origin is not None else "plateau"
    target = np.asarray(femur_origin, float) if femur_origin is not None else 0.5 * (cl + cm)
    o = ax.line.point + L * ((target - ax.line.point) @ L)
    frame = Frame.from_axes(o, X, Y, Z)
    return TibiaPartialFrame(frame, side, ax.line, ax.slices, cl, cm, planes[0], planes[1], planes[2], anterior,
                             ax.lo_m, ax.hi_m, src)
