"""The thesis's knee-model features and its PCA feature cases (5.5.1, Tables 8-12, Eq. 8-9).

Features of a knee, from its automatic frames (Tables 1-2):

* ``femur_spheres`` — centre (3) and radius of the lateral and of the medial condyle
  sphere: 8 numbers;
* ``tibia_lateral_plane``, ``tibia_medial_plane`` — the plateau centroid of that side (3)
  and the plane normal's two projection angles ``γ = atan2(n_y, n_x)``,
  ``δ = atan2(n_y, n_z)`` (Eq. 8): 5 numbers each; ``tibia_mean_plane`` the same for the
  whole plateau (the thesis's "medium" plane between the two);
* ``sphere_distances`` — distance between the femoral and the tibial sphere centres,
  lateral and medial (tibial spheres fitted to the plateau halves; the thesis's "sum or
  differences between the spheres' radius" is not defined further);
* ``knee_width`` — the distance between the two epicondyle markers, skin to skin;
* ``markers`` — the marker coordinates.

Coordinates are in the knee's marker frame: the markers fitted rigidly to the
reference configuration of the training knees, whose axes are those of Table 6 with the
greater trochanter (not on a partial knee) replaced by a point above the epicondyles,
away from the shank markers: ``x`` anterior, ``y`` proximal, ``z`` lateral. Lengths in
millimetres and angles in degrees in the case matrices, mixed in one MSE as the thesis's
Eq. 9 does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from .fitting import fit_sphere
from .frame import Frame, frame_z_first
from .mesh_io import KneeSet
from .model import KneeModel
from .partial_frames import femur_partial_frame, tibia_partial_frame
from .pca import fit_pca, predict_scores
from .procrustes import apply_rigid, generalised_procrustes, kabsch

__all__ = ["KneeFeatures", "knee_features", "FeatureCase", "FEMUR_CASES", "TIBIA_CASES", "case_matrices",
           "feature_loocv", "FeatureLoocv", "knee_marker_frame"]

Array = NDArray[np.float64]


@dataclass
class KneeFeatures:
    """Raw features of knees in the meshes' frame (metres, unit normals)."""

    subjects: tuple[str, ...]
    marker_names: tuple[str, ...]
    markers: Array  # (n, M, 3)
    femur_centres: Array  # (n, 2, 3) lateral, medial
    femur_radii: Array  # (n, 2)
    plateau_points: Array  # (n, 3, 3) lateral, medial, whole plateau centroid
    plateau_normals: Array  # (n, 3, 3) lateral, medial, mean plane
    tibia_centres: Array  # (n, 2, 3) spheres on the plateau halves
    side: str


def knee_features(knees: KneeSet, model: KneeModel) -> KneeFeatures:
    """Automatic frames and markers (exactly placed, the model's set) of every knee."""
    import trimesh

    n = len(knees.subjects)
    fc, fr = np.zeros((n, 2, 3)), np.zeros((n, 2))
    pp, pn, tc = np.zeros((n, 3, 3)), np.zeros((n, 3, 3)), np.zeros((n, 2, 3))
    cfg = model.config
    for i in range(n):
        fm = trimesh.Trimesh(knees.vertices_m["femur"][i], knees.faces["femur"], process=False)
        tm = trimesh.Trimesh(knees.vertices_m["tibia"][i], knees.faces["tibia"], process=False)
        F = femur_partial_frame(fm, cfg.side, cfg.frames, cfg.proximal_hint)
        T = tibia_partial_frame(tm, cfg.side, cfg.frames, cfg.proximal_hint, femur_origin=F.frame.origin)
        fc[i] = F.lateral_sphere.centre, F.medial_sphere.centre
        fr[i] = F.lateral_sphere.radius, F.medial_sphere.radius
        pp[i] = T.lateral_centroid, T.medial_centroid, T.mean_plane.point
        pn[i] = T.lateral_plane.normal, T.medial_plane.normal, T.mean_plane.normal
        # Tibial spheres on the plateau halves (flat: large, unstable radii, as the thesis found).
        V = np.asarray(tm.vertices)
        depth = T.proximal_m - V @ T.frame.axes[:, 1]
        up = (depth < cfg.frames.plateau_depth_m)
        mid = 0.5 * (T.lateral_centroid + T.medial_centroid)
        side_of = (V - mid) @ T.frame.axes[:, 2]
        for k, sel in enumerate((up & (side_of > 0), up & (side_of <= 0))):
            tc[i, k] = fit_sphere(V[sel]).centre
    mk = model.markers_on(knees.vertices_m["femur"], knees.vertices_m["tibia"])
    return KneeFeatures(knees.subjects, model.marker_names, mk, fc, fr, pp, pn, tc, cfg.side)


def knee_marker_frame(reference: Array, names: tuple[str, ...], side: str) -> Frame:
    """The anatomical axes of a reference marker configuration (see the module)."""
    idx = {n: i for i, n in enumerate(names)}
    knl, knm = reference[idx["KNL"]], reference[idx["KNM"]]
    mid = 0.5 * (knl + knm)
    shank = reference[[i for n, i in idx.items() if n not in ("KNL", "KNM")]].mean(0)
    return frame_z_first(mid, knl, knm, mid + (mid - shank), side)


@dataclass(frozen=True)
class FeatureCase:
    """A PCA case of Tables 8-9: the known blocks (measured) and the unknown (predicted)."""

    bone: str
    number: int
    known: tuple[str, ...]
    unknown: tuple[str, ...]
    note: str = ""


#: Table 8. The thesis's case 2 adds the subject's height too, which the SSM has not.
FEMUR_CASES = {
    1: FeatureCase("femur", 1, ("markers",), ("femur_spheres",)),
    2: FeatureCase("femur", 2, ("markers", "knee_width"), ("femur_spheres",), "height not in the SSM"),
    3: FeatureCase("femur", 3, ("markers",), ("femur_spheres", "sphere_distances")),
}
#: Table 9.
TIBIA_CASES = {
    1: FeatureCase("tibia", 1, ("markers",), ("tibia_lateral_plane", "tibia_medial_plane")),
    2: FeatureCase("tibia", 2, ("markers",), ("femur_spheres", "tibia_lateral_plane", "tibia_medial_plane")),
    3: FeatureCase("tibia", 3, ("markers",), ("femur_spheres", "tibia_mean_plane")),
    4: FeatureCase("tibia", 4, ("markers",), ("tibia_mean_plane",)),
}


def _eq8_deg(n: Array) -> Array:
    """Eq. 8 angles of unit normals (..., 3) in (x anterior, y proximal, z lateral): γ, δ in degrees."""
    return np.degrees(np.stack([np.arctan2(n[..., 1], n[..., 0]), np.arctan2(n[..., 1], n[..., 2])], axis=-1))


def _block(feat: KneeFeatures, name: str, R: Array, t: Array, frame: Frame) -> tuple[Array, list[str]]:
    """One feature block of every knee, in its marker frame (mm, deg), with labels."""
    def pts(p: Array) -> Array:  # (n, K, 3) meshes' frame → knee frame, mm
        return 1e3 * frame.local(apply_rigid(R, t, p))

    def dirs(v: Array) -> Array:
        return np.einsum("nij,nkj->nki", R, v) @ frame.axes

    if name == "markers":
        x = pts(feat.markers)
        return x.reshape(len(x), -1), [f"{m}{c}" for m in feat.marker_names for c in "xyz"]
    if name == "knee_width":
        i, j = feat.marker_names.index("KNL"), feat.marker_names.index("KNM")
        return 1e3 * np.linalg.norm(feat.markers[:, i] - feat.markers[:, j], axis=1)[:, None], ["width"]
    if name == "femur_spheres":
        c = pts(feat.femur_centres)
        r = 1e3 * feat.femur_radii
        return (np.concatenate([c[:, 0], r[:, :1], c[:, 1], r[:, 1:]], axis=1),
                ["CLx", "CLy", "CLz", "rL", "CMx", "CMy", "CMz", "rM"])
    planes = {"tibia_lateral_plane": (0, "PL"), "tibia_medial_plane": (1, "PM"), "tibia_mean_plane": (2, "Pm")}
    if name in planes:
        k, lab = planes[name]
        p = pts(feat.plateau_points[:, k:k + 1])[:, 0]
        a = _eq8_deg(dirs(feat.plateau_normals[:, k:k + 1])[:, 0])
        return np.concatenate([p, a], axis=1), [f"{lab}x", f"{lab}y", f"{lab}z", f"γ{lab[1:]}", f"δ{lab[1:]}"]
    if name == "sphere_distances":
        d = 1e3 * np.linalg.norm(feat.femur_centres - feat.tibia_centres, axis=-1)
        return d, ["dL", "dM"]
    raise ConfigError(f"feature block {name!r} is not defined")


def case_matrices(feat: KneeFeatures, case: FeatureCase, train: Array) -> tuple[Array, Array, list[str], list[str]]:
    """Known and unknown matrices of a case for every knee, in the marker frame of ``train``.

    The reference configuration comes from the training knees only; each knee (training
    or not) is placed by the rigid fit of its own markers to it.
    """
    ref, _, _ = generalised_procrustes(feat.markers[train])
    R, t = kabsch(feat.markers, np.broadcast_to(ref, feat.markers.shape))
    frame = knee_marker_frame(ref, feat.marker_names, feat.side)
    kb = [_block(feat, b, R, t, frame) for b in case.known]
    ub = [_block(feat, b, R, t, frame) for b in case.unknown]
    return (np.concatenate([b[0] for b in kb], axis=1), np.concatenate([b[0] for b in ub], axis=1),
            sum((b[1] for b in kb), []), sum((b[1] for b in ub), []))


@dataclass
class FeatureLoocv:
    """Per left-out knee: Eq. 9's MSE over the predicted features and each absolute error."""

    case: FeatureCase
    method: str
    subjects: tuple[str, ...]
    mse: Array  # (n,)
    abs_error: Array  # (n, U)
    labels: list[str]
    explained_ratio: Array  # of the PCA on all the knees of the run


def feature_loocv(feat: KneeFeatures, case: FeatureCase, index: Array | None = None, method: str = "pinv",
                  n_components: int | None = None, noise_sd: float = 0.5) -> FeatureLoocv:
    """LOOCV (Eq. 9) of a feature case over the knees ``index``.

    Parameters
    ----------
    feat : KneeFeatures
    case : FeatureCase
    index : array of int, optional
        The knees of the run (all by default).
    method : {"pinv", "min", "map"}
        ``pinv`` is the thesis's "classic PCA", ``min`` its Eq. 7 minimisation.
    n_components : int, optional
        Components used (all the training knees allow by default).
    noise_sd : float
        ``map``: the known features' noise (mm).
    """
    idx = np.arange(len(feat.subjects)) if index is None else np.asarray(index, int)
    n = len(idx)
    mse, err = np.zeros(n), None
    labels: list[str] = []
    for j in range(n):
        train = np.delete(idx, j)
        K, U, kl, labels = case_matrices(feat, case, train)
        M = np.concatenate([K, U], axis=1)
        p = fit_pca(M[train])
        known = np.arange(K.shape[1])
        a = predict_scores(p, known, K[idx[j]], method, n_components, noise_sd=noise_sd)
        pred = p.reconstruct(a)[K.shape[1]:]
        e = pred - U[idx[j]]
        err = np.zeros((n, len(e))) if err is None else err
        err[j] = np.abs(e)
        mse[j] = np.mean(e**2)
    K, U, _, _ = case_matrices(feat, case, idx)
    ev = fit_pca(np.concatenate([K, U], axis=1)[idx]).explained_ratio
    return FeatureLoocv(case, method, tuple(feat.subjects[i] for i in idx), mse, err, labels, ev)
