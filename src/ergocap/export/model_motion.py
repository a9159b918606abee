"""ergocap's segment orientations as the coordinates of a named OpenSim model.

Principle: every model body that an ergocap segment drives (:mod:`.profiles`) turns in
the model's ground as the segment turns in ergocap's VCS from the neutral pose,

    R_G_b(t) = M · R_VCS_BCS(t) · Mᵀ · R_G_b(N-pose),

with ``M`` the change of axes from VCS (x anterior, y left, z up) to OpenSim's ground
(x anterior, y up, z right) and ``R_G_b(N-pose)`` the body's orientation when the model
stands in ergocap's N-pose (its default pose, with the profile's corrections). Between two
driven bodies (or from the ground to the first one) the model's joints form a *chain*; its
free coordinates are fitted to the relative rotation of the two bodies, each joint on its
own (the parent is ergocap's parent segment, not the model's fitted one), by least squares
on the rotation (Levenberg-Marquardt, started from a grid search or, for three orthogonal
linear axes, from the exact Euler decomposition). Where no coordinate of a chain turns the
child about its long axis (a 1-DoF knee, ankle, elbow), that axial rotation is set aside
in the fit (``absorb_twist``), so a large twist the model cannot make does not bend the
coordinates it has. Where
the model has the same joint structure as ergocap's (three orthogonal axes: hip, lumbar,
shoulder, pelvis in the ground) the fit is exact and each coordinate equals one of
ergocap's angles with a sign (:meth:`MotionMapping.table` derives it from the model and
``tests/export/test_model_motion.py`` checks it); where the model has fewer degrees of
freedom (the 1-DoF knee and ankle, Arm26's 1-DoF shoulder) the coordinates are the best
fit and the rotation they leave out is reported per joint (``residual``: what the
structure costs).

Coordinates held, not fitted: locked ones (unless unlocked), translations (ergocap has
none), those of joints no chain crosses (the model's default, or the profile's N-pose),
and, on a chain from the ground to a body below undriven ones, all but the ground joint's
(so a trunk-rooted suit turns the model's pelvis, not its lumbar joint). Coupled
coordinates (``CoordinateCouplerConstraint``) follow their independent one. Clamped
coordinates stay in their range (the count of clamped frames is reported).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..io import write_mot
from ..kinematics.angles import JOINTS, joint_angles, joint_for_child
from ..rotations import as_euler, as_matrix, as_rotvec, from_matrix
from ..segments import SEGMENTS
from .osim_model import GROUND, OsimJoint, OsimModel, axis_rotation
from .profiles import ModelProfile, profile_for

__all__ = ["R_G_VCS", "Chain", "MotionMapping", "ModelMotion", "write_model_mot"]

Array = NDArray[np.float64]

#: OpenSim ground axes (x anterior, y up, z right) from VCS axes (x anterior, y left, z up): v_G = R_G_VCS @ v_VCS.
R_G_VCS = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
_GRID_POINTS = {1: 37, 2: 13, 3: 7}  # grid-search resolution per number of free coordinates
_H = 1e-6  # finite-difference step (rad)


@dataclass(frozen=True)
class Chain:
    """The joints between two driven bodies and the coordinates fitted on them.

    Attributes
    ----------
    parent_body, child_body : str
        Model bodies (``"ground"`` for a chain from the ground).
    parent_segment : str or None
        ergocap segment of the parent body (None for the ground).
    child_segment : str
    joints : tuple of OsimJoint
    free : tuple of str
        Coordinates fitted, in model order.
    twist_axis : numpy.ndarray or None
        The child segment's long axis (child body frame) when no free coordinate turns the
        child about it: the fit then absorbs that axial rotation (ergocap's Z-X-Y puts it
        last, on the child) instead of bending the coordinates the model has to imitate it.
    """

    parent_body: str
    child_body: str
    parent_segment: str | None
    child_segment: str
    joints: tuple[OsimJoint, ...]
    free: tuple[str, ...]
    twist_axis: NDArray[np.float64] | None = None


@dataclass
class MotionMapping:
    """A model bound to a set of ergocap segments: chains, N-pose and held coordinates.

    Build with :meth:`build`; reuse it for every take of the same suit.

    Attributes
    ----------
    model : OsimModel
    profile : ModelProfile
    segments : tuple of str
        The ergocap segments given (their order is the ``K`` axis of :meth:`solve`).
    npose : dict of str to float
        Every coordinate's value in the N-pose (SI).
    R_G_N : dict of str to numpy.ndarray
        Each driven body's orientation in the ground in the N-pose.
    chains : tuple of Chain
    held : dict of str to str
        Coordinates not fitted, with the reason.
    notes : list of str
        What was assumed (a guessed body map, the N-pose).
    """

    model: OsimModel
    profile: ModelProfile
    segments: tuple[str, ...]
    npose: dict[str, float]
    R_G_N: dict[str, Array]
    chains: tuple[Chain, ...]
    held: dict[str, str]
    notes: list[str] = field(default_factory=list)
    clamp: bool = True

    @classmethod
    def build(cls, model: OsimModel, segments: Sequence[str], profile: ModelProfile | None = None,
              unlock: Sequence[str] = (), clamp: bool = True, absorb_twist: bool = True) -> "MotionMapping":
        """Bind ``model`` to the ergocap ``segments`` present.

        Parameters
        ----------
        model : OsimModel
        segments : sequence of str
            ergocap segments with orientations (a suit's).
        profile : ModelProfile, optional
            Default: :func:`~ergocap.export.profiles.profile_for` the model.
        unlock : sequence of str
            Locked coordinates to fit anyway (``"all"`` for every one).
        clamp : bool
            Keep clamped coordinates in their range (as OpenSim does); False fits them
            beyond it (for a model whose ranges you will widen).
        absorb_twist : bool
            Where no coordinate turns the child about its long axis (a 1-DoF knee, ankle
            or elbow), set that axial rotation aside in the fit (default) rather than let
            the coordinates imitate it: robust to large twists (a pronated forearm on Arm26's
            elbow), and each coordinate keeps the meaning of ergocap's angle. False fits the
            whole rotation by least squares, as OpenSense fits orientations.

        Raises
        ------
        UsageError
            No segment drives a body of the model, or ``unlock`` names an unknown coordinate.
        """
        prof = profile or profile_for(model)
        segs = tuple(segments)
        unknown = [u for u in unlock if u != "all" and u not in model.coordinates]
        if unknown:
            raise UsageError(f"--unlock: {unknown} are not coordinates of {model.path}")
        unlocked = set(model.coordinates) if "all" in unlock else set(unlock)
        seg_of = {b: s for s, b in prof.body_map.items() if s in segs and b in model.joints}
        if not seg_of:
            raise UsageError(f"{model.path}: none of the segments {list(segs)} drives a body of model {model.name!r} "
                             f"(bodies: {list(model.bodies)}); the profile maps {dict(prof.body_map)}")
        notes = []
        if prof.generic:
            notes.append(f"model {model.name!r} has no ergocap profile: bodies matched by name "
                         f"({', '.join(f'{s}→{b}' for b, s in seg_of.items())}) and its default pose taken as ergocap's N-pose")
        npose = dict(model.default_values())
        for c, v in prof.npose_deg.items():
            co = model.coordinates[c]
            npose[c] = float(np.radians(v)) if co.motion_type != "translational" else float(v)
        npose = {k: float(v) for k, v in model.apply_couplers(npose).items()}
        T = model.transforms(npose)
        R_G_N = {b: T[b][0] for b in seg_of}
        dependent = model.dependent()
        held: dict[str, str] = {}
        chains: list[Chain] = []
        in_chain: set[str] = set()
        for b in model.bodies:
            if b not in seg_of:
                continue
            up = model.path_to_root(b)[1:]
            anc = next((a for a in up if a in seg_of or a == GROUND), GROUND)
            joints = model.chain(anc, b)
            if anc == GROUND and len(joints) > 1:
                candidates = joints[:1]  # a suit rooted below the model's root turns the root joint only
                for j in joints[1:]:
                    for c in j.coordinates:
                        held.setdefault(c, f"between the ground and {b}: the ground joint {joints[0].name} takes the rotation")
            else:
                candidates = joints
            free = []
            for j in candidates:
                for c in j.coordinates:
                    co = model.coordinates[c]
                    in_chain.add(c)
                    if c in dependent:
                        held[c] = f"coupled to {dependent[c].independent}"
                    elif co.locked and c not in unlocked:
                        held[c] = "locked in the model"
                    elif co.motion_type == "translational":
                        held[c] = "translation: ergocap estimates none"
                    elif not any(a.coordinate == c and a.kind == "rotation" for a in j.axes):
                        held[c] = "drives no rotation"
                    else:
                        free.append(c)
            for j in joints:
                in_chain.update(j.coordinates)
            chains.append(Chain(anc, b, seg_of.get(anc), seg_of[b], tuple(joints), tuple(free)))
        mapping = cls(model, prof, segs, npose, R_G_N, tuple(chains), held, notes, clamp)
        if absorb_twist:
            mapping.chains = tuple(mapping._with_twist(ch) for ch in mapping.chains)
        for c in model.coordinates:
            if c not in in_chain and c not in held:
                held[c] = ("coupled to " + dependent[c].independent) if c in dependent else "no driven body on either side"
        return mapping

    def _with_twist(self, ch: Chain) -> Chain:
        """``ch`` with its twist axis set when none of its free coordinates turns the child about
        its long axis (less than 0.5° per degree at the N-pose)."""
        if ch.parent_segment is None or not ch.free:
            return ch
        a = self.R_G_N[ch.child_body].T @ R_G_VCS @ np.array([0.0, 0.0, 1.0])  # BCS z: the long axis
        base = np.array([[self.npose[c] for c in ch.free]])
        R0 = self._chain_rotation(ch, base)[0]
        d = 1e-4
        for k in range(len(ch.free)):
            q = base.copy()
            q[0, k] += d
            w = as_rotvec(from_matrix(R0.T @ self._chain_rotation(ch, q)[0])) / d  # child-frame rotation
            if abs(float(w @ a)) > 0.5:
                return ch
        return dataclasses.replace(ch, twist_axis=a)

    # -- fitting --------------------------------------------------------------------------------
    def _compiled(self, chain: Chain) -> list:
        """The chain's rotation as a product of constant matrices and rotations about fixed
        axes by functions of one free coordinate (held coordinates folded into the constants)."""
        cache = self.__dict__.setdefault("_compiled_cache", {})
        if chain.child_body in cache:
            return cache[chain.child_body]
        dependent = self.model.dependent()
        factors: list = [np.eye(3)]

        def const(M: Array) -> None:
            if isinstance(factors[-1], np.ndarray):
                factors[-1] = factors[-1] @ M
            else:
                factors.append(M)

        for j in chain.joints:
            const(j.R_P_F)
            for ax in j.rotation_axes():
                c = ax.coordinate
                if c in chain.free:
                    factors.append((ax.axis, ax.function, chain.free.index(c), None))
                elif c in dependent and dependent[c].independent in chain.free:
                    factors.append((ax.axis, ax.function, chain.free.index(dependent[c].independent), dependent[c]))
                else:
                    v = self.npose[c] if c else 0.0
                    const(axis_rotation(ax.axis, float(ax.function(v))))
            const(j.R_C_M.T)
        cache[chain.child_body] = factors
        return factors

    def _chain_rotation(self, chain: Chain, free_values: Array) -> Array:
        """``R_P_C`` of a chain for free coordinate values ``(N, n)`` (``(N, n + 1)``: the last column
        turns the child about its twist axis)."""
        R = None
        for f in self._compiled(chain):
            if isinstance(f, np.ndarray):
                R = f if R is None else R @ f
                continue
            axis, func, k, coupler = f
            x = free_values[:, k]
            if coupler is not None:
                x = coupler.scale * coupler.function(x)
            Ra = axis_rotation(axis, func(x))
            R = Ra if R is None else R @ Ra
        if chain.twist_axis is not None and free_values.shape[1] == len(chain.free) + 1:
            R = R @ axis_rotation(chain.twist_axis, free_values[:, -1])
        return np.broadcast_to(R, (free_values.shape[0], 3, 3))

    def _residual(self, chain: Chain, q: Array, target: Array) -> Array:
        """Rotation-vector residual of the model's chain against the target, ``(N, 3)``."""
        return as_rotvec(from_matrix(np.swapaxes(self._chain_rotation(chain, q), -1, -2) @ target))

    def _chordal(self, chain: Chain, q: Array, target: Array) -> Array:
        """The fit's residual: ``2 sin(angle/2)·axis`` of ``E = R_modelᵀ R_target`` (twice the vector part
        of its quaternion, with w ≥ 0), from the matrix without a quaternion conversion. It grows
        with the angle up to 180° — unlike ``sin(angle)·axis``, which a least-squares fit can drive
        to zero by turning the misfit to 180° (a reduced joint far from the measured rotation)."""
        E = np.swapaxes(self._chain_rotation(chain, q), -1, -2) @ target
        w = 0.5 * np.sqrt(np.maximum(1.0 + E[:, 0, 0] + E[:, 1, 1] + E[:, 2, 2], 1e-12))
        vee = np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], axis=-1)
        return vee / (2.0 * w[:, None])

    def _bounds(self, chain: Chain) -> tuple[Array, Array]:
        lo, hi = [], []
        for c in chain.free:
            co = self.model.coordinates[c]
            clamped = co.clamped and self.clamp
            lo.append(co.range[0] if clamped else -np.inf)
            hi.append(co.range[1] if clamped else np.inf)
        if chain.twist_axis is not None:  # the absorbed twist: free
            lo.append(-np.inf)
            hi.append(np.inf)
        return np.array(lo), np.array(hi)

    def _initial(self, chain: Chain, target: Array) -> Array:
        """Starting values: the exact Euler decomposition when the chain is one joint of three
        orthogonal linear axes, else the best point of a grid over the coordinates' ranges."""
        n = len(chain.free)
        N = target.shape[0]
        if n == 0:
            return np.zeros((N, 0))
        euler = self._euler_init(chain, target)
        if euler is not None:
            return euler
        grids = []
        m = n + (chain.twist_axis is not None)
        for c in chain.free:
            co = self.model.coordinates[c]
            lo, hi = co.range if (co.clamped and self.clamp) else (-np.pi, np.pi)
            lo, hi = max(lo, -np.pi), min(hi, np.pi)
            grids.append(np.linspace(lo, hi, _GRID_POINTS.get(m, 9)))
        if chain.twist_axis is not None:
            grids.append(np.linspace(-np.pi, np.pi, _GRID_POINTS.get(m, 9), endpoint=False))
        n = m
        pts = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, n)
        best = np.full(N, np.inf)
        init = np.zeros((N, n))
        for p in pts:
            e = np.linalg.norm(self._residual(chain, np.broadcast_to(p, (N, n)), target), axis=-1)
            better = e < best
            best = np.where(better, e, best)
            init[better] = p
        return init

    def _euler_init(self, chain: Chain, target: Array) -> Array | None:
        """The exact Euler decomposition when the chain is ``A · R(a1, q1) R(a2, q2) R(a3, q3) · C``
        with constant ``A``, ``C``, orthonormal axes and linear functions of three distinct
        free coordinates (the middle angle in [-90°, 90°], the principal branch)."""
        if len(chain.free) != 3:
            return None
        f = self._compiled(chain)
        var = [k for k, x in enumerate(f) if not isinstance(x, np.ndarray)]
        if len(var) != 3 or var != list(range(var[0], var[0] + 3)):
            return None
        rots = [f[k] for k in var]
        if any(func.kind != "LinearFunction" or func.coefficients[0] == 0 or coupler is not None
               for _, func, _, coupler in rots) or sorted(k for _, _, k, _ in rots) != [0, 1, 2]:
            return None
        A = np.eye(3)
        for x in f[: var[0]]:
            A = A @ x
        C = np.eye(3)
        for x in f[var[-1] + 1:]:
            C = C @ x
        B = np.stack([a for a, _, _, _ in rots], axis=1)
        if np.abs(B.T @ B - np.eye(3)).max() > 1e-6:
            return None
        flip = np.linalg.det(B) < 0
        if flip:
            B = B * np.array([1.0, 1.0, -1.0])
        R_joint = A.T @ target @ C.T
        theta = as_euler(from_matrix(B.T @ R_joint @ B), "XYZ")
        if flip:
            theta[:, 2] = -theta[:, 2]
        out = np.empty_like(theta)
        for i, (_, func, k, _) in enumerate(rots):
            s, c0 = func.coefficients
            out[:, k] = (theta[:, i] - c0) / s
        return out

    def _fit(self, chain: Chain, target: Array, iters: int = 40) -> tuple[Array, Array]:
        """Levenberg-Marquardt on the rotation residual, projected on clamped ranges; the
        residual returned is the model's own misfit (without the absorbed twist)."""
        N, nc = target.shape[0], len(chain.free)
        n = nc + (chain.twist_axis is not None)
        ok = np.all(np.isfinite(target.reshape(N, -1)), axis=1)
        q = np.full((N, nc), np.nan)
        if nc == 0:
            res = np.full(N, np.nan)
            res[ok] = np.linalg.norm(self._residual(chain, np.zeros((int(ok.sum()), 0)), target[ok]), axis=-1)
            return q, res
        tg = target[ok]
        lo, hi = self._bounds(chain)
        x = np.clip(self._initial(chain, tg), lo, hi)
        r = self._chordal(chain, x, tg)
        cost = np.sum(r * r, axis=-1)
        lam = np.full(x.shape[0], 1e-6)
        for _ in range(iters):
            J = np.stack([(self._chordal(chain, x + _H * np.eye(n)[k], tg) - r) / _H for k in range(n)], axis=-1)
            H = np.einsum("nik,nil->nkl", J, J) + lam[:, None, None] * np.eye(n)
            g = np.einsum("nik,ni->nk", J, r)
            dx = -np.linalg.solve(H, g[..., None])[..., 0]
            xn = np.clip(x + dx, lo, hi)
            rn = self._chordal(chain, xn, tg)
            cn = np.sum(rn * rn, axis=-1)
            better = cn <= cost
            x = np.where(better[:, None], xn, x)
            r = np.where(better[:, None], rn, r)
            cost = np.where(better, cn, cost)
            lam = np.where(better, lam * 0.3, lam * 10.0)
            if np.max(np.abs(dx)) < 1e-9:
                break
        q[ok] = x[:, :nc]
        res = np.full(N, np.nan)
        res[ok] = np.linalg.norm(self._residual(chain, x[:, :nc], tg), axis=-1)
        return q, res

    def solve(self, q_VCS_BCS: Array, time_s: Array | None = None) -> "ModelMotion":
        """Coordinates of every frame.

        Parameters
        ----------
        q_VCS_BCS : numpy.ndarray, shape (N, K, 4)
            Segment orientations in :attr:`segments` order (NaN in gaps).
        time_s : numpy.ndarray, shape (N,), optional

        Returns
        -------
        ModelMotion
        """
        q = np.asarray(q_VCS_BCS, dtype=float)
        if q.ndim != 3 or q.shape[1:] != (len(self.segments), 4):
            raise UsageError(f"q_VCS_BCS: expected shape (N, {len(self.segments)}, 4), got {q.shape}")
        N = q.shape[0]
        R_V = as_matrix(q)  # (N, K, 3, 3)
        R_G = {}
        for ch in self.chains:
            for b, s in ((ch.child_body, ch.child_segment), (ch.parent_body, ch.parent_segment)):
                if s is not None and b not in R_G:
                    k = self.segments.index(s)
                    R_G[b] = R_G_VCS @ R_V[:, k] @ R_G_VCS.T @ self.R_G_N[b]
        values = {c: np.full(N, v) for c, v in self.npose.items()}
        residual: dict[str, Array] = {}
        for ch in self.chains:
            R_P = R_G[ch.parent_body] if ch.parent_body != GROUND else np.broadcast_to(np.eye(3), (N, 3, 3))
            target = np.swapaxes(R_P, -1, -2) @ R_G[ch.child_body]
            x, res = self._fit(ch, target)
            for i, c in enumerate(ch.free):
                v = x[:, i]
                co = self.model.coordinates[c]
                if not (co.clamped and self.clamp) and co.motion_type == "rotational":
                    ok = np.isfinite(v)
                    v = v.copy()
                    v[ok] = np.unwrap(v[ok])  # a heading through ±180° stays continuous
                values[c] = v
            residual[ch.child_body] = res
        values = self.model.apply_couplers(values)
        clamped = {}
        for c, v in values.items():
            co = self.model.coordinates[c]
            if co.clamped and c not in self.held:
                lo, hi = co.range
                if self.clamp:
                    clamped[c] = int(np.sum(np.isfinite(v) & ((v <= lo + 1e-9) | (v >= hi - 1e-9))))
                else:  # frames beyond the range, which OpenSim would clamp
                    clamped[c] = int(np.sum(np.isfinite(v) & ((v < lo) | (v > hi))))
        t = np.arange(N, dtype=float) if time_s is None else np.asarray(time_s, dtype=float)
        return ModelMotion(self, t, {c: values[c] for c in self.model.coordinates}, residual, clamped)

    # -- documentation --------------------------------------------------------------------------
    def table(self, step_deg: float = 1.0) -> list[dict]:
        """How each coordinate relates to ergocap's angles, derived from the model.

        For each fitted coordinate, a small turn from the N-pose is expressed as ergocap's
        joint angles of the chain's segments: the angle it moves most is the one it maps
        to, with the gain (±1 when the axes coincide) and the largest cross-talk into the
        joint's other angles. Chains from the ground report the VCS axis instead.

        Returns
        -------
        list of dict
            ``coordinate, joint, chain, ergocap, gain, crosstalk, status, note`` per coordinate.
        """
        rows = []
        notes = self.profile.notes
        chain_of = {c: ch for ch in self.chains for c in ch.free}
        for c, co in self.model.coordinates.items():
            row = {"coordinate": c, "joint": co.joint, "motion_type": co.motion_type,
                   "range_deg" if co.motion_type != "translational" else "range_m":
                       [float(np.degrees(v)) if co.motion_type != "translational" else v for v in co.range],
                   "npose": float(np.degrees(self.npose[c])) if co.motion_type != "translational" else self.npose[c],
                   "ergocap": None, "gain": None, "crosstalk": None, "note": notes.get(c, "")}
            ch = chain_of.get(c)
            if ch is None:
                row["status"] = "held: " + self.held.get(c, "")
                rows.append(row)
                continue
            row["chain"] = f"{ch.parent_segment or 'ground'} → {ch.child_segment}"
            row["body"] = ch.child_body
            base = np.array([[self.npose[f] for f in ch.free]])
            k = ch.free.index(c)
            d = np.radians(step_deg)
            pert = base.copy()
            pert[0, k] += d
            R_P_C = self._chain_rotation(ch, pert)[0]
            R_P_C0 = self._chain_rotation(ch, base)[0]
            R_PN = self.R_G_N[ch.parent_body] if ch.parent_body != GROUND else np.eye(3)
            # The child segment's rotation in the parent segment (both BCS, parent at neutral).
            R_s = R_G_VCS.T @ R_PN @ R_P_C @ self.R_G_N[ch.child_body].T @ R_G_VCS
            R_s0 = R_G_VCS.T @ R_PN @ R_P_C0 @ self.R_G_N[ch.child_body].T @ R_G_VCS
            jd = joint_for_child(SEGMENTS[ch.child_segment].kind)
            side = SEGMENTS[ch.child_segment].side
            if ch.parent_segment is None or jd is None:
                rv = as_rotvec(from_matrix(R_s @ R_s0.T)) / d
                i = int(np.argmax(np.abs(rv)))
                row.update(ergocap=f"{ch.child_segment} about VCS {'+' if rv[i] > 0 else '−'}{'xyz'[i]}",
                           gain=float(np.abs(rv[i])), crosstalk=float(np.max(np.delete(np.abs(rv), i))), status="fitted")
            else:
                a1 = joint_angles(from_matrix(R_s), jd.name, side)
                a0 = joint_angles(from_matrix(R_s0), jd.name, side)
                g = {n: (a1[n] - a0[n]) / d for n in a1}
                best = max(g, key=lambda n: abs(g[n]))
                others = [abs(v) for n, v in g.items() if n != best]
                prefix = f"{side}_" if side else ""
                row.update(ergocap=f"{prefix}{jd.name}_{best}", gain=float(g[best]),
                           crosstalk=float(max(others)) if others else 0.0, status="fitted")
            rows.append(row)
        return rows

    def unfollowed(self) -> list[str]:
        """ergocap angles of the driven segments that no coordinate follows (the structure's cost)."""
        followed = {r["ergocap"] for r in self.table() if r["ergocap"] and abs(r["gain"] or 0) > 0.5}
        out = []
        for ch in self.chains:
            if ch.parent_segment is None:
                continue
            jd = joint_for_child(SEGMENTS[ch.child_segment].kind)
            if jd is None:
                continue
            side = SEGMENTS[ch.child_segment].side
            prefix = f"{side}_" if side else ""
            out += [f"{prefix}{jd.name}_{d}" for d, _, _ in JOINTS[jd.name].dofs if f"{prefix}{jd.name}_{d}" not in followed]
        return out


@dataclass
class ModelMotion:
    """A take as coordinates of a model (SI units: rad, m).

    Attributes
    ----------
    mapping : MotionMapping
    time_s : numpy.ndarray, shape (N,)
    values : dict of str to numpy.ndarray
        Every coordinate of the model, in the model's order.
    residual_rad : dict of str to numpy.ndarray
        Per driven body: the rotation its chain's coordinates cannot reproduce.
    clamped_frames : dict of str to int
        Frames at a clamped coordinate's range limit.
    """

    mapping: MotionMapping
    time_s: Array
    values: dict[str, Array]
    residual_rad: dict[str, Array]
    clamped_frames: dict[str, int]

    def file_columns(self) -> dict[str, Array]:
        """Columns as an ``inDegrees=yes`` motion holds them: rotational coordinates in
        degrees, translational and coupled ones as they are (m, rad), as OpenSim reads them."""
        out = {}
        for c, v in self.values.items():
            co = self.mapping.model.coordinates[c]
            out[c] = np.degrees(v) if co.motion_type == "rotational" else v
        return out

    def segment_orientations(self) -> Array:
        """``q_VCS_BCS (N, K, 4)`` that the model's coordinates give each driven segment
        (the inverse of the body mapping; NaN for segments that drive no body).

        Where the model has ergocap's joint structure this is ergocap's own orientation; the
        difference elsewhere is the cost of the model's structure, seen on the segments.
        """
        mp = self.mapping
        T = mp.model.transforms(self.values)
        N = self.time_s.size
        out = np.full((N, len(mp.segments), 4), np.nan)
        for ch in mp.chains:
            R_G_b = T[ch.child_body][0]
            R_V = R_G_VCS.T @ R_G_b @ mp.R_G_N[ch.child_body].T @ R_G_VCS
            out[:, mp.segments.index(ch.child_segment)] = from_matrix(R_V)
        return out

    def summary(self) -> dict:
        """Residual per driven body (RMS and max, degrees) and clamped frames, for reports and ``--json``."""
        res = {}
        for b, r in self.residual_rad.items():
            ok = np.isfinite(r)
            res[b] = {"rms_deg": float(np.degrees(np.sqrt(np.mean(r[ok] ** 2)))) if ok.any() else None,
                      "max_deg": float(np.degrees(np.max(r[ok]))) if ok.any() else None}
        return {"model": self.mapping.model.name, "profile": self.mapping.profile.name,
                "frames": int(self.time_s.size), "coordinates": list(self.values),
                "fitted": [c for ch in self.mapping.chains for c in ch.free],
                "held": dict(self.mapping.held), "residual": res,
                "clamped_frames": {c: n for c, n in self.clamped_frames.items() if n},
                "not_followed": self.mapping.unfollowed(), "notes": list(self.mapping.notes)}


def write_model_mot(path: str | Path, motion: ModelMotion) -> None:
    """Write a :class:`ModelMotion` as an OpenSim ``.mot`` (the model's names and order, ``inDegrees=yes``)."""
    write_mot(path, motion.time_s, motion.file_columns())
