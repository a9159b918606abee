"""Upper-limb joint wrenches by recursive Newton-Euler (thesis 3.4.2, Eq. 12).

For each arm, from the hand to the trunk (hand → forearm → upper arm → shoulder girdle
when it has an IMU), with the external wrench at the hand from a 6-axis F/T sensor.
For segment *i* with proximal joint *p*, CoM *c*, mass *m*, inertia *I* (about *c*, in
its BCS), and the wrench ``(F_d, M_d)`` that segment *i* exerts on its distal neighbour
at point *d* (for the hand: minus the tool's load on the hand, at the sensor origin):

.. math::

    F_p = m (a_c - g) + F_d

    M_p = M_d + (d - p) × F_d + (c - p) × m (a_c - g) + R (I α + ω × I ω)

``(F_p, M_p)`` is the wrench the proximal segment exerts on segment *i* at its joint: the
net joint force and the net joint (muscle) moment. This is Eq. 12 with the thesis's
``f_d, τ_d`` being the wrench the distal body applies to *i* (so ``-F_d, -M_d`` here) and its
``g_i`` the upward gravity vector. Vectors are summed in VCS (z up, ``g = (0, 0, -9.81)``);
``ω, α`` are in the segment's BCS.

Output: each joint moment ``M_p`` is expressed in the **distal segment's BCS** (the
segment the joint drives, so elbow pronation is about the forearm's long axis whatever
the posture) and named by the anatomical motion its positive sign drives, with the
joint-angle sign conventions of ``docs/conventions.md`` (left joints mirrored, so a
positive ``left_shoulder_flexion_Nm`` is a flexor moment as on the right). See
:data:`JOINT_AXES`.

One kernel, :func:`solve`, takes ``(N, ...)`` arrays; :class:`~ergocap.loads.stream.LoadsStream`
feeds it the derivatives of the kinematics block by block, and the batch path
(:func:`compute_loads`) is that stream over the whole take.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..body.inertia import SegmentInertia, segment_inertia
from ..body.model import SEGMENTS, BodyModel
from ..errors import ConfigError
from ..io.recording import InputError, Recording
from ..rotations import as_matrix, conjugate, rotate
from .config import GRAVITY_M_S2, LoadsConfig
from .stream import LoadsStream, savgol_window
from .wrench import FtPose, HandMount, Resampled, WrenchSeries, resample_wrench

__all__ = ["JOINT_AXES", "GRAVITY_M_S2", "LoadsConfig", "LoadsModel", "LoadsResult", "build_loads_model", "solve",
           "external_model", "compute_loads", "loads_for_trial", "default_ft_pose", "com_positions"]

Array = NDArray[np.float64]

#: Named axes of each joint moment, as unit vectors in the distal segment's BCS for the
#: **right** side (left: mirrored through the sagittal plane, ``(-x, y, -z)``). The sign
#: of each name is that of the joint angle it drives (``docs/conventions.md``).
JOINT_AXES: dict[str, tuple[tuple[str, tuple[float, float, float]], ...]] = {
    # shoulder girdle (chest → shoulder segment): lateral end up, forward, axial roll
    "sternoclavicular": (("elevation", (-1.0, 0.0, 0.0)), ("protraction", (0.0, 0.0, 1.0)), ("rotation", (0.0, -1.0, 0.0))),
    # glenohumeral moment on the humerus: flexion about -y, abduction about -x, internal rotation about +z
    "shoulder": (("flexion", (0.0, -1.0, 0.0)), ("abduction", (-1.0, 0.0, 0.0)), ("rotation", (0.0, 0.0, 1.0))),
    # on the forearm: flexion as the elbow angle, abduction = varus-valgus (no DOF: carried by the joint), pronation
    "elbow": (("flexion", (0.0, -1.0, 0.0)), ("abduction", (-1.0, 0.0, 0.0)), ("pronation", (0.0, 0.0, 1.0))),
    # on the hand: flexion about the thumb axis (+x), ulnar deviation about the palm normal (+y), axial twist
    "wrist": (("flexion", (1.0, 0.0, 0.0)), ("deviation", (0.0, 1.0, 0.0)), ("pronation", (0.0, 0.0, 1.0))),
}
_JOINT_OF_KIND = {"hand": "wrist", "forearm": "elbow", "upper_arm": "shoulder", "shoulder": "sternoclavicular"}
_CHAIN = ("hand", "forearm", "upper_arm", "shoulder")  # distal → proximal
_MIRROR_AXIAL = np.array([-1.0, 1.0, -1.0])  # an axial vector reflected through the sagittal plane


@dataclass(frozen=True)
class _Limb:
    side: str
    segs: tuple[str, ...]  # distal → proximal
    k: NDArray[np.int64]  # their indices in the K axis
    mass: Array  # (n,)
    com: Array  # (n, 3) in own BCS, from own origin
    inertia: Array  # (n, 3, 3) about the CoM, own BCS
    child_offset: Array  # (n, 3): for i > 0, origin of segs[i-1] in segs[i]'s BCS
    axes: Array  # (n, 3, 3): rows = named axes in own BCS
    mount: HandMount | None


@dataclass(frozen=True)
class LoadsModel:
    """Everything fixed during a take: chains, inertia, axes, sensor mounts.

    Attributes
    ----------
    segments : tuple of str
        Order of the ``K`` axis of the inputs (the body's segments).
    names : tuple of str
        ``<side>_<joint>_<axis>_Nm`` of every output moment, in output order.
    force_names : tuple of str
        ``<side>_<joint>_<x|y|z>_N``: joint reaction forces in the distal BCS.
    inertia : dict of str to SegmentInertia
    """

    segments: tuple[str, ...]
    names: tuple[str, ...]
    force_names: tuple[str, ...]
    inertia: dict[str, SegmentInertia]
    limbs: tuple[_Limb, ...] = field(repr=False, default=())
    sign: float = 1.0
    gravity: Array = field(repr=False, default_factory=lambda: np.array([0.0, 0.0, -GRAVITY_M_S2]))


def build_loads_model(body: BodyModel, config: LoadsConfig, ft_pose: FtPose | None = None) -> LoadsModel:
    """Bind body, inertia and sensor pose into a :class:`LoadsModel`.

    Parameters
    ----------
    body : BodyModel
    config : LoadsConfig
    ft_pose : FtPose, optional
        ``None``: no external load (the joint moments of the arms' own weight and motion).

    Raises
    ------
    InputError
        If no arm has hand, forearm and upper arm, or the pose names a hand not in the body.
    """
    inert = segment_inertia(body, config.mass_kg, config.inertia_model)
    idx = {s: i for i, s in enumerate(body.segments)}
    limbs, names, fnames = [], [], []
    for side in ("right", "left"):
        need = [f"{side}_{k}" for k in _CHAIN[:3]]
        if not all(s in idx for s in need):
            continue
        segs = tuple(need + ([f"{side}_shoulder"] if f"{side}_shoulder" in idx else []))
        n = len(segs)
        child = np.zeros((n, 3))
        for i in range(1, n):
            if body.parents[segs[i - 1]] != segs[i]:
                raise InputError(f"{segs[i - 1]} does not hang from {segs[i]} in this body model")
            child[i] = body.origin_offset_m[segs[i - 1]]
        ax = np.stack([np.array([a for _, a in JOINT_AXES[_JOINT_OF_KIND[SEGMENTS[s].kind]]]) for s in segs])
        if side == "left":
            ax = ax * _MIRROR_AXIAL
        mount = ft_pose.mount(side) if ft_pose is not None else None
        limbs.append(_Limb(side, segs, np.array([idx[s] for s in segs]),
                           np.array([inert[s].mass_kg for s in segs]), np.stack([inert[s].com_m for s in segs]),
                           np.stack([inert[s].inertia_kgm2 for s in segs]), child, ax, mount))
        # Output order: proximal to distal joints, as a reader scans an arm.
        for s in reversed(segs):
            j = _JOINT_OF_KIND[SEGMENTS[s].kind]
            names += [f"{side}_{j}_{a}_Nm" for a, _ in JOINT_AXES[j]]
            fnames += [f"{side}_{j}_{a}_N" for a in "xyz"]
    if not limbs:
        raise InputError(f"joint loads need an arm with hand, forearm and upper-arm IMUs; the body has {list(body.segments)}")
    if ft_pose is not None:
        present = {lb.side for lb in limbs}
        for h in ft_pose.hands:
            if h.side not in present:
                raise InputError(f"{ft_pose.source}: hands.{h.side}: that arm is not in the body (arms with hand, forearm "
                                 f"and upper arm: {sorted(present)})")
    return LoadsModel(body.segments, tuple(names), tuple(fnames), inert, tuple(limbs),
                      ft_pose.sign if ft_pose is not None else 1.0, np.array([0.0, 0.0, -config.gravity_m_s2]))


def external_model(model: LoadsModel) -> LoadsModel:
    """The same chains with massless segments: :func:`solve` on it gives the part of each
    joint moment due to the external wrench alone.

    Eq. 12 is linear in the distal wrench, so a joint moment is the sum of two parts:
    the external wrench carried to the joint (this model) and the segments' own weight
    and motion (the full model minus this one). The ergonomics stage sets the first
    against the EN 1005-3 limits, which were derived for a force at the hand
    (``docs/ergonomics.md``).
    """
    limbs = tuple(replace(lb, mass=np.zeros_like(lb.mass), inertia=np.zeros_like(lb.inertia)) for lb in model.limbs)
    return replace(model, limbs=limbs)


def _cross(a: Array, b: Array) -> Array:
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def solve(model: LoadsModel, q_VCS_BCS: Array, omega_BCS: Array, alpha_BCS: Array, acc_com_VCS: Array,
          wrench_S: Array | None = None) -> tuple[Array, Array]:
    """The loads kernel for any number of frames.

    Parameters
    ----------
    model : LoadsModel
    q_VCS_BCS : numpy.ndarray, shape (N, K, 4)
        Segment orientations (K in ``model.segments`` order).
    omega_BCS, alpha_BCS : numpy.ndarray, shape (N, K, 3)
        Angular velocity (rad/s) and acceleration (rad/s²) of each segment in its BCS.
    acc_com_VCS : numpy.ndarray, shape (N, K, 3)
        Acceleration of each segment's CoM in VCS (m/s²).
    wrench_S : numpy.ndarray, shape (N, 6), optional
        F/T sensor reading (force N, moment N·m about the sensor origin, sensor frame).

    Returns
    -------
    torques : numpy.ndarray, shape (N, J)
        Joint moments in ``model.names`` order (distal BCS, named axes).
    forces : numpy.ndarray, shape (N, J // 3 * 3)
        Joint reaction forces on the distal segment, distal BCS x, y, z.
    """
    n = q_VCS_BCS.shape[0]
    tq, fq = [], []
    g = model.gravity
    for lb in model.limbs:
        q = q_VCS_BCS[:, lb.k]
        R = as_matrix(q)  # (N, n, 3, 3) R_VCS_BCS
        w, al, a = omega_BCS[:, lb.k], alpha_BCS[:, lb.k], acc_com_VCS[:, lb.k]
        # Inertial moment about the CoM in the BCS, then to VCS.
        Iw = np.einsum("sab,nsb->nsa", lb.inertia, w)
        h = np.einsum("sab,nsb->nsa", lb.inertia, al) + _cross(w, Iw)
        hV = np.einsum("nsab,nsb->nsa", R, h)
        mf = lb.mass[None, :, None] * (a - g)  # m (a_c - g), VCS
        cV = np.einsum("nsab,sb->nsa", R, lb.com)
        # Distal wrench of the hand: minus the tool's load on the hand, at the sensor origin.
        if lb.mount is not None and wrench_S is not None:
            Rs = R[:, 0] @ as_matrix(lb.mount.q_BCS_S)
            s = model.sign * lb.mount.share
            Fd = -s * np.einsum("nab,nb->na", Rs, wrench_S[:, :3])
            Md = -s * np.einsum("nab,nb->na", Rs, wrench_S[:, 3:])
            rd = np.einsum("nab,b->na", R[:, 0], lb.mount.position_m)
        else:
            Fd = np.zeros((n, 3))
            Md = np.zeros((n, 3))
            rd = np.zeros((n, 3))
        jt, jf = [], []
        for i in range(len(lb.segs)):
            if i > 0:
                rd = np.einsum("nab,b->na", R[:, i], lb.child_offset[i])
            Fp = mf[:, i] + Fd
            Mp = Md + _cross(rd, Fd) + _cross(cV[:, i], mf[:, i]) + hV[:, i]
            # To the distal (own) BCS, then onto the named axes.
            Mb = np.einsum("nba,nb->na", R[:, i], Mp)
            Fb = np.einsum("nba,nb->na", R[:, i], Fp)
            jt.append(Mb @ lb.axes[i].T)
            jf.append(Fb)
            Fd, Md = Fp, Mp
        tq += jt[::-1]
        fq += jf[::-1]
    return np.concatenate(tq, axis=1), np.concatenate(fq, axis=1)


@dataclass
class LoadsResult:
    """Joint loads of one take.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    names : tuple of str
        ``<side>_<joint>_<axis>_Nm``, e.g. ``right_elbow_flexion_Nm``.
    torques_Nm : numpy.ndarray, shape (N, J)
        NaN where an input was missing (sensor gap, no wrench sample).
    force_names : tuple of str
    forces_N : numpy.ndarray, shape (N, 3·joints)
    notes : list of str
        How the inputs were obtained (angular-velocity source, filter, wrench resampling).
    source : dict
    external_torques_Nm : numpy.ndarray, shape (N, J), or None
        The part of ``torques_Nm`` due to the external wrench alone (the wrench carried
        to each joint by :func:`external_model`); None without a wrench. The rest,
        :attr:`body_torques_Nm`, is the arm's own weight and motion.
    """

    time_s: Array
    names: tuple[str, ...]
    torques_Nm: Array
    force_names: tuple[str, ...]
    forces_N: Array
    notes: list[str] = field(default_factory=list)
    source: dict[str, Any] = field(default_factory=dict)
    external_torques_Nm: Array | None = None

    @property
    def body_torques_Nm(self) -> Array:
        """The part of the moments due to the segments' own weight and motion (total − external)."""
        if self.external_torques_Nm is None:
            return self.torques_Nm
        return self.torques_Nm - self.external_torques_Nm

    def torque(self, name: str) -> Array:
        """One moment series by column name."""
        try:
            return self.torques_Nm[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no torque {name!r}; available: {list(self.names)}") from None

    def table(self, part: str = "total") -> dict[str, Array]:
        """``{"time_s": …, "<side>_<joint>_<axis>_Nm": …}`` for a CSV writer.

        Parameters
        ----------
        part : {"total", "external", "body"}
            The whole moment, the external wrench's part, or the arm's own weight and motion.
        """
        if part == "total":
            tq = self.torques_Nm
        elif part in ("external", "body"):
            if self.external_torques_Nm is None:
                raise InputError(f"no {part} part of the moments: they were computed without a wrench")
            tq = self.external_torques_Nm if part == "external" else self.body_torques_Nm
        else:
            raise ValueError(f"part = {part!r}: expected total, external or body")
        return {"time_s": self.time_s, **{n: tq[:, i] for i, n in enumerate(self.names)}}

    def forces_table(self) -> dict[str, Array]:
        """``{"time_s": …, "<side>_<joint>_<x|y|z>_N": …}``."""
        return {"time_s": self.time_s, **{n: self.forces_N[:, i] for i, n in enumerate(self.force_names)}}


def com_positions(model: LoadsModel, q_VCS_BCS: Array, positions_m: Array, point_names) -> Array:
    """CoM of every segment in VCS ``(N, K, 3)`` from the kinematics' joint positions and orientations."""
    names = list(point_names)
    out = np.zeros(q_VCS_BCS.shape[:2] + (3,))
    for k, s in enumerate(model.segments):
        p = names.index(SEGMENTS[s].origin_joint)
        out[:, k] = positions_m[:, p] + rotate(q_VCS_BCS[:, k], model.inertia[s].com_m)
    return out


def default_ft_pose(body: BodyModel, config: LoadsConfig) -> tuple[FtPose, str]:
    """The sensor pose assumed when none is given: sensor frame = hand BCS at the hand's CoM,
    whole load on the body's only arm.

    Returns the pose and a note saying so. The batch and live paths both use it, so a
    missing pose means the same everywhere.

    Raises
    ------
    ConfigError
        The body has two arms: which hand holds the sensor is not a guess to make.
    """
    model0 = build_loads_model(body, config, None)
    sides = [lb.side for lb in model0.limbs]
    if len(sides) != 1:
        raise ConfigError("a wrench with two arms in the body needs a sensor pose (--ft-pose, or ft_pose in [loads]) "
                          "saying which hand(s) hold the sensor and their shares")
    hand = f"{sides[0]}_hand"
    com = model0.inertia[hand].com_m
    pose = FtPose((HandMount(sides[0], com, np.array([1.0, 0, 0, 0]), 1.0),), 1.0, "default")
    return pose, (f"no sensor pose given: sensor frame = {hand} BCS, origin at the hand CoM "
                  f"{np.round(com, 3).tolist()} m from the wrist, whole load on the {sides[0]} hand")


def compute_loads(kinematics, body: BodyModel, config: LoadsConfig, wrench: WrenchSeries | None = None,
                  ft_pose: FtPose | None = None, recording: Recording | None = None, suit=None, calibration=None,
                  chunk_frames: int = 4096) -> LoadsResult:
    """Batch joint loads of a take from its kinematics and an F/T recording.

    Parameters
    ----------
    kinematics : KinematicsResult
        From :func:`ergocap.kinematics.compute_kinematics` on ``body``.
    body : BodyModel
    config : LoadsConfig
    wrench : WrenchSeries, optional
        F/T recording on the trial's clock; resampled onto the kinematics frames
        (:func:`~ergocap.loads.wrench.resample_wrench`; gaps give NaN torques).
    ft_pose : FtPose, optional
        Sensor pose on the hand(s). Default with a wrench: sensor frame = hand BCS,
        origin at the hand's CoM, on the only arm of the body.
    recording, suit, calibration : optional
        Needed to use the gyroscopes (``recording.gyr`` rotated by ``q_TRF_BCS``).
    chunk_frames : int
        Frames per kernel call (bounds temporary memory).

    Returns
    -------
    LoadsResult

    Notes
    -----
    CoM accelerations are those of the kinematics positions, which are relative to the
    root segment's origin (mid-hip or chest): translation of the root itself is not
    measured by orientation-only kinematics and is taken as zero (a worker standing or
    sitting in place).
    """
    notes: list[str] = []
    if wrench is not None and ft_pose is None:
        ft_pose, note = default_ft_pose(body, config)
        notes.append(note)
    model = build_loads_model(body, config, ft_pose)
    t = np.asarray(kinematics.time_s, float)
    if list(kinematics.segments) != list(model.segments):
        raise InputError(f"kinematics segments {list(kinematics.segments)} differ from the body's {list(model.segments)}")
    qv = kinematics.q_VCS_BCS
    com = com_positions(model, qv, kinematics.positions_m, kinematics.point_names)
    gyr = None
    use_gyr = config.angular_velocity != "orientation" and recording is not None and recording.gyr is not None
    if config.angular_velocity == "gyroscope" and not use_gyr:
        raise InputError("angular_velocity = 'gyroscope' but the recording has no gyroscope data (or was not passed)")
    if use_gyr:
        if suit is None or calibration is None:
            raise InputError("gyroscopes need the suit and the calibration (sensor-to-segment rotations)")
        cols = suit.match(recording)
        q_TRF_BCS = calibration.q_TRF_BCS(model.segments)
        gyr = rotate(conjugate(q_TRF_BCS), recording.gyr[:, [cols[s] for s in model.segments]])
        if gyr.shape[0] != t.size:
            raise InputError(f"recording has {gyr.shape[0]} samples, the kinematics {t.size}")
    rate = 1.0 / float(np.median(np.diff(t))) if t.size > 1 else float(kinematics.source.get("rate_hz", 100.0))
    notes.append(("angular velocity from the gyroscopes (rotated into each BCS), angular acceleration their derivative"
                  if gyr is not None else "angular velocity and acceleration from the differentiated orientations")
                 + f"; CoM accelerations from the kinematics positions; quintic Savitzky-Golay, "
                 f"{savgol_window(rate, config.cutoff_hz)} frames (≈{config.cutoff_hz:g} Hz)")
    ws = None
    if wrench is not None:
        rs: Resampled = resample_wrench(wrench, t)
        ws = rs.wrench
        notes.append(rs.note)
    else:
        notes.append("no wrench: moments of the arms' own weight and motion only")
    # The batch path is the stream over the whole take: the same filter as live.
    stream = LoadsStream(model, rate, config.cutoff_hz, use_gyr=gyr is not None, with_wrench=ws is not None)
    n = t.size
    tq = np.empty((n, len(model.names)))
    ext = np.empty((n, len(model.names)))
    fq = np.empty((n, len(model.force_names)))
    for a in range(0, n, chunk_frames):
        b = min(n, a + chunk_frames)
        r = stream.update(qv[a:b], com[a:b], None if gyr is None else gyr[a:b], None if ws is None else ws[a:b])
        sl = slice(r.start, r.start + len(r))
        tq[sl], fq[sl], ext[sl] = r.torques_Nm, r.forces_N, r.external_Nm
    r = stream.finish()
    sl = slice(r.start, r.start + len(r))
    tq[sl], fq[sl], ext[sl] = r.torques_Nm, r.forces_N, r.external_Nm
    return LoadsResult(t.copy(), model.names, tq, model.force_names, fq, notes,
                       {"inertia_model": config.inertia_model, "mass_kg": config.mass_kg, **dict(kinematics.source)},
                       ext if ws is not None else None)


def loads_for_trial(recording: Recording, suit, calibration, body: BodyModel, kinematics, wrench_path=None,
                    ft_pose_path=None, config: LoadsConfig | None = None) -> LoadsResult:
    """Joint loads of a trial from files: the path the CLI (``ergocap loads``, ``assess``) takes.

    Parameters
    ----------
    recording, suit, calibration, body, kinematics
        The trial, as read and solved by the kinematics stage.
    wrench_path : str or Path, optional
        FT.csv (:func:`~ergocap.loads.wrench.read_wrench_csv`).
    ft_pose_path : str or Path, optional
        POSE.toml (:func:`~ergocap.loads.wrench.read_ft_pose`).
    config : LoadsConfig, optional
        Default: body mass from the calibration's or the suit's ``mass_kg`` (75 kg, with
        a note, when neither has one), Winter inertia, 6 Hz, gyroscopes when present.

    Returns
    -------
    LoadsResult
    """
    from .wrench import read_ft_pose, read_wrench_csv

    notes = []
    if config is None:
        cb = getattr(calibration, "body", {}) or {}
        mass = cb.get("mass_kg") or (getattr(suit, "subject", {}) or {}).get("mass_kg")
        if mass is None:
            mass = 75.0
            notes.append("no body mass given ([subject] mass_kg in the suit, or --mass-kg): using 75 kg")
        config = LoadsConfig(mass_kg=float(mass))
    ws = read_wrench_csv(wrench_path) if wrench_path is not None else None
    pose = read_ft_pose(ft_pose_path) if ft_pose_path is not None else None
    res = compute_loads(kinematics, body, config, ws, pose, recording, suit, calibration)
    res.notes[:0] = notes
    return res
