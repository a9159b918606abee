"""Cross-sections of bone meshes: slice centroids along an axis, and cutting a bone short.

The long axis of a partial bone (thesis 5.1) is the line through the centroids of thin
slices. Here a slice's centroid is the length-weighted centroid of its outline (the
section contour through the surface mesh): on a cylinder it lies exactly on the axis,
it needs no consistently oriented contour, and the whole stack of planes is cut in one
vectorised pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .frame import unit

__all__ = ["Slices", "slice_centroids", "extent_along", "cut_mesh", "cut_to_knee", "principal_axis"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Slices:
    """Slices of a mesh by planes ``(p - origin) · axis = height``.

    Attributes
    ----------
    heights_m : (K,) the plane offsets along ``axis``
    centroids : (K, 3) outline centroids (NaN where a plane misses the mesh)
    perimeter_m : (K,) outline lengths (0 where it misses)
    """

    heights_m: Array
    centroids: Array
    perimeter_m: Array

    @property
    def valid(self) -> NDArray[np.bool_]:
        return self.perimeter_m > 0


def extent_along(vertices: ArrayLike, axis: ArrayLike) -> tuple[float, float]:
    """Smallest and largest ``v · axis`` over the vertices (the bone's ends along ``axis``)."""
    h = np.asarray(vertices, dtype=float) @ unit(axis, "slice axis")
    return float(h.min()), float(h.max())


def slice_centroids(mesh, axis: ArrayLike, heights_m: ArrayLike, origin: ArrayLike = (0.0, 0.0, 0.0)) -> Slices:
    """Outline centroids of the sections of ``mesh`` by planes normal to ``axis``.

    All planes at once: every (face, plane) pair the plane crosses gives one segment
    between the two crossed edges; segment lengths and midpoints are summed per plane.
    (trimesh's ``mesh_multiplane`` gives the same outlines, plane by plane, ~20× slower.)

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Or anything with ``vertices`` (V, 3) and ``faces`` (F, 3).
    axis : array_like, shape (3,)
        Plane normal (normalised here).
    heights_m : array_like, shape (K,)
        Plane offsets from ``origin`` along ``axis``, in any order.
    origin : array_like, shape (3,)

    Returns
    -------
    Slices
    """
    n = unit(axis, "slice axis")
    h = np.asarray(heights_m, dtype=float)
    V = np.asarray(mesh.vertices, dtype=float)
    F = np.asarray(mesh.faces)
    K = len(h)
    cents = np.full((K, 3), np.nan)
    per = np.zeros(K)
    if K == 0:
        return Slices(h, cents, per)
    d = (V - np.asarray(origin, float)) @ n
    # Nudge vertices lying exactly on a plane so every crossing has exactly two crossed edges.
    order = np.argsort(h)
    hs = h[order]
    on = np.isin(d, hs)
    if on.any():
        d = np.where(on, d + 1e-12 * max(1.0, np.abs(d).max()), d)
    df = d[F]  # (F, 3)
    lo = np.searchsorted(hs, df.min(1), side="right")
    hi = np.searchsorted(hs, df.max(1), side="left")
    cnt = np.maximum(hi - lo, 0)
    if cnt.sum() == 0:
        return Slices(h, cents, per)
    face = np.repeat(np.arange(len(F)), cnt)
    k = np.repeat(lo, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    hk = hs[k]
    pts = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        da, db = df[face, a], df[face, b]
        cross = (da - hk) * (db - hk) < 0
        s_ = np.where(cross, (hk - da) / np.where(cross, db - da, 1.0), np.nan)
        pa, pb = V[F[face, a]], V[F[face, b]]
        pts.append((pa + s_[:, None] * (pb - pa), cross))
    # Exactly two of the three edges cross: pick them in order.
    (p0, c0), (p1, c1), (p2, c2) = pts
    first = np.where(c0[:, None], p0, p1)
    second = np.where((c0 & c1)[:, None], p1, p2)
    length = np.linalg.norm(second - first, axis=1)
    mid = 0.5 * (first + second)
    per_s = np.bincount(k, weights=length, minlength=K)
    acc = np.stack([np.bincount(k, weights=length * mid[:, c], minlength=K) for c in range(3)], axis=1)
    ok = per_s > 0
    cs = np.full((K, 3), np.nan)
    cs[ok] = acc[ok] / per_s[ok, None]
    cents[order] = cs
    per[order] = per_s
    return Slices(h, cents, per)


def cut_mesh(mesh, axis: ArrayLike, origin: ArrayLike, keep: str = "below"):
    """The faces of a mesh entirely on one side of the plane through ``origin`` normal to ``axis``.

    Used to cut a full bone to the 80-100 mm an MRI of the knee would hold (thesis 5.3).
    Faces the plane crosses are dropped rather than split, so the cut edge is ragged by
    up to one triangle (about a millimetre on these meshes) and left open; the frames
    use surface points and slices at least ``end_margin_m`` away from it.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    axis, origin : array_like, shape (3,)
    keep : {"below", "above"}
        Keep the side against ``axis`` (below) or along it (above).

    Returns
    -------
    trimesh.Trimesh
        The kept faces, with unused vertices removed (order of the rest kept).
    """
    import trimesh

    n = unit(axis, "cut axis")
    if keep not in ("below", "above"):
        raise ValueError("keep must be 'below' or 'above'")
    V = np.asarray(mesh.vertices, float)
    F = np.asarray(mesh.faces)
    h = (V - np.asarray(origin, float)) @ n
    side = h <= 0 if keep == "below" else h >= 0
    faces = F[side[F].all(axis=1)]
    if len(faces) == 0:
        raise InputError("cutting the bone left nothing: the cut plane is outside the mesh")
    used = np.unique(faces)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(len(used))
    return trimesh.Trimesh(V[used], remap[faces], process=False, validate=False)


def principal_axis(mesh, proximal_hint: ArrayLike = (0.0, 0.0, 1.0)) -> Array:
    """The direction of largest extent of a (full, long) bone, pointing along ``proximal_hint``.

    The area-weighted principal axis of the surface: on a whole femur or tibia this is
    its length, within a few degrees of the anatomical axis.
    """
    V = np.asarray(mesh.vertices, float)
    F = np.asarray(mesh.faces)
    tri = V[F]
    a = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    c = tri.mean(1)
    m = a @ c / a.sum()
    q = (c - m) * np.sqrt(a / a.sum())[:, None]
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    d = vt[0]
    return d if d @ np.asarray(proximal_hint, float) > 0 else -d


def cut_to_knee(mesh, bone: str, length_m: float, proximal_hint: ArrayLike = (0.0, 0.0, 1.0)):
    """A full femur (tibia) cut to its distal (proximal) ``length_m`` along its principal axis.

    This is what a knee MRI of a long bone holds (thesis 5.3: "cut almost at 100 mm").

    Parameters
    ----------
    mesh : trimesh.Trimesh
    bone : {"femur", "tibia"}
    length_m : float
    proximal_hint : array_like, shape (3,)

    Returns
    -------
    trimesh.Trimesh
    """
    if bone not in ("femur", "tibia"):
        raise ValueError("bone must be 'femur' or 'tibia'")
    if not length_m > 0:
        raise InputError(f"cut length {length_m} m: expected a positive length")
    axis = principal_axis(mesh, proximal_hint)
    lo, hi = extent_along(mesh.vertices, axis)
    if length_m >= hi - lo:
        return mesh
    if bone == "femur":
        return cut_mesh(mesh, axis, axis * (lo + length_m), keep="below")
    return cut_mesh(mesh, axis, axis * (hi - length_m), keep="above")
