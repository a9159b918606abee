"""MyoArm (``myo-sim``, Apache-2.0; derived from MoBL-ARMS) on MuJoCo as a :class:`~.model.MuscleModel`.

The model: right arm on a fixed upright torso, 38 hinge joints, 63 Hill-type muscle
actuators on tendons. Its clavicle and scapula joints (and the phantom joints that
undo their rotation for the humerus) are tied to ``shoulder_elv_r`` by joint equality
constraints (polynomials in ``eq_data``), and ``shoulder1_r2_r = −elv_angle_r``: they
are **set from those polynomials** (with their first and second derivatives) before
any dynamics. Left free, MuJoCo's inverse dynamics would hand the constraint violation
to the soft equality constraints and return moments near 1e5 N·m.

What one frame computes, for the 7 independent coordinates (elv_angle, shoulder_elv,
shoulder_rot, elbow_flexion, pro_sup, deviation, flexion) with the fingers held at
zero (locked, as around a tool handle; their moments are not balanced):

- ``τ = Gᵀ (qfrc_inverse − Jᵀ F_hand)``: ``mj_inverse`` with constraint solving and
  MuJoCo's passive joint forces disabled (MyoSuite's joint damping stabilises
  simulations; it is not tissue), minus the generalised force of the hand load
  (``mj_applyFT``), projected onto the independent coordinates by the coupling's
  Jacobian ``G = ∂q/∂q_ind``;
- each muscle's force is ``gain(L, V)·a + bias(L, V)`` (MuJoCo's muscle model:
  active force-length-velocity and passive force-length), evaluated by
  ``mj_fwdActuation`` at a = 0 and a = 1; ``A = Gᵀ Mᵀ diag(gain)`` with ``M`` the
  actuator moment arms, and ``b = τ`` (or ``τ − Gᵀ Mᵀ bias`` with the passive forces,
  ``passive_muscle_forces=True``; off by default, see :class:`MyoArm`).

MyoArm's helper ("phantom") bodies come with placeholder inertias (1 kg·m² for 1 g) that
would dominate the dynamics: they are made point masses (:meth:`MyoArm._massless_phantoms`).
The model is MyoArm's generic size (no scaling to the subject); its torso is upright
unless a per-frame gravity direction is given.
"""

from __future__ import annotations

import warnings
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, UsageError
from .model import ExternalLoad, MuscleModel
from .motion import CoordinateMotion
from .myoarm_pose import ERGOCAP_DOFS, MYOARM_COORDINATES, ArmChain, JointChain
from .solver import MomentProblem

__all__ = ["MyoArm", "R_WORLD_BCS", "load_myoarm_model"]

Array = NDArray[np.float64]

#: ergocap's neutral BCS axes (x anterior, y left, z up) as columns in MyoArm's world
#: (x to the subject's left, y posterior, z up): checked on the model in the tests.
R_WORLD_BCS = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
#: Independent coordinates and the joint each belongs to.
COORDINATES = tuple(c for cs in MYOARM_COORDINATES.values() for c in cs)
JOINT_OF = {c: j for j, cs in MYOARM_COORDINATES.items() for c in cs}
_HAND_BODY = "lunate_r"
_WRIST_JOINT = "deviation_r"
_CHAIN_BODIES = {"shoulder": (("elv_angle_r", "shoulder_elv_r", "shoulder1_r2_r", "shoulder_rot_r")),
                 "elbow": ("elbow_flexion_r", "pro_sup_r"), "wrist": ("deviation_r", "flexion_r")}


def _import():
    try:
        import mujoco
        from myo_sim.build.compose import build_spec
    except ImportError:
        raise UsageError("the MyoArm model needs the optional extra: pip install 'ergocap[muscles]' "
                         "(mujoco and myo-sim)") from None
    return mujoco, build_spec


@lru_cache(maxsize=1)
def _compiled():
    mujoco, build_spec = _import()
    # myo-sim's composition attaches specs without a prefix, and MuJoCo says so on stderr
    # ("Attaching a spec with an empty prefix ..."): harmless for a model never saved.
    seen: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda msg: seen.append(str(msg)))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return build_spec("myoarm_r").compile()
    finally:
        mujoco.set_mju_user_warning(previous)
        other = [w for w in seen if "empty prefix" not in w]
        if other:
            warnings.warn("MuJoCo: " + "; ".join(other), stacklevel=2)


def load_myoarm_model():
    """A fresh copy of the compiled MyoArm ``MjModel`` (compiled once per process, ~1.5 s)."""
    import copy

    return copy.deepcopy(_compiled())


class MyoArm(MuscleModel):
    """MyoArm as a muscle model (module docstring).

    Parameters
    ----------
    passive_joint_forces : bool
        Keep MuJoCo's joint and tendon springs and dampers (default off: MyoSuite's
        damping stabilises simulations; it is not tissue).
    passive_muscle_forces : bool
        Let the muscles' passive force-length (MuJoCo's bias term) load the joints.
        Off by default, as in OpenSim's StaticOptimization: MuJoCo derives each
        muscle's normalised length from its length range over the joint ranges
        (``L`` from about 0.35 to 1.55), not from a calibrated tendon slack length, so
        mid-range postures already stretch some muscles into their passive curve (on
        the drinking trial, 0.5 N·m of passive supination at 40-70° of pronation, which
        keeps pronator quadratus at 40-100 %).
    """

    def __init__(self, passive_joint_forces: bool = False, passive_muscle_forces: bool = False) -> None:
        mujoco, _ = _import()
        self._mj = mujoco
        self.passive_muscle_forces = passive_muscle_forces
        m = load_myoarm_model()
        # Never simulated: no constraint solving in inverse dynamics, optionally no passive joint forces.
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        if not passive_joint_forces:
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SPRING) | int(mujoco.mjtDisableBit.mjDSBL_DAMPER)
        self._phantoms = self._massless_phantoms(m)
        self._m = m
        self._d = mujoco.MjData(m)
        self.name = "MyoArm (myo-sim, right arm)"
        self.muscle_names = tuple(m.actuator(i).name for i in range(m.nu))
        self.coordinate_names = COORDINATES
        self.joint_of_coordinate = dict(JOINT_OF)
        self._gravity0 = m.opt.gravity.copy()
        jid = {m.joint(j).name: j for j in range(m.njnt)}
        if any(m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE for j in range(m.njnt)):
            raise InputError("MyoArm: expected hinge joints only")
        self._ind = np.array([m.jnt_dofadr[jid[c]] for c in COORDINATES])
        self._coupling = self._equalities(jid)
        col = {d: k for k, d in enumerate(self._ind)}
        self._cpl = (np.array([e[0] for e in self._coupling]), np.array([e[1] for e in self._coupling]),
                     np.array([col[e[1]] for e in self._coupling]), np.stack([e[2] for e in self._coupling]),
                     np.array([e[3] for e in self._coupling]), np.array([e[4] for e in self._coupling]))
        self._gain_prm0 = m.actuator_gainprm.copy()
        self._bias_prm0 = m.actuator_biasprm.copy()
        self.max_isometric_force_N = self._f0()
        self.lower = m.actuator_ctrlrange[:, 0].copy()
        self.upper = m.actuator_ctrlrange[:, 1].copy()
        self._hand = m.body(_HAND_BODY).id
        self._wrist = jid[_WRIST_JOINT]
        self._dense = np.zeros((m.nu, m.nv))
        self._qfrc = np.zeros(m.nv)
        self._pose = self._arm_chain(jid)
        # Hand body orientation at zero, so that R_world_handBCS = R_world_body(q) R_body_handBCS.
        self._set(np.zeros(len(COORDINATES)), np.zeros(len(COORDINATES)), np.zeros(len(COORDINATES)))
        mujoco.mj_kinematics(m, self._d)
        self._R_body_hand = self._d.xmat[self._hand].reshape(3, 3).T @ R_WORLD_BCS

    @staticmethod
    def _massless_phantoms(m) -> list[str]:
        """Give the helper ("phantom") bodies a negligible inertia; returns their names.

        MyoArm's clavphant, scapphant, humphant and humphant1 bodies (they carry the
        joints that undo the girdle rotations and split the humerothoracic rotation)
        weigh 1 g but have 1 kg·m² principal moments of inertia, a radius of gyration
        of 30 m: a placeholder that turns the plane-of-elevation coordinate into a
        flywheel (2 kg·m² about elv_angle, 150 N·m of inverse-dynamics moment at the
        drinking task's accelerations). A body under 10 g is treated as a point: its
        inertia becomes ``mass × (1 cm)²``.
        """
        out = []
        for b in range(m.nbody):
            mass = float(m.body_mass[b])
            if 0 < mass < 0.01 and float(np.max(m.body_inertia[b])) > mass * 0.1**2:
                m.body_inertia[b] = mass * 0.01**2
                out.append(m.body(b).name)
        return out

    # ------------------------------------------------------------------ coupling
    def _equalities(self, jid: dict[str, int]) -> list[tuple[int, int, Array, float, float]]:
        """(dependent dof, independent dof, polynomial, q0 dependent, q0 independent) of each joint equality."""
        m, mj = self._m, self._mj
        out = []
        for e in range(m.neq):
            if m.eq_type[e] != mj.mjtEq.mjEQ_JOINT or not m.eq_active0[e]:
                raise InputError(f"MyoArm: equality {m.eq(e).name!r} is not an active joint coupling")
            j1, j2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
            d1, d2 = int(m.jnt_dofadr[j1]), int(m.jnt_dofadr[j2])
            if d2 not in set(self._ind.tolist()):
                raise InputError(f"MyoArm: equality {m.eq(e).name!r} ties {m.joint(j1).name} to a dependent joint")
            out.append((d1, d2, m.eq_data[e][:5].copy(), float(m.qpos0[m.jnt_qposadr[j1]]),
                        float(m.qpos0[m.jnt_qposadr[j2]])))
        return out

    def _full(self, q: Array, qd: Array, qdd: Array) -> tuple[Array, Array, Array, Array]:
        """Every dof's position, speed and acceleration, and G = ∂q/∂q_ind (nv, 7)."""
        nv = self._m.nv
        Q, V, A = np.zeros(nv), np.zeros(nv), np.zeros(nv)
        G = np.zeros((nv, len(COORDINATES)))
        Q[self._ind], V[self._ind], A[self._ind] = q, qd, qdd
        G[self._ind, np.arange(len(COORDINATES))] = 1.0
        d1, d2, col, c, y0, x0 = self._cpl
        # y − y0 = Σ c_k (x − x0)^k (MuJoCo's joint equality), all couplings at once
        x, xd, xdd = Q[d2] - x0, V[d2], A[d2]
        xp = x[:, None] ** np.arange(5)[None, :]  # 1, x, x², x³, x⁴
        p = np.sum(c * xp, axis=1)
        dp = np.sum(c[:, 1:] * np.arange(1, 5) * xp[:, :4], axis=1)
        ddp = np.sum(c[:, 2:] * np.array([2.0, 6.0, 12.0]) * xp[:, :3], axis=1)
        Q[d1] = y0 + p
        V[d1] = dp * xd
        A[d1] = dp * xdd + ddp * xd * xd
        G[d1, col] = dp
        return Q, V, A, G

    def _set(self, q: Array, qd: Array, qdd: Array) -> Array:
        Q, V, A, G = self._full(q, qd, qdd)
        d = self._d
        d.qpos[:] = Q
        d.qvel[:] = V
        d.qacc[:] = A
        return G

    # ------------------------------------------------------------------ pose mapping
    def _arm_chain(self, jid: dict[str, int]) -> ArmChain:
        m, d, mj = self._m, self._d, self._mj
        d.qpos[:] = 0
        mj.mj_kinematics(m, d)
        chains = {}
        for joint, names in _CHAIN_BODIES.items():
            axes = np.stack([R_WORLD_BCS.T @ d.xaxis[jid[n]] for n in names])
            coords = MYOARM_COORDINATES[joint]
            C = np.zeros((len(names), len(coords)))
            for r, n in enumerate(names):
                if n in coords:
                    C[r, coords.index(n)] = 1.0
            if joint == "shoulder":
                # shoulder1_r2 = -elv_angle (the model's equality; checked against eq_data in the tests).
                C[names.index("shoulder1_r2_r"), coords.index("elv_angle_r")] = -1.0
            chains[joint] = JointChain(axes / np.linalg.norm(axes, axis=1, keepdims=True), C)
        return ArmChain(chains)

    def coordinates(self, motion: CoordinateMotion) -> CoordinateMotion:
        if motion.kind == "myoarm":
            return motion
        if motion.kind == "opensim":
            missing = [c for c in COORDINATES if c not in motion.names]
            if missing:
                raise InputError(f"{motion.source.get('path', 'motion')}: a .mot for MyoArm needs its coordinates "
                                 f"{list(COORDINATES)}; missing {missing}")
            q = np.stack([motion.column(c) for c in COORDINATES], axis=1)
            return CoordinateMotion(motion.time_s, COORDINATES, q, "myoarm", dict(motion.source))
        wanted = [k for ks in ERGOCAP_DOFS.values() for k in ks]
        present = [k for k in wanted if k in motion.names]
        if not any(k.startswith("right_shoulder") for k in present):
            raise InputError(f"{motion.source.get('path', 'motion')}: MyoArm is a right arm and needs at least the "
                             f"right shoulder angles; the motion has {list(motion.names)}")
        n = motion.time_s.size
        angles = {k: motion.column(k) if k in motion.names else np.zeros(n) for k in wanted}
        coords, err = self._pose.coordinates(angles)
        q = np.stack([coords[c] for c in COORDINATES], axis=1)
        src = dict(motion.source)
        src["mapping"] = {"missing_angles_at_zero": [k for k in wanted if k not in motion.names],
                          "fit_error_deg": {j: float(np.degrees(np.nanmax(e))) if np.isfinite(e).any() else None
                                            for j, e in err.items()}}
        return CoordinateMotion(motion.time_s, COORDINATES, q, "myoarm", src)

    # ------------------------------------------------------------------ dynamics
    def _external(self, load: ExternalLoad | None) -> Array:
        """Generalised force of the hand load (world frame after mj_kinematics)."""
        self._qfrc[:] = 0.0
        if load is None:
            return self._qfrc
        if load.side != "right":
            raise UsageError(f"MyoArm is a right arm; got a load on the {load.side} hand")
        d = self._d
        R = d.xmat[self._hand].reshape(3, 3) @ self._R_body_hand  # R_world_handBCS
        wrist = d.xanchor[self._wrist]
        point = wrist + R @ load.point_m
        Rf = R if load.frame == "hand" else R_WORLD_BCS  # the torso is fixed upright: VCS axes = world BCS axes
        if load.frame not in ("hand", "vcs"):
            raise UsageError(f"load frame {load.frame!r}: expected 'hand' or 'vcs'")
        self._mj.mj_applyFT(self._m, d, Rf @ load.force_N, Rf @ load.moment_Nm, point, self._hand, self._qfrc)
        return self._qfrc

    def inverse_dynamics(self, q: Array, qd: Array, qdd: Array, load: ExternalLoad | None = None,
                         gravity: Array | None = None) -> Array:
        G = self._set(q, qd, qdd)
        self._m.opt.gravity[:] = self._gravity0 if gravity is None else gravity
        self._mj.mj_inverse(self._m, self._d)
        return G.T @ (self._d.qfrc_inverse - self._external(load))

    def _moment_matrix(self) -> Array:
        d = self._d
        self._mj.mju_sparse2dense(self._dense, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
        return self._dense

    def _gain_bias(self) -> tuple[Array, Array]:
        m, d, mj = self._m, self._d, self._mj
        d.act[:] = 0.0
        mj.mj_fwdActuation(m, d)
        bias = d.actuator_force.copy()
        d.act[:] = 1.0
        mj.mj_fwdActuation(m, d)
        return d.actuator_force - bias, bias

    def problem(self, q: Array, qd: Array, qdd: Array, load: ExternalLoad | None = None,
                gravity: Array | None = None) -> MomentProblem:
        G = self._set(q, qd, qdd)
        self._m.opt.gravity[:] = self._gravity0 if gravity is None else gravity
        self._mj.mj_inverse(self._m, self._d)  # positions, velocities, actuator lengths and moments
        tau = G.T @ (self._d.qfrc_inverse - self._external(load))
        gain, bias = self._gain_bias()
        MG = self._moment_matrix() @ G  # (nu, 7): each muscle's moment arm about each coordinate
        b = tau - MG.T @ bias if self.passive_muscle_forces else tau
        return MomentProblem(MG.T * gain[None, :], b, self.lower, self.upper)

    def muscle_moments(self, q: Array, qd: Array, activation: Array) -> Array:
        m, d, mj = self._m, self._d, self._mj
        G = self._set(q, qd, np.zeros_like(q))
        mj.mj_fwdPosition(m, d)
        mj.mj_fwdVelocity(m, d)
        d.act[:] = activation
        mj.mj_fwdActuation(m, d)
        out = G.T @ d.qfrc_actuator
        if not self.passive_muscle_forces:
            d.act[:] = 0.0
            mj.mj_fwdActuation(m, d)
            out = out - G.T @ d.qfrc_actuator
        return out

    def moment_arms(self, q: Array) -> Array:
        G = self._set(q, np.zeros_like(q), np.zeros_like(q))
        self._mj.mj_fwdPosition(self._m, self._d)
        # MuJoCo's actuator moment is dL/dq (a shortening muscle has a negative one); a moment arm is -dL/dq.
        return -(self._moment_matrix() @ G).T

    # ------------------------------------------------------------------ parameters
    def _f0(self) -> Array:
        m = self._m
        # gainprm[2] is the peak force; < 0 means "scale × acc0" (computed at compile time into biasprm too).
        return np.abs(m.actuator_gainprm[:, 2]).copy()

    def set_muscle_scales(self, max_force: Array, fibre_length: Array) -> None:
        """Scale peak forces and the length scale of each muscle's force-length curve.

        MuJoCo's muscle maps actuator length ``ℓ`` to normalised fibre length
        ``L = r₀ + (ℓ − ℓ₀)/L₀`` with ``L₀ = (ℓ₁ − ℓ₀)/(r₁ − r₀)`` (length range ℓ,
        operating range r). An optimal fibre length ``k·L₀`` at the same optimal actuator
        length is the operating range ``1 + (ℓ_i − ℓ*)/(k L₀)``, ``ℓ* = ℓ₀ + (1 − r₀)L₀``.
        """
        m = self._m
        kf = np.asarray(max_force, float)
        kl = np.asarray(fibre_length, float)
        for p0, prm in ((self._gain_prm0, m.actuator_gainprm), (self._bias_prm0, m.actuator_biasprm)):
            prm[:] = p0
            prm[:, 2] = p0[:, 2] * kf
            lr = m.actuator_lengthrange
            r0, r1 = p0[:, 0], p0[:, 1]
            L0 = (lr[:, 1] - lr[:, 0]) / (r1 - r0)
            lstar = lr[:, 0] + (1 - r0) * L0
            prm[:, 0] = 1 + (lr[:, 0] - lstar) / (kl * L0)
            prm[:, 1] = 1 + (lr[:, 1] - lstar) / (kl * L0)
        self.max_isometric_force_N = self._f0()
