"""Kinematic constraints of 1- and 2-DoF joints as heading evidence (Laidig et al. 2017, 2019).

A hinge (knee) keeps its axis fixed in both segments: the axis seen by the proximal
sensor, ``a = R_p j_p``, and by the distal one, ``b = R_c j_c``, is one line, so in one
earth frame their headings agree and the heading offset ``Δ`` between the two fusion
frames is the heading difference of ``a`` and ``b`` (Laidig 2017's "1d_corr"
constraint). A 2-DoF joint (elbow: flexion axis fixed in the upper arm, pronation axis
fixed in the forearm; wrist: flexion in the forearm, deviation in the hand) keeps its two
axes perpendicular: ``a · Rz(Δ) b = 0`` (Laidig 2019's Euler constraint). Either is
evidence only while it is excited: a hinge axis near vertical has no heading, and a
2-DoF joint held still or moved about one axis leaves ``Δ`` free. The rating (RMS of the
product of the horizontal parts of ``a`` and ``b``, as ``qmt.headingCorrection``) and the
curvature of the cost decide whether the estimate is used.

The axes come from a body calibration (:func:`joint_constraints`). Both costs depend on
``Δ`` through a few sums over the samples (:func:`_stats`), so the evidence accumulates
exactly, every epoch, at 10 Hz, with the stage's memory ``tau_s`` (infinite: one constant
offset per recording, like the magnetometer's); the estimate is fused with the
magnetometer's per-sensor offsets by weighted least squares over the kinematic tree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import SEGMENTS
from ..errors import InputError
from ..rotations import as_matrix, rotate

__all__ = ["JointAxes", "JointConstraints", "joint_constraints", "axes_to_list", "axes_from_list", "hinge_offset",
           "perpendicular_offset", "CONSTRAINED_JOINTS"]

Array = NDArray[np.float64]

#: Joints of fewer than three DoF: (kind, BCS axis fixed in the proximal segment, BCS axis
#: fixed in the distal one). BCS axes: 0 x anterior, 1 y left, 2 z up (neutral pose).
CONSTRAINED_JOINTS: dict[str, tuple[str, int, int]] = {
    "knee": ("hinge", 1, 1),
    "elbow": ("2dof", 1, 2),   # flexion about the humerus's medio-lateral axis, pronation about the forearm's long axis
    "wrist": ("2dof", 0, 1),   # flexion about the forearm's antero-posterior axis (thumb side), deviation about the hand's y
    "ankle": ("2dof", 1, 0),   # dorsiflexion about the shank's y, inversion about the foot's long axis
}

_SAMPLE_HZ = 10.0  # constraint buffers keep every k-th sample (k from the rate): enough for slow limb motion


@dataclass(frozen=True)
class JointAxes:
    """One constrained joint: segments and the axes in each sensor's case frame (TRF)."""

    joint: str
    parent: str
    child: str
    kind: str
    axis_parent: Array
    axis_child: Array


def joint_constraints(calibration: Any, segments: Sequence[str]) -> list[JointAxes]:
    """The constrained joints of a suit, with axes from a body calibration's ``q_TRF_BCS``."""
    present = set(segments)
    out = []
    for seg in segments:
        d = SEGMENTS[seg]
        p = d.parent
        if p is None or p not in present or seg not in calibration.segments or p not in calibration.segments:
            continue
        joint = next((j for j, (k, _, _) in CONSTRAINED_JOINTS.items() if _joint_name(seg) == j), None)
        if joint is None:
            continue
        kind, ap, ac = CONSTRAINED_JOINTS[joint]
        jp = as_matrix(calibration.segments[p].q_TRF_BCS)[:, ap]
        jc = as_matrix(calibration.segments[seg].q_TRF_BCS)[:, ac]
        out.append(JointAxes(joint, p, seg, kind, jp, jc))
    return out


def axes_to_list(axes: Sequence[JointAxes]) -> list[dict[str, Any]]:
    """JSON form of a calibration's joint axes (stored with its heading method, so that every
    later take of the session is corrected with the same constraints, live and batch)."""
    return [{"joint": a.joint, "parent": a.parent, "child": a.child, "kind": a.kind,
             "axis_parent": [float(v) for v in a.axis_parent], "axis_child": [float(v) for v in a.axis_child]}
            for a in axes]


def axes_from_list(items: Any, where: str = "heading method parameters") -> list[JointAxes]:
    """Parse :func:`axes_to_list`'s form; a malformed entry is an :class:`~ergocap.errors.InputError`
    naming its index and field."""
    if not isinstance(items, list):
        raise InputError(f"{where}: field 'joint_axes' must be a list, got {type(items).__name__}")
    out = []
    for i, d in enumerate(items):
        f = f"{where}: joint_axes[{i}]"
        if not isinstance(d, dict):
            raise InputError(f"{f} must be an object")
        for k in ("joint", "parent", "child", "kind"):
            if not isinstance(d.get(k), str):
                raise InputError(f"{f}: field {k!r} must be a string")
        if d["joint"] not in CONSTRAINED_JOINTS or d["kind"] != CONSTRAINED_JOINTS[d["joint"]][0]:
            raise InputError(f"{f}: joint {d['joint']!r} of kind {d['kind']!r} is not one of "
                             f"{ {j: k for j, (k, _, _) in CONSTRAINED_JOINTS.items()} }")
        ax = []
        for k in ("axis_parent", "axis_child"):
            v = d.get(k)
            if (not isinstance(v, list) or len(v) != 3
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
                raise InputError(f"{f}: field {k!r} must be 3 numbers")
            a = np.asarray(v, dtype=float)
            n = float(np.linalg.norm(a))
            if not np.isfinite(n) or abs(n - 1.0) > 1e-6:
                raise InputError(f"{f}: field {k!r} must be a unit vector, its norm is {n:g}")
            ax.append(a)
        out.append(JointAxes(d["joint"], d["parent"], d["child"], d["kind"], ax[0], ax[1]))
    return out


def _joint_name(child: str) -> str | None:
    kind = SEGMENTS[child].kind
    return {"shank": "knee", "forearm": "elbow", "hand": "wrist", "foot": "ankle"}.get(kind)


def _stats(a: Array, b: Array) -> Array:
    """Sufficient statistics of one joint's constraint over a set of samples.

    With ``A = a_x b_x + a_y b_y``, ``B = a_y b_x − a_x b_y``, ``C = a_z b_z`` and
    ``w = |a_h| |b_h|``: ``a · Rz(Δ) b = A cos Δ + B sin Δ + C`` and the horizontal parts
    satisfy ``a_h · Rz(Δ) b_h = A cos Δ + B sin Δ``. Both costs below are functions of
    ``Δ`` through these sums only, so evidence accumulates exactly, block by block.

    Returns ``[n, Σw², Σ(|a_h|²+|b_h|²), ΣA, ΣB, ΣA², ΣB², ΣC², ΣAB, ΣAC, ΣBC]``.
    """
    A = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]
    B = a[:, 1] * b[:, 0] - a[:, 0] * b[:, 1]
    C = a[:, 2] * b[:, 2]
    ha = a[:, 0] ** 2 + a[:, 1] ** 2
    hb = b[:, 0] ** 2 + b[:, 1] ** 2
    return np.array([len(a), np.sum(ha * hb), np.sum(ha + hb), A.sum(), B.sum(), A @ A, B @ B, C @ C, A @ B, A @ C, B @ C])


def hinge_offset(st: Array) -> tuple[float, float, float]:
    """Heading offset ``Δ`` turning the child's hinge axis onto the parent's, from :func:`_stats`.

    Minimises ``Σ |a_h − Rz(Δ) b_h|²`` (Laidig 2017's heading-difference constraint,
    weighted by the horizontal lengths): ``Δ = atan2(ΣB, ΣA)``. Returns ``(Δ, rating,
    sd)``, ``sd`` from the residual and the curvature ``2 |(ΣA, ΣB)|``, per sample.
    """
    n = st[0]
    if n < 3:
        return 0.0, 0.0, math.inf
    rating = math.sqrt(st[1] / n)
    R = math.hypot(st[3], st[4])
    if R <= 0:
        return 0.0, rating, math.inf
    delta = math.atan2(st[4], st[3])
    cost = max(st[2] - 2 * R, 0.0)  # Σ |a_h − Rz(Δ) b_h|² at the minimum
    var = cost / (2 * max(n - 1, 1))  # per component
    return delta, rating, math.sqrt(max(var, 1e-8) / R)


#: The 1° grid of :func:`perpendicular_offset`'s first search, with its cosines and sines.
_GRID = np.radians(np.arange(360.0))
_GRID_COS, _GRID_SIN = np.cos(_GRID), np.sin(_GRID)


def perpendicular_offset(st: Array, near: float) -> tuple[float, float, float]:
    """Heading offset ``Δ`` that makes ``a · Rz(Δ) b = 0`` (2-DoF joint), from :func:`_stats`.

    The least-squares cost ``Σ (A cos Δ + B sin Δ + C)²`` is evaluated on a 1° grid and
    refined by Newton steps at the local minimum nearest to ``near`` (a 2-DoF cost has
    two minima; the magnetometer says which one is meant). Returns ``(Δ, rating, sd)``:
    ``sd`` is the Gauss-Newton standard deviation (inf when the cost is flat: the
    constraint is not excited).
    """
    n, w2, _, _, _, AA, BB, CC, AB, AC, BC = (float(v) for v in st)
    if n < 3:
        return near, 0.0, math.inf
    rating = math.sqrt(w2 / n)

    def terms(c, s):
        f = c * c * AA + s * s * BB + CC + 2 * c * s * AB + 2 * c * AC + 2 * s * BC
        # Σ r dr and Σ dr² with r = A c + B s + C, dr = −A s + B c.
        g = -c * s * AA + s * c * BB + (c * c - s * s) * AB - s * AC + c * BC
        h = s * s * AA + c * c * BB - 2 * s * c * AB
        return f, g, h

    def parts(x: float) -> tuple[float, float, float]:  # one angle: plain floats (the Newton steps)
        return terms(math.cos(x), math.sin(x))

    f, _, _ = terms(_GRID_COS, _GRID_SIN)
    fp = np.concatenate([f[-1:], f, f[:1]])  # the grid is periodic: each point's two neighbours
    is_min = (f <= fp[:-2]) & (f <= fp[2:])
    cands = _GRID[is_min]
    if cands.size == 0:
        return near, rating, math.inf
    x = float(cands[np.argmin(np.abs(np.angle(np.exp(1j * (cands - near)))))])
    for _ in range(5):
        _, g, h = parts(x)
        if h <= 0:
            break
        x -= float(g) / float(h)
    fx, _, hx = parts(x)
    if hx <= 0:
        return float(math.remainder(x, 2 * math.pi)), rating, math.inf
    var = max(float(fx), 0.0) / max(n - 1, 1)
    return float(math.remainder(x, 2 * math.pi)), rating, math.sqrt(max(var, 1e-8) / float(hx))


@dataclass
class _Joint:
    axes: JointAxes
    ip: int
    ic: int
    stats: Array = field(default_factory=lambda: np.zeros(11))
    delta: float = 0.0
    rating: float = 0.0
    sd: float = math.inf
    used: bool = False
    n_used: int = 0
    n_epochs: int = 0


class JointConstraints:
    """Constraint evidence inside a :class:`~ergocap.heading.estimator.HeadingEstimator`.

    Build with :func:`joint_constraints` output (``JointConstraints(axes)``); the
    estimator calls :meth:`for_recording` to bind it to a recording's columns.
    """

    def __init__(self, axes: Sequence[JointAxes]) -> None:
        self.axes = list(axes)
        self.joints: list[_Joint] = []
        self.step = 1
        self.n_pushed = 0
        self.min_rating = 0.3
        self.weight = 1.0
        self.tau_n = math.inf
        self._pending: list[list[Array]] = []

    def for_recording(self, segments: Sequence[str | None], rate_hz: float, config: Any) -> "JointConstraints":
        """A fresh copy bound to a column order, rate and configuration."""
        out = JointConstraints(self.axes)
        segs = list(segments)
        out.joints = [_Joint(ax, segs.index(ax.parent), segs.index(ax.child)) for ax in self.axes
                      if ax.parent in segs and ax.child in segs]
        out.step = max(1, int(round(rate_hz / _SAMPLE_HZ)))
        out.tau_n = config.tau_s * rate_hz / out.step  # memory in kept samples (inf: constant offset)
        out.min_rating = config.constraint_min_rating
        out.weight = config.constraint_weight
        out._pending = [[] for _ in out.joints]
        return out

    def push(self, q: Array) -> None:
        """Keep every ``step``-th sample (by absolute index) of the parent and child axes in the ECS."""
        n = len(q)
        first = (-self.n_pushed) % self.step
        idx = np.arange(first, n, self.step)
        self.n_pushed += n
        if idx.size == 0:
            return
        for k, jt in enumerate(self.joints):
            qp, qc = q[idx, jt.ip], q[idx, jt.ic]
            ok = np.all(np.isfinite(qp), axis=-1) & np.all(np.isfinite(qc), axis=-1)
            a = rotate(qp[ok], np.broadcast_to(jt.axes.axis_parent, (int(ok.sum()), 3)))
            b = rotate(qc[ok], np.broadcast_to(jt.axes.axis_child, (int(ok.sum()), 3)))
            self._pending[k].append(np.concatenate([a, b], axis=1))

    def contributes(self, j: int) -> bool:
        return any(jt.used and jt.ic == j for jt in self.joints)

    def epoch(self, est: Any, t_now: float) -> None:
        """Add the epoch to each joint's evidence, estimate its offset, fuse with the magnetometer (tree LS)."""
        for k, jt in enumerate(self.joints):
            ab = np.concatenate(self._pending[k]) if self._pending[k] else np.zeros((0, 6))
            self._pending[k] = []
            if not math.isinf(self.tau_n):
                jt.stats *= math.exp(-len(ab) / self.tau_n) if len(ab) else 1.0
            if len(ab):
                jt.stats = jt.stats + _stats(ab[:, :3], ab[:, 3:])
            jt.used = False
            jt.n_epochs += 1
            sp, sc = est.sensors[jt.ip], est.sensors[jt.ic]
            near = (sc.delta if (sc.trusted or sc.ever_trusted) else 0.0) - (sp.delta if (sp.trusted or sp.ever_trusted) else 0.0)
            if jt.axes.kind == "hinge":
                d, rating, sd = hinge_offset(jt.stats)
            else:
                d, rating, sd = perpendicular_offset(jt.stats, near)
            # Samples 0.1 s apart are not independent: count about one per second.
            jt.delta, jt.rating, jt.sd = d, rating, max(sd * math.sqrt(_SAMPLE_HZ), math.radians(0.5))
        self._fuse(est)

    def _fuse(self, est: Any) -> None:
        """Weighted least squares of the sensors' offsets from magnetometer and constraint evidence.

        Fixed: the reference (offset 0) and, with ``unresolved = "raw"``, every sensor
        without magnetometer evidence that is not the distal end of a usable constraint
        (its own frame is taken as the common one). Soft: magnetometer offsets, weight
        ``1/sd²``. Constraints tie child minus parent to their estimate. Residuals are
        wrapped around the current values, so the solve is one Gauss-Newton step.
        """
        S, ref = est.S, est.ref
        raw = est.config.unresolved == "raw"
        usable = [jt for jt in self.joints
                  if jt.rating >= self.min_rating and math.isfinite(jt.sd) and self.weight > 0]
        children = {jt.ic for jt in usable}
        x = {j: (est.sensors[j].delta if (est.sensors[j].trusted or est.sensors[j].ever_trusted) else 0.0) for j in range(S)}
        x[ref] = 0.0
        fixed = {ref} | ({j for j in range(S) if raw and not est.sensors[j].trusted and j not in children})
        soft = {j for j in range(S) if j not in fixed and est.sensors[j].trusted and math.isfinite(est.sensors[j].delta_sd)}
        # Sensors reachable from fixed or soft ones through usable constraints are solvable.
        solvable = set(soft)
        grow = True
        while grow:
            grow = False
            for jt in usable:
                for u, v in ((jt.ip, jt.ic), (jt.ic, jt.ip)):
                    if (u in fixed or u in solvable) and v not in fixed and v not in solvable:
                        solvable.add(v)
                        grow = True
        var = sorted(solvable)
        if not var:
            return
        pos = {j: i for i, j in enumerate(var)}
        H = np.zeros((len(var), len(var)))
        r = np.zeros(len(var))
        for j in soft:
            H[pos[j], pos[j]] += 1.0 / max(est.sensors[j].delta_sd, math.radians(0.5)) ** 2  # residual 0 at x
        if raw:
            # A sensor left in its own frame is believed near the common one: a soft prior at 0.
            w0 = 1.0 / math.radians(est.config.raw_prior_sd_deg) ** 2
            for j in var:
                if j not in soft:
                    H[pos[j], pos[j]] += w0
                    r[pos[j]] += w0 * math.remainder(0.0 - x[j], 2 * math.pi)
        used = []
        for jt in usable:
            if not ((jt.ic in pos or jt.ic in fixed) and (jt.ip in pos or jt.ip in fixed)):
                continue
            if jt.ic in fixed and jt.ip in fixed:
                continue
            used.append(jt)
            wgt = self.weight / jt.sd ** 2
            res = math.remainder(jt.delta - (x[jt.ic] - x[jt.ip]), 2 * math.pi)
            for jj, a in ((jt.ic, 1.0), (jt.ip, -1.0)):
                if jj not in pos:
                    continue
                r[pos[jj]] += wgt * a * res
                for kk, b in ((jt.ic, 1.0), (jt.ip, -1.0)):
                    if kk in pos:
                        H[pos[jj], pos[kk]] += wgt * a * b
        try:
            dx = np.linalg.solve(H + 1e-12 * np.eye(len(var)), r)
        except np.linalg.LinAlgError:
            return
        for j in var:
            s = est.sensors[j]
            s.delta = math.remainder(x[j] + dx[pos[j]], 2 * math.pi)
            if not s.trusted:
                s.trusted = s.ever_trusted = True
                s.reason = ""
        for jt in used:
            jt.used = True
            jt.n_used += 1

    def summary(self) -> dict[str, Any]:
        return {jt.axes.joint + f" ({jt.axes.parent}->{jt.axes.child})": {
            "kind": jt.axes.kind, "last_offset_deg": math.degrees(jt.delta), "last_rating": jt.rating,
            "last_sd_deg": math.degrees(jt.sd) if math.isfinite(jt.sd) else None,
            "used_fraction": jt.n_used / jt.n_epochs if jt.n_epochs else 0.0} for jt in self.joints}
