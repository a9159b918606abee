"""Leave-one-out cross-validation of the knee model (thesis 5.5.2, Eq. 9) and held-out tests.

Each knee in turn is left out, the model is trained on the others from scratch
(template, landmarks, marker frame, PCA), the left-out knee's markers are placed on its
true bones (exactly, or scattered by a :class:`~ergocap.knee.markers.SkinModel`) and its
femur and tibia are predicted from those markers alone. The error of a bone is the RMS
over its vertices of the distance between predicted and true vertex (the SSM's vertex
correspondence is the truth's), in metres.

Next to it, the two references the error is read against:

* ``mean_as_is`` — the training mean shape where it stands in the files' frame (what a
  generic model gives without any subject data);
* ``mean_rigid_to_truth`` — the training mean shape moved rigidly onto the true bone
  (Kabsch on all vertices, each bone on its own): the best any rigid placement of the
  mean could do, which needs the truth itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .markers import SkinModel
from .mesh_io import KneeSet
from .model import BONES, KneeModel, KneeModelConfig, train_knee_model
from .procrustes import apply_rigid, kabsch

__all__ = ["Condition", "KneeErrors", "evaluate_model", "loocv", "holdout", "vertex_rms"]

Array = NDArray[np.float64]


def vertex_rms(a: Array, b: Array) -> Array:
    """RMS over vertices of ``|a - b|`` (last two axes (V, 3)); metres in, metres out."""
    return np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=-1), axis=-1))


@dataclass(frozen=True)
class Condition:
    """How the test markers are made and the model asked: a named evaluation condition."""

    name: str = "exact"
    skin: SkinModel = field(default_factory=SkinModel)
    method: str | None = None
    noise_sd_m: float | None = None
    n_components: int | None = None


@dataclass
class KneeErrors:
    """Vertex RMS errors (metres) of knees predicted under some conditions.

    Attributes
    ----------
    subjects : tuple of str
    rms_m : dict
        condition name → array (n_subjects, repeats, 2): femur, tibia.
    mean_as_is_m, mean_rigid_to_truth_m : (n_subjects, 2)
    """

    subjects: tuple[str, ...]
    rms_m: dict[str, Array]
    mean_as_is_m: Array
    mean_rigid_to_truth_m: Array

    def summary(self) -> dict:
        """Median, mean, 90th percentile and max per bone and condition, in millimetres."""
        def stats(x: Array) -> dict:
            x = 1e3 * np.asarray(x)
            return {b: {"median_mm": float(np.median(x[..., i])), "mean_mm": float(np.mean(x[..., i])),
                        "p90_mm": float(np.percentile(x[..., i], 90)), "max_mm": float(np.max(x[..., i]))}
                    for i, b in enumerate(BONES)}

        return {"n_subjects": len(self.subjects), "conditions": {k: stats(v) for k, v in self.rms_m.items()},
                "mean_as_is": stats(self.mean_as_is_m), "mean_rigid_to_truth": stats(self.mean_rigid_to_truth_m)}


def _references(model: KneeModel, train: KneeSet, test: KneeSet) -> tuple[Array, Array]:
    raw_mean = {b: train.vertices_m[b].mean(0) for b in BONES}
    shape_mean = {b: model.pca.mean[s].reshape(-1, 3) for b, s in zip(BONES, model._slices()[1:])}
    as_is = np.stack([vertex_rms(raw_mean[b], test.vertices_m[b]) for b in BONES], axis=-1)
    rig = []
    for b in BONES:
        R, t = kabsch(np.broadcast_to(shape_mean[b], test.vertices_m[b].shape), test.vertices_m[b])
        rig.append(vertex_rms(apply_rigid(R, t, np.broadcast_to(shape_mean[b], test.vertices_m[b].shape)),
                              test.vertices_m[b]))
    return as_is, np.stack(rig, axis=-1)


def evaluate_model(model: KneeModel, test: KneeSet, conditions: list[Condition] | None = None, repeats: int = 1,
                   seed: int = 0) -> dict[str, Array]:
    """Predict every knee of ``test`` from its markers under each condition.

    Returns
    -------
    dict
        condition name → (n_test, repeats, 2) femur/tibia vertex RMS, metres.
    """
    conditions = conditions or [Condition()]
    rng = np.random.default_rng(seed)
    out: dict[str, Array] = {}
    for c in conditions:
        reps = 1 if c.skin.is_exact else repeats
        err = np.zeros((len(test.subjects), reps, 2))
        for r in range(reps):
            mk = model.markers_on(test.vertices_m["femur"], test.vertices_m["tibia"],
                                  None if c.skin.is_exact else c.skin, rng)
            for i in range(len(test.subjects)):
                p = model.predict(mk[i], c.method, c.noise_sd_m, c.n_components, check_domain=False)
                err[i, r] = (vertex_rms(p.femur, test.vertices_m["femur"][i]), vertex_rms(p.tibia, test.vertices_m["tibia"][i]))
        out[c.name] = err
    return out


def loocv(knees: KneeSet, config: KneeModelConfig | None = None, conditions: list[Condition] | None = None,
          repeats: int = 1, seed: int = 0, progress=None) -> KneeErrors:
    """Leave-one-out cross-validation (see the module).

    Parameters
    ----------
    knees : KneeSet
    config : KneeModelConfig, optional
    conditions : list of Condition, optional
        Exact markers by default.
    repeats : int
        Draws of the skin scatter per knee (conditions with scatter only).
    seed : int
    progress : callable, optional
        Called with (done, total) after each fold.

    Returns
    -------
    KneeErrors
    """
    n = len(knees.subjects)
    conditions = conditions or [Condition()]
    rms: dict[str, list] = {c.name: [] for c in conditions}
    as_is, rig = np.zeros((n, 2)), np.zeros((n, 2))
    for i in range(n):
        train, test = knees.subset(np.arange(n) != i), knees.subset([i])
        model = train_knee_model(train, config)
        ev = evaluate_model(model, test, conditions, repeats, seed + i)
        for k, v in ev.items():
            rms[k].append(v[0])
        a, r = _references(model, train, test)
        as_is[i], rig[i] = a[0], r[0]
        if progress is not None:
            progress(i + 1, n)
    return KneeErrors(knees.subjects, {k: np.stack(v) for k, v in rms.items()}, as_is, rig)


def holdout(train: KneeSet, test: KneeSet, config: KneeModelConfig | None = None,
            conditions: list[Condition] | None = None, repeats: int = 1, seed: int = 0) -> tuple[KneeModel, KneeErrors]:
    """Train once on ``train`` and predict every knee of ``test`` (knees outside the training set)."""
    model = train_knee_model(train, config)
    ev = evaluate_model(model, test, conditions, repeats, seed)
    a, r = _references(model, train, test)
    return model, KneeErrors(test.subjects, ev, a, r)
