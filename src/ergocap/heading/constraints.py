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
curvature of the cost decide whether a window's estimate is used.

The axes come from a body calibration (:func:`joint_constraints`); the estimate is made
every epoch over the last ``constraint_window_s`` seconds, at 10 Hz, and fused with the
magnetometer's per-sensor offsets by weighted least squares over the kinematic tree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import SEGMENTS
from ..rotations import as_matrix, rotate

__all__ = ["JointAxes", "JointConstraints", "joint_constraints", "hinge_offset", "perpendicular_offset", "CONSTRAINED_JOINTS"]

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


def _joint_name(child: str) -> str | None:
    kind = SEGMENTS[child].kind
    return {"shank": "knee", "forearm": "elbow", "hand": "wrist", "foot": "ankle"}.get(kind)


def hinge_offset(a: Array, b: Array) -> tuple[float, float, float]:
    """Heading offset that turns ``b`` (child frame) onto ``a`` (parent frame) about z.

    Returns ``(Δ, rating, residual_sd)``: the weighted circular mean of the heading
    differences (weight ``|a_h| |b_h|``), the RMS weight, and the weighted SD of the
    residual heading differences (radians).
    """
    w = np.hypot(a[:, 0], a[:, 1]) * np.hypot(b[:, 0], b[:, 1])
    if not np.any(w > 0):
        return 0.0, 0.0, math.inf
    d = np.arctan2(a[:, 1], a[:, 0]) - np.arctan2(b[:, 1], b[:, 0])
    z = np.sum(w * np.exp(1j * d))
    delta = float(np.angle(z))
    r = np.angle(np.exp(1j * (d - delta)))
    sd = float(np.sqrt(np.sum(w * w * r * r) / np.sum(w * w)))
    return delta, float(np.sqrt(np.mean(w * w))), sd


def perpendicular_offset(a: Array, b: Array, near: float) -> tuple[float, float, float]:
    """Heading offset ``Δ`` that makes ``a · Rz(Δ) b = 0`` over a window (2-DoF joint).

    ``a·Rz(Δ)b = A cos Δ + B sin Δ + C`` per sample; the weighted least-squares cost is
    evaluated on a 1° grid and refined by Newton steps at the local minimum nearest to
    ``near`` (a 2-DoF cost has two minima, the magnetometer says which one is meant).

    Returns ``(Δ, rating, sd)``: ``sd`` is the curvature-based standard deviation of
    ``Δ`` (inf when the cost is flat: the constraint is not excited).
    """
    w = np.hypot(a[:, 0], a[:, 1]) * np.hypot(b[:, 0], b[:, 1])
    rating = float(np.sqrt(np.mean(w * w))) if len(w) else 0.0
    A = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]
    B = a[:, 1] * b[:, 0] - a[:, 0] * b[:, 1]
    C = a[:, 2] * b[:, 2]
    grid = np.radians(np.arange(360.0))
    e = A[None] * np.cos(grid)[:, None] + B[None] * np.sin(grid)[:, None] + C[None]
    cost = np.sum(e * e, axis=1)
    is_min = (cost <= np.roll(cost, 1)) & (cost <= np.roll(cost, -1))
    cands = grid[is_min]
    if cands.size == 0:
        return near, rating, math.inf
    x = float(cands[np.argmin(np.abs(np.angle(np.exp(1j * (cands - near)))))])
    for _ in range(5):
        c, s = math.cos(x), math.sin(x)
        r = A * c + B * s + C
        dr = -A * s + B * c
        ddr = -A * c - B * s
        g = float(np.sum(r * dr))
        h = float(np.sum(dr * dr + r * ddr))
        if h <= 0:
            break
        x -= g / h
    c, s = math.cos(x), math.sin(x)
    r = A * c + B * s + C
    dr = -A * s + B * c
    info = float(np.sum(dr * dr))  # Gauss-Newton curvature of ½Σr²
    n = len(r)
    if info <= 0 or n < 3:
        return float(math.remainder(x, 2 * math.pi)), rating, math.inf
    res_var = float(np.sum(r * r)) / max(n - 1, 1)
    sd = math.sqrt(max(res_var, 1e-6) / info)
    return float(math.remainder(x, 2 * math.pi)), rating, sd


@dataclass
class _Joint:
    axes: JointAxes
    ip: int
    ic: int
    buf_a: list[Array] = field(default_factory=list)
    buf_b: list[Array] = field(default_factory=list)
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
        self.window_n = 0
        self.n_pushed = 0
        self.min_rating = 0.3
        self.weight = 1.0

    def for_recording(self, segments: Sequence[str | None], rate_hz: float, config: Any) -> "JointConstraints":
        """A fresh copy bound to a column order, rate and configuration."""
        out = JointConstraints(self.axes)
        segs = list(segments)
        out.joints = [_Joint(ax, segs.index(ax.parent), segs.index(ax.child)) for ax in self.axes
                      if ax.parent in segs and ax.child in segs]
        out.step = max(1, int(round(rate_hz / _SAMPLE_HZ)))
        out.window_n = max(3, int(round(config.constraint_window_s * rate_hz / out.step)))
        out.min_rating = config.constraint_min_rating
        out.weight = config.constraint_weight
        return out

    def push(self, q: Array) -> None:
        """Keep every ``step``-th sample (by absolute index) of the parent and child axes in the ECS."""
        n = len(q)
        first = (-self.n_pushed) % self.step
        idx = np.arange(first, n, self.step)
        self.n_pushed += n
        if idx.size == 0:
            return
        for jt in self.joints:
            qp, qc = q[idx, jt.ip], q[idx, jt.ic]
            ok = np.all(np.isfinite(qp), axis=-1) & np.all(np.isfinite(qc), axis=-1)
            jt.buf_a.append(rotate(qp[ok], np.broadcast_to(jt.axes.axis_parent, (int(ok.sum()), 3))))
            jt.buf_b.append(rotate(qc[ok], np.broadcast_to(jt.axes.axis_child, (int(ok.sum()), 3))))

    def contributes(self, j: int) -> bool:
        return any(jt.used and jt.ic == j for jt in self.joints)

    def epoch(self, est: Any, t_now: float) -> None:
        """Estimate each joint's offset over its window and fuse with the magnetometer (tree LS)."""
        for jt in self.joints:
            a = np.concatenate(jt.buf_a) if jt.buf_a else np.zeros((0, 3))
            b = np.concatenate(jt.buf_b) if jt.buf_b else np.zeros((0, 3))
            if len(a) > self.window_n:
                a, b = a[-self.window_n:], b[-self.window_n:]
            jt.buf_a, jt.buf_b = [a], [b]
            jt.used = False
            jt.n_epochs += 1
            if len(a) < 3:
                continue
            sp, sc = est.sensors[jt.ip], est.sensors[jt.ic]
            near = (sc.delta if (sc.trusted or sc.ever_trusted) else 0.0) - (sp.delta if (sp.trusted or sp.ever_trusted) else 0.0)
            if jt.axes.kind == "hinge":
                d, rating, sd = hinge_offset(a, b)
                sd = sd / math.sqrt(max(len(a) / _SAMPLE_HZ, 1.0))  # about one independent heading per second
            else:
                d, rating, sd = perpendicular_offset(a, b, near)
                sd = sd * math.sqrt(_SAMPLE_HZ)  # samples 0.1 s apart are not independent: about one per second
            jt.delta, jt.rating, jt.sd = d, rating, max(sd, math.radians(0.5))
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
