"""Bone meshes in and out: PLY/STL/OBJ through trimesh, millimetres on disk, metres inside.

Segmented bones (the knee SSM, MRI segmentations) are stored in millimetres; ergocap
computes in SI, so :func:`read_mesh` scales by 1e-3 on the way in and :func:`write_mesh`
by 1e3 on the way out. Vertex order is kept exactly (``process=False``): the PCA model's
correspondences are vertex indices.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = [
    "MM", "read_mesh", "write_mesh", "vertex_normals", "patch_faces", "patch_normal", "faces_digest", "KneeSet", "load_knee_dir",
    "BONE_FILE_NAMES", "components", "split_tibia_fibula",
]

#: Metres per millimetre: the files' unit.
MM = 1e-3

#: How a bone is spelled in ``<subject>_<Bone>.ply`` (knee_ssm spells them with a capital).
BONE_FILE_NAMES = {"femur": "Femur", "tibia": "Tibia"}


def read_mesh(path: str | Path, unit_m: float = MM):
    """Read a triangle mesh and return it with vertices in metres.

    Parameters
    ----------
    path : str or Path
        PLY, STL, OBJ, OFF (anything trimesh reads as one triangle mesh).
    unit_m : float
        Metres per file unit; millimetres (1e-3) by default.

    Returns
    -------
    trimesh.Trimesh
        Vertices and faces exactly in file order (no merging, no reordering).

    Raises
    ------
    InputError
        Missing or unreadable file, or not a triangle mesh.
    """
    import trimesh

    p = Path(path)
    if not p.is_file():
        raise InputError(f"mesh {p} does not exist")
    try:
        m = trimesh.load(p, process=False, validate=False)
        if isinstance(m, trimesh.Scene):  # OBJ/GLB with several parts: one mesh of them all
            m = trimesh.util.concatenate(list(m.geometry.values()))
    except Exception as e:  # trimesh raises many kinds on a bad file
        raise InputError(f"mesh {p}: cannot read it as a triangle mesh ({type(e).__name__}: {e})") from None
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise InputError(f"mesh {p}: no triangles in it")
    v = np.asarray(m.vertices, dtype=float) * unit_m
    if not np.all(np.isfinite(v)):
        raise InputError(f"mesh {p}: vertices that are not finite numbers")
    return trimesh.Trimesh(v, np.asarray(m.faces), process=False, validate=False)


def write_mesh(path: str | Path, vertices_m: ArrayLike, faces: ArrayLike, unit_m: float = MM) -> None:
    """Write a binary PLY in millimetres (or ``unit_m``), keeping vertex order.

    Parameters
    ----------
    path : str or Path
    vertices_m : array_like, shape (V, 3)
        Vertices in metres.
    faces : array_like, shape (F, 3)
    unit_m : float
        Metres per file unit.
    """
    import trimesh

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    m = trimesh.Trimesh(np.asarray(vertices_m, dtype=float) / unit_m, np.asarray(faces), process=False, validate=False)
    p.write_bytes(trimesh.exchange.ply.export_ply(m, encoding="binary", vertex_normal=False))


def vertex_normals(vertices: ArrayLike, faces: ArrayLike) -> NDArray[np.float64]:
    """Outward unit normals at the vertices, the area-weighted mean of the adjacent faces.

    Computed from the geometry (not read from the file) so that a moved or
    re-meshed bone gets normals that move with it.

    Parameters
    ----------
    vertices : array_like, shape (V, 3) or (N, V, 3)
    faces : array_like, shape (F, 3)

    Returns
    -------
    numpy.ndarray, same shape as ``vertices``
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    batch = v.ndim == 3
    vb = v if batch else v[None]
    n = np.empty_like(vb)
    nv = vb.shape[1]
    idx = f.ravel()
    for i, vi in enumerate(vb):
        tri = vi[f]
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # 2·area·normal
        w = np.repeat(fn, 3, axis=0)  # one row per (face, corner), in idx order
        for c in range(3):
            n[i, :, c] = np.bincount(idx, weights=w[:, c], minlength=nv)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)
    return n if batch else n[0]


def patch_faces(vertices: ArrayLike, faces: ArrayLike, centre: int, radius_m: float) -> NDArray[np.int64]:
    """Faces whose three corners lie within ``radius_m`` of vertex ``centre`` (at least its own faces)."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    near = np.linalg.norm(v - v[centre], axis=1) <= radius_m
    sel = np.flatnonzero(near[f].all(axis=1))
    own = np.flatnonzero(np.any(f == centre, axis=1))
    return np.union1d(sel, own)


def patch_normal(vertices: ArrayLike, faces: ArrayLike, patch: ArrayLike) -> NDArray[np.float64]:
    """Area-weighted mean unit normal of the faces ``patch`` (the skin's normal over a landmark).

    Parameters
    ----------
    vertices : array_like, shape (V, 3) or (N, V, 3)
    faces : array_like, shape (F, 3)
    patch : array_like of int
        Face indices.

    Returns
    -------
    numpy.ndarray, shape (3,) or (N, 3)
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)[np.asarray(patch, int)]
    tri = v[..., f, :]  # (..., P, 3, 3)
    n = np.cross(tri[..., 1, :] - tri[..., 0, :], tri[..., 2, :] - tri[..., 0, :]).sum(axis=-2)
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)


def faces_digest(faces: ArrayLike) -> str:
    """SHA-256 of the face array (int32, C order): a topology's identity in a model's domain."""
    return hashlib.sha256(np.ascontiguousarray(np.asarray(faces, dtype=np.int32)).tobytes()).hexdigest()


@dataclass(frozen=True)
class KneeSet:
    """Femur and tibia meshes of several subjects sharing one topology per bone.

    Attributes
    ----------
    subjects : tuple of str
    vertices_m : dict
        ``{"femur": (N, Vf, 3), "tibia": (N, Vt, 3)}`` in metres, the files' frame.
    faces : dict
        ``{"femur": (Ff, 3), "tibia": (Ft, 3)}``, identical for every subject.
    files : dict
        ``{"femur": [...], "tibia": [...]}`` paths, in subject order.
    """

    subjects: tuple[str, ...]
    vertices_m: dict[str, NDArray[np.float64]]
    faces: dict[str, NDArray[np.int64]]
    files: dict[str, list[str]]

    def subset(self, index: ArrayLike) -> "KneeSet":
        """The subjects at ``index`` (an integer array or a boolean mask)."""
        idx = np.arange(len(self.subjects))[np.asarray(index)]
        return KneeSet(tuple(self.subjects[i] for i in idx), {b: v[idx] for b, v in self.vertices_m.items()},
                       self.faces, {b: [f[i] for i in idx] for b, f in self.files.items()})


def load_knee_dir(folder: str | Path, subjects: list[str] | None = None, unit_m: float = MM) -> KneeSet:
    """Read ``<subject>_Femur.ply`` and ``<subject>_Tibia.ply`` of every subject in a folder.

    Parameters
    ----------
    folder : str or Path
    subjects : list of str, optional
        Only these subjects (in this order); all subjects with both files by default.
    unit_m : float
        Metres per file unit (millimetres).

    Returns
    -------
    KneeSet

    Raises
    ------
    InputError
        No subject with both bones, a missing file, or a mesh whose vertex count or faces
        differ from the first subject's (no vertex correspondence).
    """
    d = Path(folder)
    if not d.is_dir():
        raise InputError(f"mesh folder {d} does not exist")
    found: dict[str, dict[str, Path]] = {}
    pat = re.compile(r"^(?P<s>.+)_(?P<b>femur|tibia)\.ply$", re.IGNORECASE)
    for p in sorted(d.iterdir()):
        m = pat.match(p.name)
        if m:
            found.setdefault(m["s"], {})[m["b"].lower()] = p
    if subjects is None:
        subjects = [s for s, b in found.items() if {"femur", "tibia"} <= set(b)]
    if not subjects:
        raise InputError(f"mesh folder {d}: no <subject>_Femur.ply with its <subject>_Tibia.ply")
    verts: dict[str, list] = {"femur": [], "tibia": []}
    faces: dict[str, np.ndarray] = {}
    files: dict[str, list[str]] = {"femur": [], "tibia": []}
    for s in subjects:
        for bone in ("femur", "tibia"):
            p = found.get(s, {}).get(bone)
            if p is None:
                raise InputError(f"mesh folder {d}: {s}_{BONE_FILE_NAMES[bone]}.ply is missing")
            m = read_mesh(p, unit_m)
            f = np.asarray(m.faces)
            if bone not in faces:
                faces[bone] = f
            elif f.shape != faces[bone].shape or not np.array_equal(f, faces[bone]):
                raise InputError(
                    f"mesh {p}: {len(m.vertices)} vertices / {len(f)} faces with a different connectivity from "
                    f"{files[bone][0]} ({verts[bone][0].shape[0]} vertices, {len(faces[bone])} faces): "
                    "the PCA needs one vertex order per bone across subjects")
            elif len(m.vertices) != verts[bone][0].shape[0]:
                raise InputError(f"mesh {p}: {len(m.vertices)} vertices, expected {verts[bone][0].shape[0]}")
            verts[bone].append(np.asarray(m.vertices))
            files[bone].append(str(p))
    return KneeSet(tuple(subjects), {b: np.stack(v) for b, v in verts.items()}, faces, files)


def components(mesh) -> list:
    """The connected parts of a mesh, largest surface first (a "tibia" file may hold the fibula too).

    Returns
    -------
    list of trimesh.Trimesh
        Each part with its own compact vertex array (order within it kept).
    """
    import trimesh
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    V = np.asarray(mesh.vertices, float)
    F = np.asarray(mesh.faces)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    n, lab = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(V), len(V))),
                                  directed=False)
    if n == 1:
        return [mesh]
    flab = lab[F[:, 0]]
    parts = []
    for k in range(n):
        fk = F[flab == k]
        if len(fk) == 0:
            continue
        used = np.unique(fk)
        remap = np.full(len(V), -1)
        remap[used] = np.arange(len(used))
        parts.append(trimesh.Trimesh(V[used], remap[fk], process=False, validate=False))
    return sorted(parts, key=lambda m: -float(m.area))


def split_tibia_fibula(mesh, min_share: float = 0.05):
    """The tibia (largest part) and the fibula (next part, if at least ``min_share`` of its area) of a mesh."""
    parts = components(mesh)
    fib = parts[1] if len(parts) > 1 and parts[1].area >= min_share * parts[0].area else None
    return parts[0], fib
