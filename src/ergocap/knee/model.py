"""The knee shape model: femur and tibia meshes predicted from skin markers (thesis 5.5).

Training (:func:`train_knee_model`), on knees that share one vertex order per bone:

1. The template: the knees aligned to each other (generalised Procrustes on all their
   vertices) and averaged.
2. The landmarks: the automatic frames of the template's femur and tibia (Tables 1-2)
   and the rules of :mod:`ergocap.knee.landmarks` give one vertex per marker, carried to
   every knee by the correspondence (the same vertex index).
3. The markers: each landmark moved out along its normal by the marker set's nominal
   tissue and the marker radius (:func:`ergocap.knee.markers.place_markers`, exact).
4. The marker frame: every knee moved rigidly so its markers best fit their common mean
   configuration (generalised Procrustes on the markers alone).
5. PCA of ``[markers, femur vertices, tibia vertices]`` in that frame (Eq. 2-4).

Prediction (:meth:`KneeModel.predict`): markers → rigid fit to the reference
configuration → scores from the marker features (Eq. 5-6, regularised by default, see
:mod:`ergocap.knee.pca`) → femur and tibia vertices → moved back into the markers' frame.

The artifact (:meth:`KneeModel.save`) is one ``.npz``: a JSON header (format, version,
``length_unit: "m"``, the subjects and files it came from, the domain: side, marker
names and landmarks, vertex and face counts with a digest of each bone's faces) and the
arrays. A model trained on GPL-3.0 meshes (knee_ssm) is derived from them: keep it out
of the MIT repository.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import CalibrationError, ConfigError, InputError
from .frame import check_side
from .landmarks import LandmarkConfig, femur_knee_landmarks, tibia_knee_landmarks
from .markers import Marker, SkinModel, marker_set, place_markers
from .mesh_io import KneeSet, faces_digest, patch_faces, patch_normal
from .partial_frames import PartialFrameConfig, femur_partial_frame, tibia_partial_frame
from .pca import PCA, PREDICTION_METHODS, fit_pca, predict_scores
from .procrustes import apply_rigid, generalised_procrustes, invert_rigid, kabsch

__all__ = ["KneeModelConfig", "KneeModel", "KneePrediction", "train_knee_model", "template_landmarks",
           "MODEL_FORMAT", "MODEL_VERSION", "BONES"]

Array = NDArray[np.float64]

MODEL_FORMAT = "ergocap-knee-pca"
MODEL_VERSION = 1
BONES = ("femur", "tibia")


@dataclass(frozen=True)
class KneeModelConfig:
    """How a knee model is trained and, by default, how it predicts.

    Attributes
    ----------
    marker_set : str
        A name of :data:`ergocap.knee.markers.MARKER_SETS`.
    side : {"right", "left"}
        The side of every training knee.
    marker_radius_m : float
        Radius of the markers (their centre is this far off the skin).
    skin_patch_radius_m : float
        The skin over a landmark is smoother than the bone under it: markers are moved
        out along the mean normal of the bone within this radius of the landmark (on
        the template; the same faces on every knee).
    method : {"map", "pinv", "min"}
        Score prediction (:mod:`ergocap.knee.pca`).
    noise_sd_m : float
        Marker noise assumed by ``map`` (its regularisation).
    n_components : int or None
        Components kept (all by default).
    proximal_hint : tuple of float
        Roughly proximal in the meshes' coordinates.
    """

    marker_set: str = "knee6"
    side: str = "right"
    marker_radius_m: float = 0.007
    skin_patch_radius_m: float = 0.010
    method: str = "map"
    noise_sd_m: float = 0.0005
    n_components: int | None = None
    proximal_hint: tuple[float, float, float] = (0.0, 0.0, 1.0)
    frames: PartialFrameConfig = field(default_factory=PartialFrameConfig)
    landmarks: LandmarkConfig = field(default_factory=LandmarkConfig)

    def __post_init__(self) -> None:
        marker_set(self.marker_set)
        check_side(self.side)
        if self.method not in PREDICTION_METHODS:
            raise ConfigError(f"method {self.method!r}: expected one of {', '.join(PREDICTION_METHODS)}")
        if not self.noise_sd_m >= 0:
            raise ConfigError(f"noise_sd_m {self.noise_sd_m}: expected a non-negative length in metres")


@dataclass(frozen=True)
class KneePrediction:
    """A predicted knee in the frame of the markers it came from (metres)."""

    femur: Array
    tibia: Array
    marker_fit_rms_m: float  # residual of the rigid fit of the markers to the model's reference


def _knee_template(knees: KneeSet) -> dict[str, Array]:
    """Mean femur and tibia after aligning all knees on all their vertices."""
    V = np.concatenate([knees.vertices_m["femur"], knees.vertices_m["tibia"]], axis=1)
    ref, _, _ = generalised_procrustes(V, iterations=3, tol=1e-7)
    nf = knees.vertices_m["femur"].shape[1]
    return {"femur": ref[:nf], "tibia": ref[nf:]}


def template_landmarks(template: dict[str, Array], faces: dict[str, Array], cfg: KneeModelConfig) -> dict[str, int]:
    """Landmark vertex indices on a template knee (automatic frames + landmark rules)."""
    import trimesh

    fm = trimesh.Trimesh(template["femur"], faces["femur"], process=False, validate=False)
    tm = trimesh.Trimesh(template["tibia"], faces["tibia"], process=False, validate=False)
    F = femur_partial_frame(fm, cfg.side, cfg.frames, cfg.proximal_hint)
    T = tibia_partial_frame(tm, cfg.side, cfg.frames, cfg.proximal_hint, femur_origin=F.frame.origin)
    out = femur_knee_landmarks(fm.vertices, F.frame, F.distal_m, F.long_axis.direction, cfg.landmarks)
    out.update(tibia_knee_landmarks(tm.vertices, T.frame, T.proximal_m, cfg.landmarks))
    return out


@dataclass
class KneeModel:
    """A trained knee model (see the module); build it with :func:`train_knee_model` or :meth:`load`."""

    config: KneeModelConfig
    markers: tuple[Marker, ...]
    landmark_vertex: dict[str, int]  # marker name → vertex index on its bone
    reference_markers: Array  # (M, 3) the marker frame's configuration
    pca: PCA
    faces: dict[str, Array]
    subjects: tuple[str, ...]
    source: dict[str, Any]
    training_marker_residual_m: Array  # (n,) rigid-fit RMS of each training knee's markers
    skin_patch: dict[str, Array]  # marker name → faces of its bone whose mean normal is the skin's normal

    # -- layout of the feature vector ------------------------------------------------
    @property
    def marker_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.markers)

    @property
    def n_vertices(self) -> dict[str, int]:
        """Vertices per bone of the model's domain."""
        return dict(self._nv)

    def __post_init__(self) -> None:
        nf = self.source.get("n_vertices", {}).get("femur")
        if nf is None:
            raise ConfigError("knee model: the number of femur vertices is missing from its source record")
        rest = len(self.pca.mean) - 3 * len(self.markers)
        self._nv = {"femur": int(nf), "tibia": int(rest // 3 - nf) if rest > 0 else 0}

    def _slices(self) -> tuple[slice, slice, slice]:
        nm = 3 * len(self.markers)
        nf = 3 * self._nv["femur"]
        return slice(0, nm), slice(nm, nm + nf), slice(nm + nf, None)

    def check_topology(self, bone: str, faces: ArrayLike, where: str) -> None:
        """Refuse a mesh whose faces are not the model's for ``bone`` (no vertex correspondence).

        Raises
        ------
        CalibrationError
        """
        f = np.asarray(faces)
        if f.shape != self.faces[bone].shape or not np.array_equal(f, self.faces[bone]):
            raise CalibrationError(
                f"{where}: {len(f)} faces with another connectivity than the model's {bone} "
                f"({len(self.faces[bone])} faces, {self._nv[bone]} vertices): the model's domain is meshes with its "
                "training vertex order")

    # -- markers ---------------------------------------------------------------------
    def markers_on(self, femur_m: ArrayLike, tibia_m: ArrayLike, skin: SkinModel | None = None,
                   rng: np.random.Generator | None = None) -> Array:
        """Markers placed on bones with the model's vertex order, exactly as in training.

        Parameters
        ----------
        femur_m, tibia_m : array_like, shape (Vf, 3) / (Vt, 3) or batched (N, V, 3)
        skin : SkinModel, optional
            Scatter on top of the nominal placement (``None``: exact, as training).
        rng : numpy.random.Generator, optional

        Returns
        -------
        numpy.ndarray, shape (M, 3) or (N, M, 3)
        """
        verts = {"femur": np.asarray(femur_m, float), "tibia": np.asarray(tibia_m, float)}
        for b in BONES:
            if verts[b].shape[-2] != self._nv[b]:
                raise CalibrationError(
                    f"{b}: {verts[b].shape[-2]} vertices, but the model's domain is meshes with its training "
                    f"vertex order ({self._nv[b]} {b} vertices)")
        pts = np.stack([verts[m.bone][..., self.landmark_vertex[m.name], :] for m in self.markers], axis=-2)
        nrm = np.stack([patch_normal(verts[m.bone], self.faces[m.bone], self.skin_patch[m.name])
                        for m in self.markers], axis=-2)
        s = replace(skin or SkinModel(), marker_radius_m=self.config.marker_radius_m)
        return place_markers(pts, nrm, np.array([m.tissue_m for m in self.markers]), s, rng)

    def marker_array(self, markers: dict[str, ArrayLike], where: str = "markers") -> Array:
        """The model's markers, in its order, from a name → position mapping.

        Names match case-insensitively; an ``R``/``L`` side prefix (``RKNL``) is accepted
        when it is the model's side. Extra markers are ignored.

        Raises
        ------
        CalibrationError
            A marker of the model is missing, or a side prefix contradicts the model.
        """
        side_prefix = "R" if self.config.side == "right" else "L"
        other = "L" if side_prefix == "R" else "R"
        lookup = {k.upper(): np.asarray(v, float) for k, v in markers.items()}
        out, missing = [], []
        for name in self.marker_names:
            u = name.upper()
            if u in lookup:
                out.append(lookup[u])
            elif side_prefix + u in lookup:
                out.append(lookup[side_prefix + u])
            elif other + u in lookup:
                raise CalibrationError(f"{where}: {other}{name} is a {'left' if other == 'L' else 'right'}-side marker; "
                                       f"this model is of {self.config.side} knees")
            else:
                missing.append(name)
        if missing:
            raise CalibrationError(f"{where}: the model needs markers {', '.join(self.marker_names)}; "
                                   f"missing {', '.join(missing)}")
        return np.stack(out)

    # -- prediction ------------------------------------------------------------------
    def predict(self, markers_m: ArrayLike, method: str | None = None, noise_sd_m: float | None = None,
                n_components: int | None = None, check_domain: bool = True) -> KneePrediction:
        """Femur and tibia from the markers alone, in the markers' frame.

        Parameters
        ----------
        markers_m : array_like, shape (M, 3)
            The model's markers, in its order (:meth:`marker_array`), metres.
        method, noise_sd_m, n_components
            Override the model's configuration.
        check_domain : bool
            Refuse markers whose configuration is far from every training knee's.

        Returns
        -------
        KneePrediction

        Raises
        ------
        CalibrationError
            Wrong number of markers, or markers that no rigid motion brings near the
            model's reference configuration (another marker set, units, side, or a knee
            outside the model's domain).
        """
        d = np.asarray(markers_m, float)
        if d.shape != self.reference_markers.shape:
            raise CalibrationError(f"markers: expected {len(self.markers)} markers ({', '.join(self.marker_names)}), "
                                   f"got an array of shape {d.shape}")
        R, t = kabsch(d, self.reference_markers)
        aligned = apply_rigid(R, t, d)
        rms = float(np.sqrt(np.mean(np.sum((aligned - self.reference_markers) ** 2, -1))))
        limit = self.domain_limit_m
        if check_domain and rms > limit:
            raise CalibrationError(
                f"markers: after the best rigid fit they are {1e3 * rms:.1f} mm RMS from the model's reference "
                f"configuration (training knees at most {1e3 * self.training_marker_residual_m.max():.1f} mm, limit "
                f"{1e3 * limit:.1f} mm): another marker set, wrong units or side, or a knee outside the model's domain")
        m_sl, f_sl, t_sl = self._slices()
        known = np.arange(m_sl.stop)
        a = predict_scores(self.pca, known, aligned.ravel(), method or self.config.method,
                           n_components if n_components is not None else self.config.n_components,
                           self.config.noise_sd_m if noise_sd_m is None else noise_sd_m)
        x = self.pca.reconstruct(a)
        Ri, ti = invert_rigid(R, t)
        fem = apply_rigid(Ri, ti, x[f_sl].reshape(-1, 3))
        tib = apply_rigid(Ri, ti, x[t_sl].reshape(-1, 3))
        return KneePrediction(fem, tib, rms)

    @property
    def domain_limit_m(self) -> float:
        """Largest rigid-fit residual of the markers :meth:`predict` accepts: the training
        maximum plus 10 mm (room for skin and noise, not for a different knee or set)."""
        return float(self.training_marker_residual_m.max() + 0.010)

    # -- artifact --------------------------------------------------------------------
    def header(self) -> dict[str, Any]:
        """The JSON header of the artifact."""
        cfg = asdict(self.config)
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "length_unit": "m",
            "created_utc": self.source.get("created_utc"),
            "subjects": list(self.subjects),
            "source": {k: v for k, v in self.source.items() if k not in ("created_utc",)},
            "domain": {
                "side": self.config.side,
                "bones": {b: {"n_vertices": self._nv[b], "n_faces": int(len(self.faces[b])),
                              "faces_sha256": faces_digest(self.faces[b])} for b in BONES},
                "markers": [{"name": m.name, "bone": m.bone, "landmark": m.landmark, "vertex": self.landmark_vertex[m.name],
                             "tissue_m": m.tissue_m, "skin_patch_faces": [int(i) for i in self.skin_patch[m.name]]}
                            for m in self.markers],
                "marker_radius_m": self.config.marker_radius_m,
                "marker_frame": "rigid (Kabsch) fit of the markers to reference_markers",
                "training_marker_residual_m": {"median": float(np.median(self.training_marker_residual_m)),
                                               "max": float(self.training_marker_residual_m.max())},
                "accepts_marker_residual_up_to_m": self.domain_limit_m,
            },
            "features": {"layout": ["markers (M×3)", "femur vertices (Vf×3)", "tibia vertices (Vt×3)"],
                         "n_features": int(len(self.pca.mean))},
            "pca": {"n_components": int(len(self.pca.variances)), "n_samples": self.pca.n_samples,
                    "explained_ratio": self.pca.explained_ratio.tolist(), "total_variance_m2": self.pca.total_variance},
            "config": cfg,
        }

    def save(self, path: str | Path) -> None:
        """Write the ``.npz`` artifact (JSON header + arrays, metres)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        with open(p, "wb") as fh:
            np.savez(fh, header=np.array(json.dumps(self.header())), mean=self.pca.mean,
                     components=self.pca.components.astype(np.float32), variances=self.pca.variances,
                     reference_markers=self.reference_markers, faces_femur=self.faces["femur"].astype(np.int32),
                     faces_tibia=self.faces["tibia"].astype(np.int32),
                     training_marker_residual_m=self.training_marker_residual_m)

    @classmethod
    def load(cls, path: str | Path) -> "KneeModel":
        """Read an artifact written by :meth:`save`.

        Raises
        ------
        InputError
            Not a knee model, another format version, or arrays that disagree with the header.
        """
        p = Path(path)
        if not p.is_file():
            raise InputError(f"knee model {p} does not exist")
        try:
            z = np.load(p, allow_pickle=False)
            h = json.loads(str(z["header"]))
        except Exception as e:
            raise InputError(f"knee model {p}: not an ergocap knee model (.npz with a JSON header): {e}") from None
        if h.get("format") != MODEL_FORMAT:
            raise InputError(f"knee model {p}: format {h.get('format')!r}, expected {MODEL_FORMAT!r}")
        if h.get("version") != MODEL_VERSION:
            raise InputError(f"knee model {p}: version {h.get('version')}, this ergocap reads version {MODEL_VERSION}")
        if h.get("length_unit") != "m":
            raise InputError(f"knee model {p}: length_unit {h.get('length_unit')!r}, expected 'm'")
        c = dict(h["config"])
        fr = dict(c["frames"])
        fr["condyle_radius_m"] = tuple(fr.get("condyle_radius_m", PartialFrameConfig().condyle_radius_m))
        c["frames"] = PartialFrameConfig(**fr)
        lm = dict(c["landmarks"])
        for k in ("tuberosity_band_m", "condyle_band_m"):
            lm[k] = tuple(lm[k])
        c["landmarks"] = LandmarkConfig(**lm)
        c["proximal_hint"] = tuple(c["proximal_hint"])
        cfg = KneeModelConfig(**c)
        dom = h["domain"]
        markers = tuple(Marker(m["name"], m["bone"], m["landmark"], float(m["tissue_m"])) for m in dom["markers"])
        faces = {"femur": np.asarray(z["faces_femur"], np.int64), "tibia": np.asarray(z["faces_tibia"], np.int64)}
        for b in BONES:
            if faces_digest(faces[b]) != dom["bones"][b]["faces_sha256"]:
                raise InputError(f"knee model {p}: the {b} faces do not match the digest in its header")
        mean = np.asarray(z["mean"], float)
        comps = np.asarray(z["components"], float)
        pca = PCA(mean, comps, np.asarray(z["variances"], float), float(h["pca"]["total_variance_m2"]),
                  int(h["pca"]["n_samples"]))
        nm = 3 * len(markers)
        expected = nm + 3 * (dom["bones"]["femur"]["n_vertices"] + dom["bones"]["tibia"]["n_vertices"])
        if mean.shape != (expected,) or comps.shape[1] != expected:
            raise InputError(f"knee model {p}: arrays of {mean.shape[0]} features, the header says {expected}")
        src = dict(h["source"])
        src["created_utc"] = h.get("created_utc")
        return cls(cfg, markers, {m["name"]: int(m["vertex"]) for m in dom["markers"]},
                   np.asarray(z["reference_markers"], float), pca, faces, tuple(h["subjects"]), src,
                   np.asarray(z["training_marker_residual_m"], float),
                   {m["name"]: np.asarray(m["skin_patch_faces"], np.int64) for m in dom["markers"]})


def train_knee_model(knees: KneeSet, config: KneeModelConfig | None = None, source: dict[str, Any] | None = None) -> KneeModel:
    """Train the knee model on knees with one vertex order per bone (see the module).

    Parameters
    ----------
    knees : KneeSet
        At least 3 subjects (metres).
    config : KneeModelConfig, optional
    source : dict, optional
        Extra provenance recorded in the artifact (folder, licence files).

    Returns
    -------
    KneeModel
    """
    cfg = config or KneeModelConfig()
    n = len(knees.subjects)
    if n < 3:
        raise InputError(f"knee model: needs at least 3 knees, got {n}")
    markers = marker_set(cfg.marker_set)
    template = _knee_template(knees)
    lm = template_landmarks(template, knees.faces, cfg)
    vertex = {m.name: lm[m.landmark] for m in markers}
    patch = {m.name: patch_faces(template[m.bone], knees.faces[m.bone], vertex[m.name], cfg.skin_patch_radius_m)
             for m in markers}
    nv = {b: int(knees.vertices_m[b].shape[1]) for b in BONES}
    placeholder = PCA(np.zeros(3 * (len(markers) + nv["femur"] + nv["tibia"])), np.zeros((0, 1)), np.zeros(0), 0.0, n)
    model = KneeModel(cfg, markers, vertex, np.zeros((len(markers), 3)), placeholder, knees.faces, knees.subjects,
                      {"n_vertices": nv}, np.zeros(n), patch)
    mk = model.markers_on(knees.vertices_m["femur"], knees.vertices_m["tibia"])  # (n, M, 3), as in prediction
    ref, R, t = generalised_procrustes(mk)
    am = apply_rigid(R, t, mk)
    resid = np.sqrt(np.mean(np.sum((am - ref) ** 2, -1), axis=1))
    X = np.concatenate([am.reshape(n, -1), apply_rigid(R, t, knees.vertices_m["femur"]).reshape(n, -1),
                        apply_rigid(R, t, knees.vertices_m["tibia"]).reshape(n, -1)], axis=1)
    pca = fit_pca(X, cfg.n_components)
    src = {"created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "files_unit": "mm",
           "n_vertices": model.source["n_vertices"], "files": knees.files}
    src.update(source or {})
    return KneeModel(cfg, markers, vertex, ref, pca, knees.faces, knees.subjects, src, resid, patch)
