"""Motion algorithm (thesis 2.2.3): segment orientations, joint angles, segment positions.

One kernel, :func:`solve`, works on ``(N, K, 4)`` orientation arrays; the batch path
calls it once on a whole take, the live path (:class:`LiveKinematics`, the live
pipeline) calls it on the frames as they come. There is no second implementation to
drift apart. Orientations reach the kernel in the calibration's earth frame: the batch
path gives every take the calibration's heading treatment first
(:func:`ergocap.calibration.domain.prepare`), the live path runs the same method's
stream form (:func:`ergocap.calibration.domain.heading_stream`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..body.model import SEGMENTS, BodyModel
from ..calibration.artifact import BodyCalibration
from ..calibration.domain import check_domain, heading_stream, prepare
from ..io.recording import InputError, Recording
from ..io.suit import Suit
from ..rotations import as_euler, conjugate, multiply, rotate
from .angles import JOINTS, joint_for_child, vector_map

__all__ = ["KinematicsModel", "KinematicsResult", "build_model", "solve", "compute_kinematics", "LiveKinematics"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class KinematicsModel:
    """Everything fixed during a take: body, calibration and the index plumbing.

    Attributes
    ----------
    body : BodyModel
    segments : tuple of str
        Segment order of the ``K`` axis (the body's tree order).
    q_TRF_BCS : numpy.ndarray, shape (K, 4)
    q_VCS_ECS : numpy.ndarray, shape (4,)
        Conjugate of the calibration's ``q_ECS_VCS``.
    joints : tuple of (str, str, int, int)
        ``(joint, side, parent index, child index)`` for every joint with both segments.
    angle_names : tuple of str
        ``<side>_<joint>_<dof>`` of every output angle, in output order.
    point_names : tuple of str
        Names of the output positions.
    """

    body: BodyModel
    segments: tuple[str, ...]
    q_TRF_BCS: Array
    q_VCS_ECS: Array
    joints: tuple[tuple[str, str, int, int], ...]
    angle_names: tuple[str, ...]
    point_names: tuple[str, ...]
    # Precomputed plumbing, so that one frame costs a fixed, small number of array calls.
    _jp: NDArray[np.int64] = field(repr=False, default=None)  # joint parent segment index (J,)
    _jc: NDArray[np.int64] = field(repr=False, default=None)  # joint child segment index (J,)
    _jB: Array = field(repr=False, default=None)  # (J, 3, 3) vector-part map of each joint
    _seq_groups: tuple[tuple[str, NDArray[np.int64]], ...] = field(repr=False, default=())
    _dof_j: NDArray[np.int64] = field(repr=False, default=None)  # (D,) joint of each output angle
    _dof_i: NDArray[np.int64] = field(repr=False, default=None)  # (D,) Euler index
    _dof_sign: Array = field(repr=False, default=None)  # (D,)
    _seg_parent: NDArray[np.int64] = field(repr=False, default=None)  # (K,) effective parent, root -> itself
    _offsets: Array = field(repr=False, default=None)  # (K, 3) origin offsets in the parent BCS
    _path: Array = field(repr=False, default=None)  # (K, K) 1 where column j is k or an ancestor of k
    _point_seg: NDArray[np.int64] = field(repr=False, default=None)
    _point_off: Array = field(repr=False, default=None)


def build_model(body: BodyModel, calibration: BodyCalibration) -> KinematicsModel:
    """Bind a body model and a calibration into a :class:`KinematicsModel`.

    Raises
    ------
    InputError
        If the calibration lacks a segment of the body.
    """
    segs = body.segments
    q_TRF_BCS = calibration.q_TRF_BCS(segs)
    idx = {s: i for i, s in enumerate(segs)}
    joints = []
    names: list[str] = []
    dof_j, dof_i, dof_sign = [], [], []
    for s in segs:
        d = SEGMENTS[s]
        jd = joint_for_child(d.kind)
        if jd is None:
            continue
        # The joint's parent segment: of the joint's parent kind, on the same side (or midline).
        cands = [p for p in segs if SEGMENTS[p].kind == jd.parent_kind and SEGMENTS[p].side in (d.side, "")]
        if not cands:
            continue
        prefix = f"{d.side}_" if d.side else ""
        for dof, i, sign in jd.dofs:
            names.append(f"{prefix}{jd.name}_{dof}")
            dof_j.append(len(joints))
            dof_i.append(i)
            dof_sign.append(sign)
        joints.append((jd.name, d.side, idx[cands[0]], idx[s]))
    seqs: dict[str, list[int]] = {}
    for j, (name, _, _, _) in enumerate(joints):
        seqs.setdefault(JOINTS[name].sequence, []).append(j)
    K = len(segs)
    seg_parent = np.array([idx[body.parents[s]] if body.parents[s] is not None else i for i, s in enumerate(segs)])
    path = np.zeros((K, K))
    for k in range(K):
        j = k
        while body.parents[segs[j]] is not None:  # k's own offset and every ancestor's, up to the root
            path[k, j] = 1.0
            j = idx[body.parents[segs[j]]]
    return KinematicsModel(
        body=body,
        segments=segs,
        q_TRF_BCS=q_TRF_BCS,
        q_VCS_ECS=conjugate(calibration.q_ECS_VCS),
        joints=tuple(joints),
        angle_names=tuple(names),
        point_names=tuple(p.name for p in body.points),
        _jp=np.array([j[2] for j in joints], dtype=int),
        _jc=np.array([j[3] for j in joints], dtype=int),
        _jB=np.stack([vector_map(j[0], j[1]) for j in joints]) if joints else np.zeros((0, 3, 3)),
        _seq_groups=tuple((k, np.array(v, dtype=int)) for k, v in seqs.items()),
        _dof_j=np.array(dof_j, dtype=int),
        _dof_i=np.array(dof_i, dtype=int),
        _dof_sign=np.array(dof_sign, dtype=float),
        _seg_parent=seg_parent,
        _offsets=np.stack([body.origin_offset_m[s] for s in segs]),
        _path=path,
        _point_seg=np.array([idx[p.segment] for p in body.points], dtype=int),
        _point_off=np.stack([p.offset_m for p in body.points]) if body.points else np.zeros((0, 3)),
    )


def solve(model: KinematicsModel, q_ECS_TRF: Array) -> tuple[Array, Array, Array]:
    """The motion kernel for any number of frames.

    Parameters
    ----------
    model : KinematicsModel
    q_ECS_TRF : numpy.ndarray, shape (N, K, 4)
        IMU orientations in the segment order of ``model``; NaN in gaps.

    Returns
    -------
    q_VCS_BCS : numpy.ndarray, shape (N, K, 4)
        Segment orientations in the virtual frame (Eq. 2, 15).
    angles_rad : numpy.ndarray, shape (N, D)
        Joint angles in the order of ``model.angle_names`` (Eq. 14 decomposed).
    positions_m : numpy.ndarray, shape (N, P, 3)
        Points of ``model.point_names`` in VCS (Eq. 16).
    """
    q = np.asarray(q_ECS_TRF, dtype=float)
    q_VCS_BCS = multiply(multiply(model.q_VCS_ECS, q), model.q_TRF_BCS)
    # Eq. 14 for every joint at once, then each joint's change of axes on the vector part.
    qj = multiply(conjugate(q_VCS_BCS[:, model._jp]), q_VCS_BCS[:, model._jc])
    # (J, 3, 3) @ (N, J, 3, 1): a batched matrix product (BLAS), several times faster than einsum.
    qj[..., 1:] = np.matmul(model._jB, qj[..., 1:, None])[..., 0]
    eul = np.empty(qj.shape[:-1] + (3,))
    for seq, js in model._seq_groups:
        eul[:, js] = as_euler(qj[:, js], seq)
    angles = eul[:, model._dof_j, model._dof_i] * model._dof_sign
    # Eq. 16: every segment origin is the sum of the rotated offsets along its path to the root.
    rotated = rotate(q_VCS_BCS[:, model._seg_parent], model._offsets)
    gap = ~np.isfinite(rotated[..., 0])  # (N, K): a sensor gap must not leak into other chains
    if gap.any():
        rotated = np.where(gap[..., None], 0.0, rotated)
    origin = np.matmul(model._path, rotated)  # (K, K) @ (N, K, 3): sums along each path
    if gap.any():
        origin[(gap.astype(float) @ model._path.T) > 0] = np.nan
    seg = model._point_seg
    positions = origin[:, seg] + rotate(q_VCS_BCS[:, seg], model._point_off)
    return q_VCS_BCS, angles, positions


@dataclass
class KinematicsResult:
    """Kinematics of one take.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    segments : tuple of str
    q_VCS_BCS : numpy.ndarray, shape (N, K, 4)
    angle_names : tuple of str
    angles_rad : numpy.ndarray, shape (N, D)
    point_names : tuple of str
    positions_m : numpy.ndarray, shape (N, P, 3)
    valid : numpy.ndarray, shape (N, K)
        False where a segment's IMU had a gap (its angles and positions are NaN).
    source : dict
    """

    time_s: Array
    segments: tuple[str, ...]
    q_VCS_BCS: Array
    angle_names: tuple[str, ...]
    angles_rad: Array
    point_names: tuple[str, ...]
    positions_m: Array
    valid: NDArray[np.bool_]
    source: dict[str, Any] = field(default_factory=dict)

    def angle(self, name: str) -> Array:
        """One angle series (radians) by name, e.g. ``"right_elbow_flexion"``."""
        try:
            return self.angles_rad[:, self.angle_names.index(name)]
        except ValueError:
            raise KeyError(f"no angle {name!r}; available: {list(self.angle_names)}") from None

    def angles_table_deg(self) -> dict[str, Array]:
        """``{"time_s": …, "<name>_deg": …}`` ready for a CSV or Parquet writer."""
        out = {"time_s": self.time_s}
        out.update({f"{n}_deg": np.degrees(self.angles_rad[:, i]) for i, n in enumerate(self.angle_names)})
        return out

    def positions_table(self) -> dict[str, Array]:
        """``{"time_s": …, "<point>_x_m": …, …}``."""
        out = {"time_s": self.time_s}
        for i, n in enumerate(self.point_names):
            for j, ax in enumerate("xyz"):
                out[f"{n}_{ax}_m"] = self.positions_m[:, i, j]
        return out


def _ordered_quats(recording: Recording, suit: Suit, segments: tuple[str, ...]) -> Array:
    cols = suit.match(recording)
    missing = [s for s in segments if s not in cols]
    if missing:
        raise InputError(f"trial {recording.source.get('path', '')}: no IMU for segments {missing}")
    return recording.quat[:, [cols[s] for s in segments]]


def compute_kinematics(
    recording: Recording,
    suit: Suit,
    calibration: BodyCalibration,
    body: BodyModel,
    chunk_frames: int = 2048,
    model: KinematicsModel | None = None,
) -> KinematicsResult:
    """Batch kinematics of a whole take.

    Parameters
    ----------
    recording : Recording
    suit : Suit
    calibration : BodyCalibration
    body : BodyModel
        Its segments are the ones computed (all must have an IMU in the trial).
    chunk_frames : int
        Frames per vectorised chunk: bounds the temporary memory of long takes, and
        small chunks stay in cache (2048 frames measured fastest, 3x over 32768).
    model : KinematicsModel, optional
        A model already built from ``body`` and ``calibration`` (saves rebuilding it for
        every chunk of a long stream).

    Returns
    -------
    KinematicsResult

    Raises
    ------
    CalibrationError
        The take is in another earth frame than the calibration's and its heading
        method cannot bring it there.
    """
    model = model if model is not None else build_model(body, calibration)
    recording, _ = prepare(recording, calibration.domain.heading, suit)
    check_domain(recording, calibration.domain, suit.ecs)
    q = _ordered_quats(recording, suit, model.segments)
    n = q.shape[0]
    qv = np.empty_like(q)
    ang = np.empty((n, len(model.angle_names)))
    pos = np.empty((n, len(model.point_names), 3))
    for a in range(0, n, chunk_frames):
        b = min(n, a + chunk_frames)
        qv[a:b], ang[a:b], pos[a:b] = solve(model, q[a:b])
    return KinematicsResult(
        time_s=recording.time_s.copy(),
        segments=model.segments,
        q_VCS_BCS=qv,
        angle_names=model.angle_names,
        angles_rad=ang,
        point_names=model.point_names,
        positions_m=pos,
        valid=np.all(np.isfinite(q), axis=-1),
        source=dict(recording.source),
    )


class LiveKinematics:
    """Per-frame kinematics of one suit: the calibration's heading stream and the batch kernel.

    A frame-at-a-time API for embedding ergocap in another loop; the live service runs
    the same two stages over many workers in :class:`ergocap.live.LivePipeline`.

    Parameters
    ----------
    body : BodyModel
    calibration : BodyCalibration
    rate_hz : float, optional
        Frame rate: needed when the calibration's heading method reads raw data.
    suit : Suit, optional
        Needed by the heading stage's methods (its reference segment).

    Examples
    --------
    >>> live = LiveKinematics(body, cal)            # doctest: +SKIP
    >>> q_vcs, angles, positions = live.step(q_ECS_TRF_frame)  # (K, 4) in live.segments order
    """

    def __init__(self, body: BodyModel, calibration: BodyCalibration, rate_hz: float | None = None,
                 suit: Suit | None = None) -> None:
        self.model = build_model(body, calibration)
        self.heading = heading_stream(calibration.domain.heading, self.model.segments, rate_hz, "LiveKinematics", suit)
        self.rate_hz = rate_hz
        self.frames = 0

    @property
    def segments(self) -> tuple[str, ...]:
        """Expected order of the ``K`` IMU orientations passed to :meth:`step`."""
        return self.model.segments

    def columns(self, suit: Suit, recording: Recording) -> list[int]:
        """Columns of ``recording`` (its sensor order) that feed :meth:`step`, in :attr:`segments` order.

        ``live.step(recording.quat[t, live.columns(suit, recording)])`` processes frame ``t``.
        """
        cols = suit.match(recording)
        missing = [s for s in self.model.segments if s not in cols]
        if missing:
            raise InputError(f"no IMU for segments {missing} in {recording.source.get('path', 'the recording')}")
        return [cols[s] for s in self.model.segments]

    def step(self, q_ECS_TRF: Array, acc: Array | None = None, gyr: Array | None = None,
             mag: Array | None = None) -> tuple[Array, Array, Array]:
        """Process one frame.

        Parameters
        ----------
        q_ECS_TRF : numpy.ndarray, shape (K, 4)
            As recorded (each sensor's own fusion frame).
        acc, gyr, mag : numpy.ndarray, shape (K, 3), optional
            Raw samples, needed when the calibration's heading method re-fuses them.

        Returns
        -------
        q_VCS_BCS : (K, 4); angles_rad : (D,); positions_m : (P, 3)
        """
        q = np.asarray(q_ECS_TRF, dtype=float)
        if q.shape != (len(self.model.segments), 4):
            raise InputError(f"live frame must have shape ({len(self.model.segments)}, 4), got {q.shape}")
        if self.heading.needs_raw and (acc is None or gyr is None or mag is None):
            raise InputError("LiveKinematics.step: the calibration's heading method re-fuses the raw data; "
                             "pass acc, gyr and mag with every frame")
        raw = lambda x: None if x is None else np.asarray(x, dtype=float)[None]  # noqa: E731
        t = np.array([self.frames / self.rate_hz if self.rate_hz else float(self.frames)])
        q = self.heading.update(t, q[None], raw(acc), raw(gyr), raw(mag))[0]
        qv, a, p = solve(self.model, q[None])
        self.frames += 1
        return qv[0], a[0], p[0]
