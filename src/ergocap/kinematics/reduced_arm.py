"""The reduced, subject-specific 7-DoF arm (thesis 3.5): revolute joints on the subject's own axes, fitted to markers.

The upper limb as 7 revolute joints: the shoulder's three (flexion, abduction,
rotation, as ergocap's ZXY shoulder), then **two non-orthogonal hinges at the elbow**
(flexion, pronation) and **two at the wrist** (flexion, deviation) whose axes are
measured on the subject by functional movements, as the sensor-to-segment calibration
measures them (thesis 2.3.1, Eq. 11-13): the elbow flexion axis is fixed in the upper
arm, the pronation axis in the forearm, the wrist flexion axis in the forearm and the
deviation axis in the hand. Segment lengths and the markers' positions on the
segments come from a static trial of the same subject.

Geometry (every vector in ergocap's BCS axes: x anterior, y left, z up in the neutral
pose, where all joint angles are zero and every segment frame is parallel to the
thorax's)::

    R_ua = R_th J_sh(q1..3)       p_elbow = p_sh + R_ua L_ua
    R_fa = R_ua J_el(q4, q5) C_el   p_wrist = p_elbow + R_fa L_fa
    R_ha = R_fa J_wr(q6, q7) C_wr   marker  = p_segment + R_segment c

with ``J = Π_k Rot(a_k, q_k)`` along each joint's axes (the second axis of a pair
placed as ``C a`` so that it is the measured axis in the child frame). ``C`` is the
rotation two hinges cannot make: the carrying angle at the elbow, and whatever the
static trial shows beyond the two angles that fit it best; it is fixed so that the
static trial is reproduced exactly, with angles as close as possible to the ISB
decomposition there (so the angles stay comparable with ergocap's). The root (thorax orientation,
shoulder centre) is measured each frame. :meth:`ReducedArm.fit` finds the 7 angles per
frame that minimise the squared marker distances, by Levenberg-Marquardt with the
analytic Jacobian ``∂m/∂q_k = ω_k × (m − p_k)`` (ω_k the joint axis in the lab, p_k
its centre), vectorised over frames, angles kept inside physiological ranges (the
thesis's constraint; the steps are projected on the bounds).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import CalibrationError, InputError
from ..rotations import as_matrix, as_rotvec, axis_mean, conjugate, from_axis_angle, from_matrix, multiply, rotation_axes

__all__ = ["DOFS", "ReducedArm", "ReducedArmFit", "functional_axes", "build_reduced_arm", "FORMAT", "VERSION"]

Array = NDArray[np.float64]
FORMAT = "ergocap.reduced_arm"
VERSION = 1

#: The 7 degrees of freedom, in chain order (right arm), with the joint they belong to.
DOFS: tuple[tuple[str, str], ...] = (
    ("shoulder", "flexion"), ("shoulder", "abduction"), ("shoulder", "rotation"),
    ("elbow", "flexion"), ("elbow", "pronation"), ("wrist", "flexion"), ("wrist", "deviation"),
)
_JOINT_DOFS = {"shoulder": (0, 1, 2), "elbow": (3, 4), "wrist": (5, 6)}
#: The shoulder's axes (ergocap's ZXY shoulder in BCS axes: flexion about −y, abduction about −x, rotation about z).
SHOULDER_AXES = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
#: Nominal directions of the functional axes (BCS) with ergocap's signs: elbow flexion −y, pronation +z,
#: wrist flexion +x (towards the thumb), deviation +y (ulnar positive).
NOMINAL_AXES = {"elbow_flexion": np.array([0.0, -1.0, 0.0]), "elbow_pronation": np.array([0.0, 0.0, 1.0]),
                "wrist_flexion": np.array([1.0, 0.0, 0.0]), "wrist_deviation": np.array([0.0, 1.0, 0.0])}
#: Ranges of motion (degrees) the fit keeps to (after Winter 2009, the thesis's [82], rounded outwards).
DEFAULT_BOUNDS_DEG = {
    "shoulder_flexion": (-70.0, 190.0), "shoulder_abduction": (-60.0, 190.0), "shoulder_rotation": (-100.0, 110.0),
    "elbow_flexion": (-15.0, 160.0), "elbow_pronation": (-100.0, 110.0),
    "wrist_flexion": (-90.0, 90.0), "wrist_deviation": (-40.0, 50.0),
}
SEGMENTS = ("upper_arm", "forearm", "hand")


def _rot(axis: Array, angle: Array) -> Array:
    """Rotation matrices (N, 3, 3) about one unit axis (ergocap.rotations)."""
    return as_matrix(from_axis_angle(np.broadcast_to(np.asarray(axis, float), np.shape(angle) + (3,)), angle))


def _axis_in_frames(q_parent: Array, q_child: Array, fixed_in: str) -> tuple[Array, dict[str, float]]:
    """Mean rotation axis of the child relative to the parent, in the parent's or the child's frame."""
    q = multiply(conjugate(q_parent), q_child)
    ok = np.isfinite(q).all(axis=1)
    q = q[ok]
    if q.shape[0] < 10:
        raise CalibrationError("functional axis: fewer than 10 frames with both segments")
    # rotation_axes: axes of q(t)* q(t+1), i.e. in the moving (child) frame; for the parent frame, use q*.
    axes, step = rotation_axes(q if fixed_in == "child" else conjugate(q))
    fast = step > 0.2 * np.percentile(step, 95)
    res = axis_mean(axes[fast], weights=step[fast])
    return np.asarray(res.axis, float), {"planarity": float(res.planarity), "frames": int(q.shape[0])}


def functional_axes(trials: Mapping[str, tuple[Array, Array]]) -> tuple[dict[str, Array], dict[str, Any]]:
    """The four non-orthogonal joint axes from functional movements.

    Parameters
    ----------
    trials : mapping
        Movement name (``elbow_flexion``, ``elbow_pronation``, ``wrist_flexion``,
        ``wrist_deviation``) → ``(q_parent, q_child)``: the two segments' orientations
        (``q_X_BCS`` in any common frame X: optical ``q_GCS_BCS`` or IMU ``q_VCS_BCS``),
        shape (N, 4) each.

    Returns
    -------
    axes : dict of str to numpy.ndarray, shape (3,)
        Unit axes in BCS axes: the elbow and wrist flexion axes in the parent segment
        (upper arm, forearm), pronation and deviation in the child (forearm, hand),
        signed as ergocap's angles (:data:`NOMINAL_AXES`).
    quality : dict
        Per movement: planarity, frames, angle to the nominal axis (deg); per joint,
        the angle between its two axes.
    """
    fixed = {"elbow_flexion": "parent", "elbow_pronation": "child", "wrist_flexion": "parent", "wrist_deviation": "child"}
    missing = [k for k in fixed if k not in trials]
    if missing:
        raise CalibrationError(f"functional axes: movements {missing} are missing")
    axes, quality = {}, {}
    for name, where in fixed.items():
        qp, qc = trials[name]
        a, q = _axis_in_frames(qp, qc, where)
        nom = NOMINAL_AXES[name]
        a = a if a @ nom >= 0 else -a
        axes[name] = a / np.linalg.norm(a)
        q["from_nominal_deg"] = float(np.degrees(np.arccos(np.clip(axes[name] @ nom, -1, 1))))
        quality[name] = q
    for joint in ("elbow", "wrist"):
        a, b = (axes[f"{joint}_flexion"], axes[f"{joint}_pronation" if joint == "elbow" else "wrist_deviation"])
        quality[f"{joint}_axes_angle_deg"] = float(np.degrees(np.arccos(np.clip(abs(a @ b), 0, 1))))
    return axes, quality


@dataclass
class ReducedArmFit:
    """Result of fitting the reduced arm to markers.

    Attributes
    ----------
    q : numpy.ndarray, shape (N, 7)
        Joint angles (rad) in :data:`DOFS` order; NaN where the frame could not be fitted.
    residual_rms_m : numpy.ndarray, shape (N,)
        RMS marker distance of each frame after the fit.
    iterations : int
    at_bound : numpy.ndarray, shape (N, 7)
        Angles held on a range-of-motion bound.
    """

    q: Array
    residual_rms_m: Array
    iterations: int
    at_bound: NDArray[np.bool_]

    def angles(self, side: str = "right") -> dict[str, Array]:
        """``{"<side>_<joint>_<dof>": (N,)}`` radians, as ergocap's angle names."""
        return {f"{side}_{j}_{d}": self.q[:, k] for k, (j, d) in enumerate(DOFS)}


@dataclass
class ReducedArm:
    """A subject's reduced arm (the fitted artifact; :meth:`save`/:meth:`load` as versioned JSON).

    Attributes
    ----------
    axes : dict of str to numpy.ndarray, shape (3,)
        The functional axes (:func:`functional_axes`).
    segment_vectors_m : dict of str to numpy.ndarray, shape (3,)
        ``upper_arm``: shoulder centre → elbow centre, in the upper-arm BCS;
        ``forearm``: elbow → wrist centre, in the forearm BCS.
    markers : dict of str to (str, numpy.ndarray)
        Marker → (segment, position in that segment's BCS from its proximal joint centre).
    bounds_rad : numpy.ndarray, shape (7, 2)
    side : str
    source : dict
        Trials it came from, quality of the axes and of the static trial.
    offsets : dict of str to numpy.ndarray, shape (3, 3)
        ``C`` of the elbow and the wrist (identity: the child frame parallel to the
        parent's at zero angles).
    """

    axes: dict[str, Array]
    segment_vectors_m: dict[str, Array]
    markers: dict[str, tuple[str, Array]]
    bounds_rad: Array = field(default_factory=lambda: np.radians([DEFAULT_BOUNDS_DEG[f"{j}_{d}"] for j, d in DOFS]))
    side: str = "right"
    source: dict[str, Any] = field(default_factory=dict)
    offsets: dict[str, Array] = field(default_factory=lambda: {"elbow": np.eye(3), "wrist": np.eye(3)})

    # ------------------------------------------------------------------ geometry
    def joint_axes(self) -> list[Array]:
        """The 7 chain axes, each in the frame its rotation starts from (BCS axes at zero)."""
        a, C = self.axes, self.offsets
        return [*SHOULDER_AXES, a["elbow_flexion"], C["elbow"] @ a["elbow_pronation"], a["wrist_flexion"],
                C["wrist"] @ a["wrist_deviation"]]

    def forward(self, q: Array, R_thorax: Array, p_shoulder: Array,
                names: Sequence[str] | None = None) -> tuple[Array, list[Array], list[Array], list[Array]]:
        """Marker positions and, for the Jacobian, each dof's lab axis and centre.

        Parameters
        ----------
        q : numpy.ndarray, shape (N, 7)
        R_thorax : numpy.ndarray, shape (N, 3, 3)
            ``R_GCS_BCS`` of the thorax.
        p_shoulder : numpy.ndarray, shape (N, 3)
            Shoulder (glenohumeral) centre in the lab.
        names : sequence of str, optional
            Markers to place (default: all of :attr:`markers`).

        Returns
        -------
        markers : numpy.ndarray, shape (N, M, 3)
        segment_R : list of numpy.ndarray, shape (N, 3, 3)
            Upper arm, forearm, hand ``R_GCS_BCS``.
        omega : list of numpy.ndarray, shape (N, 3)
            Lab axis of each dof.
        centres : list of numpy.ndarray, shape (N, 3)
            Shoulder, elbow, wrist centres.
        """
        names = list(self.markers) if names is None else list(names)
        ax = self.joint_axes()
        R = np.asarray(R_thorax, float)
        omega: list[Array] = []
        seg_R: list[Array] = []
        for joint in ("shoulder", "elbow", "wrist"):
            for k in _JOINT_DOFS[joint]:
                omega.append(np.einsum("nij,j->ni", R, ax[k]))
                R = R @ _rot(ax[k], q[:, k])
            if joint in self.offsets:
                R = R @ self.offsets[joint]
            seg_R.append(R)
        p0 = np.asarray(p_shoulder, float)
        p1 = p0 + np.einsum("nij,j->ni", seg_R[0], self.segment_vectors_m["upper_arm"])
        p2 = p1 + np.einsum("nij,j->ni", seg_R[1], self.segment_vectors_m["forearm"])
        centres = [p0, p1, p2]
        out = np.empty((q.shape[0], len(names), 3))
        for i, n in enumerate(names):
            seg, c = self.markers[n]
            s = SEGMENTS.index(seg)
            out[:, i] = centres[s] + np.einsum("nij,j->ni", seg_R[s], c)
        return out, seg_R, omega, centres

    def jacobian(self, q: Array, R_thorax: Array, p_shoulder: Array,
                 names: Sequence[str] | None = None) -> tuple[Array, Array]:
        """Markers (N, M, 3) and their analytic Jacobian (N, M, 3, 7): ``∂m/∂q_k = ω_k × (m − p_k)``."""
        names = list(self.markers) if names is None else list(names)
        m, _, omega, centres = self.forward(q, R_thorax, p_shoulder, names)
        J = np.zeros(m.shape + (7,))
        seg = np.array([SEGMENTS.index(self.markers[n][0]) for n in names])
        centre_of = (0, 0, 0, 1, 1, 2, 2)
        for k in range(7):
            # a joint distal to the marker's segment does not move it
            on = seg >= centre_of[k]
            if on.any():
                Jk = J[..., k]  # a view: (N, M, 3)
                Jk[:, on] = np.cross(omega[k][:, None, :], m[:, on] - centres[centre_of[k]][:, None, :])
        return m, J

    # ------------------------------------------------------------------ fit
    def fit(self, markers: Mapping[str, Array], R_thorax: Array, p_shoulder: Array, q0: Array | None = None,
            iterations: int = 15, damping: float = 1e-6, min_markers: int = 5,
            sequential: bool = True) -> ReducedArmFit:
        """Joint angles per frame that best place the model's markers on the measured ones.

        Parameters
        ----------
        markers : mapping of str to numpy.ndarray, shape (N, 3)
            Measured markers (lab frame, metres; NaN where missing), at least those of
            :attr:`markers` that are to be fitted.
        R_thorax, p_shoulder : numpy.ndarray
            The root each frame (:meth:`forward`).
        q0 : numpy.ndarray, shape (N, 7), optional
            Starting angles (e.g. the ISB angles); default zeros. Moved inside the bounds.
        iterations : int
        damping : float
            Levenberg-Marquardt term relative to the mean diagonal of JᵀJ.
        min_markers : int
            Frames with fewer visible markers are not fitted (NaN).
        sequential : bool
            After the all-frames pass from ``q0``, re-fit the frames whose residual
            stands out (over 3 × the median and 10 mm) one by one from the previous
            frame's solution, keeping the better of the two: the fit then follows one
            branch through poses where the starting decomposition is ambiguous (the
            shoulder's ZXY angles near 90° of abduction).

        Returns
        -------
        ReducedArmFit
        """
        names = [n for n in self.markers if n in markers]
        if len(names) < min_markers:
            raise InputError(f"reduced arm: {len(names)} of its markers in the data ({names}); need {min_markers}")
        Y = np.stack([np.asarray(markers[n], float) for n in names], axis=1)  # (N, M, 3)
        N = Y.shape[0]
        vis = np.isfinite(Y).all(axis=2)
        ok = (vis.sum(axis=1) >= min_markers) & np.isfinite(R_thorax).all(axis=(1, 2)) & np.isfinite(p_shoulder).all(axis=1)
        lo, hi = self.bounds_rad[:, 0], self.bounds_rad[:, 1]
        span = hi - lo
        q = np.zeros((N, 7)) if q0 is None else np.array(q0, float)
        q = np.where(np.isfinite(q), q, 0.0)
        q = np.clip(q, lo + 1e-3 * span, hi - 1e-3 * span)  # a start on a bound stalls a bounded solver
        out = np.full((N, 7), np.nan)
        rms = np.full(N, np.nan)
        if not ok.any():
            return ReducedArmFit(out, rms, 0, np.zeros((N, 7), bool))
        Ys, Rs, ps, w = np.nan_to_num(Y[ok]), R_thorax[ok], p_shoulder[ok], vis[ok].astype(float)
        qs = self._lm(q[ok], Ys, Rs, ps, w, names, lo, hi, iterations, damping)
        if sequential:
            qs = self._continue(qs, Ys, Rs, ps, w, names, lo, hi, iterations, damping, np.flatnonzero(ok))
        m = self.forward(qs, Rs, ps, names)[0]
        d2 = np.sum((Ys - m) ** 2, axis=2) * w
        out[ok] = qs
        rms[ok] = np.sqrt(d2.sum(axis=1) / np.maximum(w.sum(axis=1), 1))
        at = np.zeros((N, 7), bool)
        at[ok] = (np.abs(qs - lo) < 1e-9) | (np.abs(qs - hi) < 1e-9)
        return ReducedArmFit(out, rms, iterations, at)

    def _continue(self, qs: Array, Ys: Array, Rs: Array, ps: Array, w: Array, names: list[str], lo: Array,
                  hi: Array, iterations: int, damping: float, frame: NDArray[np.int64]) -> Array:
        """Re-fit outlying frames in time order from their predecessor's solution."""
        def rms(q: Array, sl: slice) -> Array:
            m = self.forward(q, Rs[sl], ps[sl], names)[0]
            return np.sqrt(np.sum(((Ys[sl] - m) * w[sl][..., None]) ** 2, axis=(1, 2)) / np.maximum(w[sl].sum(axis=1), 1))

        r = rms(qs, slice(None))
        bad = (r > 3 * np.median(r)) & (r > 0.01)
        qs = qs.copy()
        for i in np.flatnonzero(bad):
            if i == 0 or frame[i] - frame[i - 1] > 1:
                continue
            sl = slice(i, i + 1)
            qn = self._lm(qs[i - 1:i].copy(), Ys[sl], Rs[sl], ps[sl], w[sl], names, lo, hi, iterations, damping)
            if rms(qn, sl)[0] < r[i]:
                qs[i] = qn[0]
        return qs

    def _lm(self, qs: Array, Ys: Array, Rs: Array, ps: Array, w: Array, names: list[str], lo: Array, hi: Array,
            iterations: int, damping: float) -> Array:
        """Projected Levenberg-Marquardt on a batch of frames (every frame its own 7 × 7 system).

        A step is kept only where it lowers that frame's cost; the damping of each frame
        then falls (÷3), otherwise it rises (×5) and the frame stays where it was.
        """
        def cost(q: Array) -> Array:
            m = self.forward(q, Rs, ps, names)[0]
            return np.sum(((Ys - m) * w[..., None]) ** 2, axis=(1, 2))

        mu = np.full(qs.shape[0], damping)
        c = cost(qs)
        eye = np.eye(7)
        for _ in range(iterations):
            m, J = self.jacobian(qs, Rs, ps, names)
            r = ((Ys - m) * w[..., None]).reshape(qs.shape[0], -1)
            Jw = (J * w[..., None, None]).reshape(qs.shape[0], -1, 7)
            H = np.einsum("nik,nil->nkl", Jw, Jw)
            scale = np.einsum("nkk->n", H) / 7 + 1e-12
            g = np.einsum("nik,ni->nk", Jw, r)
            dq = np.linalg.solve(H + (mu * scale)[:, None, None] * eye, g[..., None])[..., 0]
            qt = np.clip(qs + dq, lo, hi)
            ct = cost(qt)
            better = ct < c
            qs = np.where(better[:, None], qt, qs)
            c = np.where(better, ct, c)
            mu = np.where(better, mu / 3, mu * 5)
            if np.max(np.abs(dq[better]), initial=0.0) < 1e-9 and better.all():
                break
        return qs

    # ------------------------------------------------------------------ artifact
    def to_dict(self) -> dict[str, Any]:
        """Versioned JSON-ready form (units: metres, radians; axes unit vectors in BCS axes)."""
        return {"format": FORMAT, "version": VERSION, "side": self.side,
                "units": {"lengths": "m", "angles": "rad", "axes": "unit vectors, ergocap BCS axes"},
                "dofs": [f"{j}_{d}" for j, d in DOFS],
                "axes": {k: v.tolist() for k, v in self.axes.items()},
                "segment_vectors_m": {k: v.tolist() for k, v in self.segment_vectors_m.items()},
                "markers": {k: {"segment": s, "position_m": c.tolist()} for k, (s, c) in self.markers.items()},
                "bounds_rad": self.bounds_rad.tolist(), "offsets": {k: v.tolist() for k, v in self.offsets.items()},
                "source": self.source}

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_dict` as indented JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "ReducedArm":
        """Read an artifact written by :meth:`save`."""
        from ..io.files import read_json_file

        d = read_json_file(path, "reduced arm file")
        if d.get("format") != FORMAT or d.get("version") != VERSION:
            raise InputError(f"{path}: format {d.get('format')!r} version {d.get('version')!r}; expected {FORMAT!r} "
                             f"version {VERSION}")
        try:
            return cls({k: np.array(v, float) for k, v in d["axes"].items()},
                       {k: np.array(v, float) for k, v in d["segment_vectors_m"].items()},
                       {k: (v["segment"], np.array(v["position_m"], float)) for k, v in d["markers"].items()},
                       np.array(d["bounds_rad"], float), d.get("side", "right"), dict(d.get("source", {})),
                       {k: np.array(v, float) for k, v in d.get("offsets", {"elbow": np.eye(3).tolist(),
                                                                          "wrist": np.eye(3).tolist()}).items()})
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"{path}: malformed reduced arm ({e!r})") from None


def build_reduced_arm(static_markers: Mapping[str, Array], static_R: Mapping[str, Array], p_shoulder: Array,
                      p_elbow: Array, p_wrist: Array, axes: Mapping[str, Array],
                      marker_segments: Mapping[str, str], source: dict[str, Any] | None = None) -> ReducedArm:
    """The subject's reduced arm from a static trial and the functional axes.

    Parameters
    ----------
    static_markers : mapping of str to numpy.ndarray, shape (N, 3)
        Markers during the static trial (lab frame).
    static_R : mapping of str to numpy.ndarray, shape (N, 3, 3)
        ``R_GCS_BCS`` of ``upper_arm``, ``forearm``, ``hand`` during the static trial.
    p_shoulder, p_elbow, p_wrist : numpy.ndarray, shape (N, 3)
        Joint centres during the static trial.
    axes : mapping
        From :func:`functional_axes`.
    marker_segments : mapping of str to str
        Marker → segment (``upper_arm``, ``forearm`` or ``hand``) it is fitted on.
    source : dict, optional

    Returns
    -------
    ReducedArm
        Segment vectors and marker positions averaged over the static trial.
    """
    def mean_local(R: Array, p: Array, x: Array) -> Array:
        v = np.einsum("nji,nj->ni", R, x - p)
        v = v[np.isfinite(v).all(axis=1)]
        if v.shape[0] == 0:
            raise CalibrationError("reduced arm: a marker or joint centre is missing through the whole static trial")
        return v.mean(axis=0)

    centres = {"upper_arm": p_shoulder, "forearm": p_elbow, "hand": p_wrist}
    seg_vec = {"upper_arm": mean_local(static_R["upper_arm"], p_shoulder, p_elbow),
               "forearm": mean_local(static_R["forearm"], p_elbow, p_wrist)}
    mk = {n: (s, mean_local(static_R[s], centres[s], static_markers[n])) for n, s in marker_segments.items()}
    ax = {k: np.asarray(v, float) for k, v in axes.items() if k in NOMINAL_AXES}
    offsets, src = {}, dict(source or {})
    for joint, parent, child, second in (("elbow", "upper_arm", "forearm", "elbow_pronation"),
                                         ("wrist", "forearm", "hand", "wrist_deviation")):
        R_rel = _mean_rotation(np.einsum("nji,njk->nik", static_R[parent], static_R[child]))
        offsets[joint], q_static, left = _two_hinge_offset(ax[f"{joint}_flexion"], ax[second], R_rel)
        src[f"static_{joint}"] = {"angles_deg": np.degrees(q_static).tolist(), "offset_deg": float(np.degrees(left))}
    return ReducedArm(ax, seg_vec, mk, source=src, offsets=offsets)


def _mean_rotation(R: Array) -> Array:
    """Chordal mean of rotation matrices (N, 3, 3), NaN frames ignored."""
    R = R[np.isfinite(R).all(axis=(1, 2))]
    if R.shape[0] == 0:
        raise CalibrationError("reduced arm: no static frame with both segments")
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def _rotvec(R: Array) -> Array:
    return as_rotvec(from_matrix(R))


def _two_hinge_offset(a1: Array, a2_child: Array, R_rel: Array, iterations: int = 30) -> tuple[Array, Array, float]:
    """Angles of two hinges that come closest to a relative rotation, and the rest ``C``.

    With ``C`` fixed, ``Rot(a1, q1) Rot(C a2, q2) C = R_rel``; ``C`` itself depends on the
    chosen angles, which are those of the plain chain ``Rot(a1, q1) Rot(a2, q2)`` closest to
    ``R_rel`` (Gauss-Newton on the rotation error). Returns ``(C, q, angle of C)``.
    """
    q = np.zeros(2)
    for _ in range(iterations):
        R1, R2 = _rot(a1, q[:1])[0], _rot(a2_child, q[1:])[0]
        e = _rotvec((R1 @ R2).T @ R_rel)  # rotation still to make, in the child frame
        B = np.stack([R2.T @ a1, a2_child], axis=1)
        q = q + np.linalg.lstsq(B, e, rcond=None)[0]
    R1, R2 = _rot(a1, q[:1])[0], _rot(a2_child, q[1:])[0]
    C = (R1 @ R2).T @ R_rel
    # Rot(a1,q1) Rot(C a2, q2) C = Rot(a1,q1) C Rot(a2, q2) ... equals R_rel only if C commutes; solve exactly:
    # find C' with Rot(a1,q1) Rot(C' a2, q2) C' = R_rel by fixed-point iteration (converges: C is small).
    Cp = C
    for _ in range(50):
        Cn = (R1 @ _rot(Cp @ a2_child, q[1:])[0]).T @ R_rel
        if np.max(np.abs(Cn - Cp)) < 1e-14:
            break
        Cp = Cn
    return Cp, q, float(np.linalg.norm(_rotvec(Cp[None])[0]))


#: Joint-moment columns of the loads stage the subject's axes re-project, and the segments around each joint.
