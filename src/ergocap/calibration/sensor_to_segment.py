"""Sensor-to-segment calibration from static poses and functional movements (thesis 2.2.2-2.3.1).

Pipeline:

1. :func:`estimate_vcs` — the heading-free virtual frame from the root IMU (Eq. 3):
   z up (from the fusion's gravity-aligned earth frame, or the accelerometer), x the
   horizontal projection of the IMU axis that the suit file says points forward.
2. :func:`static_pose` — ``q_TRF_BCS = q_ECS_TRF(0*)* ⊗ q_ECS_VCS ⊗ q_VCS_BCS(pose)``
   per segment (Eq. 5, 7, 10), the orientation averaged over the pose window with the
   Markley mean; :func:`mean_static` averages several poses per segment.
3. :func:`functional_axis` + :func:`refine_functional` — joint axes from the
   quaternion derivative (Eq. 11-13) replace axes of the static estimate (Eq. 17-21).

Where the thesis's printed cross products (Eq. 19, 21) would not give a right-handed
frame with the axes it names, the construction here keeps the primary axis exact, makes
the secondary one orthogonal to it (Gram-Schmidt) and completes the frame with a cross
product; see ``docs/calibration.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Iterable, Mapping

import numpy as np

from ..body.model import SEGMENTS, BodyModel
from ..errors import CalibrationError, ConfigError, UsageError
from ..io.recording import InputError, Recording
from ..io.suit import Suit
from ..rotations import (
    angle,
    as_matrix,
    axis_mean,
    conjugate,
    from_axis_angle,
    from_matrix,
    identity,
    markley_mean,
    multiply,
    relative,
    rotate,
    rotation_axes,
    spread_rad,
)
from ..io.suit import ECS_UP
from .artifact import BodyCalibration, SegmentCalibration
from .domain import CalibrationDomain, HeadingSpec, heading_method, prepare, recording_earth, suit_heading, with_joint_axes

__all__ = [
    "POSES",
    "MOVEMENTS",
    "Movement",
    "TABLE5_VARIANTS",
    "estimate_vcs",
    "pose_orientation",
    "static_pose",
    "mean_static",
    "functional_axis",
    "refine_functional",
    "cpose_angle_rad",
    "calibrate",
    "correct_heading",
    "axis_in_segment",
    "functional_warnings",
    "MAX_FUNCTIONAL_CHANGE_DEG",
    "MAX_AXES_DISAGREEMENT_DEG",
    "MAX_SECONDARY_TWIST_DEG",
    "HINGE_MODES",
]

#: A functional calibration that turns a segment frame further than this from its static
#: estimate is reported: either the static pose was not the assumed one or the movement
#: was not about the intended axis (on the bundled data: the hand 36-65°, the forearm 34°).
MAX_FUNCTIONAL_CHANGE_DEG = 20.0
#: The two functional axes of one joint (elbow flexion and pronation, wrist flexion and
#: deviation) should be perpendicular; a larger departure than this is reported.
MAX_AXES_DISAGREEMENT_DEG = 10.0

#: A secondary functional axis (elbow pronation, wrist deviation, ankle inversion) that
#: would turn its segment about the primary axis by more than this, beyond what the static
#: pose says, is not used: the static axis is kept and a warning says so. A clean
#: movement agrees with a neutral pose held by eye to within ~10-15°; the wrist's
#: radio-ulnar deviation of this data set (trial 05) runs 30-36° off it, along the oblique
#: "dart-thrower's" path that couples deviation with flexion, and turning the hand frame
#: that far about the flexion axis puts ~30° into every wrist flexion angle.
MAX_SECONDARY_TWIST_DEG = 20.0

#: How the hinge axis of a ``Movement.parent_axis`` movement (elbow, knee flexion) enters
#: the frames: ``"distal"`` the moving segment's axis (thesis Eq. 18, 20); ``"parent"`` the
#: proximal segment's axis only, carried through the static pose (where the joint is
#: extended and both frames coincide in the pose orientation); ``"movement"`` both, the
#: proximal one seen from the proximal IMU during the movement (needs the two IMUs'
#: relative heading during the functional trial; ``hinge_to_parent=True``).
HINGE_MODES = ("distal", "parent", "movement")

POSES = ("npose", "tpose", "cpose")


@dataclass(frozen=True)
class Movement:
    """A functional calibration movement.

    Attributes
    ----------
    name : str
    segment_kind : str
        Segment whose IMU carries the axis (the distal segment of the joint).
    bcs_axis : int
        Which BCS axis (0 x, 1 y, 2 z) the movement's rotation axis is.
    primary : bool
        Primary axes are kept exact; secondary ones are orthogonalised against the
        primary (thesis Eq. 18-21 build the frame from the primary movement first).
    parent_axis : int or None
        The same physical hinge axis is also an axis of the proximal segment: the elbow
        flexion axis is the humerus's epicondylar (medio-lateral) axis, the knee flexion
        axis the femur's. When set, the proximal segment's BCS takes it too (secondary to
        its static long axis), so both sides of the hinge agree on it.
    hinge : {"distal", "parent"}
        Where a ``parent_axis`` movement's axis goes by default (see
        :data:`HINGE_MODES`). ``"distal"``: the moving segment's own BCS axis (thesis
        Eq. 18, 20). ``"parent"``: only the proximal segment's, carried into its IMU
        frame through the static pose; the distal frame keeps its static rotation about
        its long axis. The elbow is ``"parent"``: the ISB puts the flexion axis in the
        humerus (epicondyles) and builds the forearm from the styloids, which the
        neutral pose (thumbs forward) fixes and the elbow hinge does not.
    """

    name: str
    segment_kind: str
    bcs_axis: int
    primary: bool
    parent_axis: int | None = None
    hinge: str = "distal"


#: Axes in the neutral-pose BCS (x anterior, y left, z up; palms face the thighs):
#: elbow flexion turns about the medio-lateral y, pronation about the long axis z;
#: wrist flexion (palm medial) about the antero-posterior x, deviation about y; knee and
#: ankle flexion about y, ankle inversion about the foot's long axis x.
MOVEMENTS: dict[str, Movement] = {
    m.name: m
    for m in [
        Movement("elbow_flexion", "forearm", 1, True, parent_axis=1, hinge="parent"),
        Movement("elbow_pronation", "forearm", 2, False),
        Movement("wrist_flexion", "hand", 0, True),
        Movement("wrist_deviation", "hand", 1, False),
        Movement("knee_flexion", "shank", 1, True, parent_axis=1),
        Movement("ankle_flexion", "foot", 1, True),
        Movement("ankle_inversion", "foot", 0, False),
    ]
}

#: The thesis's Table 5 calibration procedures: (static poses, functional movements).
TABLE5_VARIANTS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "T": (("tpose",), ()),
    "N": (("npose",), ()),
    "C": (("cpose",), ()),
    "Mean Static": (("tpose", "npose", "cpose"), ()),
    "Elbow": (("tpose",), ("elbow_flexion", "elbow_pronation")),
    "Wrist": (("tpose",), ("wrist_flexion", "wrist_deviation")),
    "Functional 1": (("tpose", "npose", "cpose"), ("elbow_flexion", "elbow_pronation", "wrist_flexion", "wrist_deviation")),
}

_ARM_KINDS = ("shoulder", "upper_arm", "forearm", "hand")


def _window_quats(rec: Recording, col: int, where: str) -> np.ndarray:
    q = rec.quat[:, col]
    ok = np.all(np.isfinite(q), axis=-1)
    if ok.sum() < 3:
        raise CalibrationError(f"{where}: fewer than 3 valid orientation samples in the window")
    return q[ok]


def estimate_vcs(
    recording: Recording,
    suit: Suit,
    use_accelerometer: bool = False,
) -> tuple[np.ndarray, dict]:
    """Virtual frame VCS from the root IMU over a static window (thesis Eq. 3).

    Parameters
    ----------
    recording : Recording
        The static window (already cut).
    suit : Suit
        Names the VCS segment and the forward axis of its IMU case.
    use_accelerometer : bool
        Take "up" from the averaged accelerometer (specific force) instead of the
        fusion's gravity-aligned earth frame.

    Returns
    -------
    q_ECS_VCS : numpy.ndarray, shape (4,)
    quality : dict
        ``spread_deg`` of the averaged orientation, ``forward_tilt_deg`` (how far the
        nominal forward axis is from horizontal), ``up_source``.
    """
    cols = suit.match(recording)
    seg = suit.vcs_segment
    where = f"VCS from segment {seg!r} ({recording.source.get('path', 'trial')})"
    q = _window_quats(recording, cols[seg], where)
    qm = markley_mean(q)
    if use_accelerometer:
        if recording.acc is None:
            raise InputError(f"{where}: use_accelerometer needs accelerometer data in the trial")
        a = recording.acc[:, cols[seg]]
        a = a[np.all(np.isfinite(a), axis=-1) & (np.linalg.norm(a, axis=-1) > 1.0)]
        if len(a) < 3:
            raise CalibrationError(f"{where}: no valid accelerometer samples in the window")
        up = rotate(qm, a.mean(axis=0))
        up = up / np.linalg.norm(up)
        source = "accelerometer"
    else:
        # The vertical of the frame the orientations are in: the suit's convention for a
        # sensor's own fusion, ENU once a heading method re-fused the take.
        e = recording_earth(recording, suit.ecs)
        up = np.array(ECS_UP[e.up])
        source = f"ecs:{e.up}"
    fwd = rotate(qm, suit.vcs_forward_axis)
    h = fwd - np.dot(fwd, up) * up
    tilt = float(np.degrees(np.arcsin(np.clip(abs(np.dot(fwd, up)), 0, 1))))
    if np.linalg.norm(h) < np.sin(np.radians(20)):
        raise ConfigError(
            f"{where}: the forward axis {suit.vcs_forward_axis.tolist()} of the IMU is {tilt:.0f}° from horizontal; "
            "expected the axis that points anteriorly (check vcs.forward_axis in the suit file)"
        )
    x = h / np.linalg.norm(h)
    y = np.cross(up, x)
    R_ECS_VCS = np.stack([x, y, up], axis=-1)
    return from_matrix(R_ECS_VCS), {
        "spread_deg": float(np.degrees(spread_rad(q, qm))),
        "forward_tilt_deg": tilt,
        "up_source": source,
    }


def cpose_angle_rad(body: BodyModel) -> float:
    """Arm angle θ of the C-pose (thesis Eq. 8): ``π − acos(half shoulder width / arm length)``.

    The arm is measured from the shoulder to the centre of the hand (upper arm +
    forearm + half the hand), since the hands touch palm to palm in front of the chest.
    """
    L = body.lengths
    arm = L.upper_arm + L.forearm + 0.5 * L.hand
    return float(np.pi - np.arccos(np.clip(0.5 * L.shoulder_width / arm, -1, 1)))


def pose_orientation(pose: str, segment: str, body: BodyModel | None = None) -> np.ndarray:
    """``q_VCS_BCS`` a segment is assumed to have during a static pose (see docs/conventions.md).

    Parameters
    ----------
    pose : {"npose", "tpose", "cpose"}
    segment : str
    body : BodyModel, optional
        Needed for the C-pose angle.

    Returns
    -------
    numpy.ndarray, shape (4,)
    """
    if pose not in POSES:
        raise UsageError(f"unknown static pose {pose!r}; expected one of {POSES}")
    d = SEGMENTS[segment]
    if pose == "npose" or d.kind not in _ARM_KINDS:
        return identity()
    sgn = -1.0 if d.side == "right" else 1.0
    q = from_axis_angle([1.0, 0, 0], sgn * np.pi / 2)  # arm abducted to horizontal, palm down
    if pose == "cpose":
        if body is None:
            raise InputError("the C-pose needs a body model (segment lengths) for Eq. 8")
        q = multiply(from_axis_angle([0, 0, 1.0], -sgn * cpose_angle_rad(body)), q)
    return q


def static_pose(
    recording: Recording,
    suit: Suit,
    pose: str,
    body: BodyModel | None = None,
    q_ECS_VCS: np.ndarray | None = None,
    use_accelerometer: bool = False,
) -> BodyCalibration:
    """Calibrate every segment from one static pose.

    Parameters
    ----------
    recording : Recording
        The pose window (cut beforehand, e.g. with ``Recording.window``).
    suit : Suit
    pose : {"npose", "tpose", "cpose"}
    body : BodyModel, optional
        Required for the C-pose.
    q_ECS_VCS : numpy.ndarray, optional
        Use this VCS instead of estimating one from this window.
    use_accelerometer : bool
        Passed to :func:`estimate_vcs`.

    Returns
    -------
    BodyCalibration
    """
    cols = suit.match(recording)
    if q_ECS_VCS is None:
        q_ECS_VCS, vq = estimate_vcs(recording, suit, use_accelerometer)
    else:
        vq = {"from": "given"}
    segs: dict[str, SegmentCalibration] = {}
    for seg, col in cols.items():
        where = f"{pose} calibration, segment {seg!r} ({recording.source.get('path', 'trial')})"
        q = _window_quats(recording, col, where)
        qm = markley_mean(q)
        q_TRF_BCS = multiply(multiply(conjugate(qm), q_ECS_VCS), pose_orientation(pose, seg, body))
        segs[seg] = SegmentCalibration(q_TRF_BCS, pose, {"spread_deg": float(np.degrees(spread_rad(q, qm)))})
    src = {
        "kind": "static",
        "pose": pose,
        "trial": str(recording.source.get("path", "")),
        "window_s": [float(recording.time_s[0]), float(recording.time_s[-1])],
        "window_offset_s": float(recording.source.get("window_offset_s", 0.0)),
    }
    return BodyCalibration(
        q_ECS_VCS=q_ECS_VCS,
        segments=segs,
        vcs={"segment": suit.vcs_segment, "forward_axis": suit.vcs_forward_axis.tolist(), "quality": vq},
        sources=[src],
    )


def mean_static(calibrations: Iterable[BodyCalibration]) -> BodyCalibration:
    """Markley mean, per segment, of several static calibrations ("Mean Static", Table 5).

    ``q_TRF_BCS`` lives in the IMU case frame, so poses recorded in separate trials can be
    averaged. The VCS of the first calibration is kept.
    """
    cals = list(calibrations)
    if not cals:
        raise InputError("mean_static needs at least one calibration")
    if len(cals) == 1:
        return cals[0]
    segs: dict[str, SegmentCalibration] = {}
    for seg in cals[0].segments:
        parts = [c.segments[seg] for c in cals if seg in c.segments]
        qs = np.stack([p.q_TRF_BCS for p in parts])
        qm = markley_mean(qs)
        segs[seg] = SegmentCalibration(
            qm,
            "mean(" + ",".join(p.method for p in parts) + ")",
            {
                "spread_deg": float(np.degrees(spread_rad(qs, qm))),
                "poses": {p.method: p.quality for p in parts},
            },
        )
    return BodyCalibration(cals[0].q_ECS_VCS, segs, cals[0].vcs, [s for c in cals for s in c.sources], cals[0].body)


def functional_axis(
    recording: Recording,
    suit: Suit,
    segment: str,
    parent: str | None = None,
    min_range_deg: float = 20.0,
) -> tuple[np.ndarray, dict]:
    """Rotation axis of a functional movement, in the segment IMU's TRF (Eq. 11-13).

    The axis of each step ``q(t)* ⊗ q(t+1)`` is averaged with the scatter-matrix
    eigenvector (Eq. 12-13), each step weighted by its rotation angle and steps slower
    than 20 % of the 95th-percentile speed discarded (they carry mostly noise). When the
    parent segment has an IMU its motion is removed first (the relative orientation
    ``q_TRFp_TRFc``), so the proximal segment need not stay still; without one this is
    the thesis's single-IMU Eq. 11.

    Parameters
    ----------
    recording : Recording
    suit : Suit
    segment : str
        The moving segment.
    parent : str, optional
        The proximal segment of the joint, if it carries an IMU.
    min_range_deg : float
        Reject trials whose relative rotation spans less than this.

    Returns
    -------
    axis : numpy.ndarray, shape (3,)
        Unit axis in the segment's TRF (sign arbitrary).
    quality : dict
        ``planarity``, ``range_deg``, ``n_samples``, ``relative_to``.
    """
    cols = suit.match(recording)
    where = f"functional trial {recording.source.get('path', '')}: segment {segment!r}"
    if segment not in cols:
        raise InputError(f"{where}: the suit has no IMU on this segment")
    q = recording.quat[:, cols[segment]]
    if parent is not None and parent in cols:
        q = relative(recording.quat[:, cols[parent]], q)
    ok = np.all(np.isfinite(q), axis=-1)
    q = q[ok]
    if len(q) < 10:
        raise CalibrationError(f"{where}: fewer than 10 valid samples")
    # Range of motion: largest angle from the mean orientation (robust to where the trial starts).
    rom = float(np.degrees(np.percentile(angle(multiply(conjugate(markley_mean(q)), q)), 98) * 2))
    if rom < min_range_deg:
        raise CalibrationError(
            f"{where}: too little motion ({rom:.1f}° of rotation); expected repeated movements of at least "
            f"{min_range_deg:.0f}° about the joint axis"
        )
    axes, step = rotation_axes(q)
    fast = step > 0.2 * np.percentile(step, 95)
    res = axis_mean(axes[fast], weights=step[fast])
    return res.axis, {
        "planarity": res.planarity,
        "range_deg": rom,
        "n_samples": res.n_samples,
        "relative_to": parent if (parent is not None and parent in cols) else None,
    }


def axis_in_segment(recording: Recording, suit: Suit, segment: str, axis_TRF: np.ndarray, other: str) -> np.ndarray:
    """Express a segment-fixed axis in another IMU's TRF, averaged over a trial.

    ``J_other(t) = q_TRFo_TRFs(t) ⊗ J ⊗ q_TRFo_TRFs(t)*`` at every valid sample, then
    the axis mean (Eq. 12-13). Used to see a hinge axis from the proximal segment, or
    from the root IMU to fix the VCS heading.
    """
    cols = suit.match(recording)
    q = relative(recording.quat[:, cols[other]], recording.quat[:, cols[segment]])
    q = q[np.all(np.isfinite(q), axis=-1)]
    if len(q) < 3:
        raise CalibrationError(f"trial {recording.source.get('path', '')}: too few samples with both {segment!r} and {other!r}")
    return axis_mean(rotate(q, np.broadcast_to(axis_TRF, q.shape[:-1] + (3,))), reference=None).axis


def _joint_parent(segment: str, present: Iterable[str]) -> str | None:
    """The proximal segment of the joint a movement calibrates (if it has an IMU)."""
    p = SEGMENTS[segment].parent
    return p if p in set(present) else None


def refine_functional(
    static: BodyCalibration,
    trials: Mapping[str, Recording],
    suit: Suit,
    min_range_deg: float = 20.0,
    hinge_to_parent: bool = False,
    hinge: str | None = None,
    max_secondary_twist_deg: float | None = MAX_SECONDARY_TWIST_DEG,
) -> BodyCalibration:
    """Replace axes of a static calibration with functional axes (thesis Eq. 17-21).

    Parameters
    ----------
    static : BodyCalibration
        The static estimate; it resolves the sign of every functional axis and supplies
        the axes that no movement gives (e.g. the knee's z, Eq. 20).
    trials : mapping of movement name to Recording
        Keys of :data:`MOVEMENTS`. A movement applies to every side whose segment has an IMU.
    suit : Suit
    min_range_deg : float
        Passed to :func:`functional_axis`.
    hinge_to_parent : bool
        Shorthand for ``hinge="movement"``: the hinge axis of ``Movement.parent_axis``
        movements (elbow, knee flexion) goes to the distal segment and, seen from the
        proximal IMU during the movement, to the proximal one. Right only when the two
        IMUs' relative heading during the functional trial is right (on the bundled data
        the forearm magnetometer is disturbed there: 16 of 30 floors instead of 20).
    hinge : {"distal", "parent", "movement"}, optional
        Overrides every hinge movement's :attr:`Movement.hinge` (:data:`HINGE_MODES`);
        ``"distal"`` everywhere is the thesis's Eq. 18.
    max_secondary_twist_deg : float or None
        :data:`MAX_SECONDARY_TWIST_DEG`; ``None`` keeps every secondary axis.

    Returns
    -------
    BodyCalibration
        A new calibration; untouched segments keep the static result.
    """
    if hinge is not None and hinge not in HINGE_MODES:
        raise UsageError(f"unknown hinge mode {hinge!r}; expected one of {HINGE_MODES}")
    # Per segment and BCS axis: (axis in TRF, movement, quality, trial, primary?, own movement?).
    by_seg: dict[str, dict[int, tuple[np.ndarray, Movement, dict, Recording, bool, bool]]] = {}
    # Axes measured but not used for the segment's frame (kept for the quality checks).
    checks: dict[str, dict[int, tuple[np.ndarray, Movement, dict]]] = {}
    for name, rec in trials.items():
        if name not in MOVEMENTS:
            raise UsageError(f"unknown functional movement {name!r}; expected one of {list(MOVEMENTS)}")
        mv = MOVEMENTS[name]
        targets = [s for s in suit.segments if SEGMENTS[s].kind == mv.segment_kind]
        if not targets:
            raise InputError(f"functional movement {name!r} needs an IMU on a {mv.segment_kind}; the suit has {list(suit.segments)}")
        mode = "movement" if hinge_to_parent else (hinge or mv.hinge)
        for seg in targets:
            parent = _joint_parent(seg, suit.segments)
            ax, q = functional_axis(rec, suit, seg, parent, min_range_deg)
            if mv.parent_axis is None or parent is None or mode in ("distal", "movement"):
                by_seg.setdefault(seg, {})[mv.bcs_axis] = (ax, mv, q, rec, mv.primary, True)
            else:
                checks.setdefault(seg, {})[mv.bcs_axis] = (ax, mv, dict(q, used_for=parent))
            if mv.parent_axis is None or parent is None or mode == "distal":
                continue
            if mode == "movement":
                ax_p = axis_in_segment(rec, suit, seg, ax, parent)
                qp = dict(q, seen_from=seg)
            else:
                # In the static pose the joint is extended and both segments hold the same
                # pose orientation, so the axis has the same BCS coordinates in both frames:
                # v_TRFp = R_TRFp_BCSp · R_TRFc_BCSc^T · v_TRFc. No heading during the
                # movement is needed (the relative-motion axis in the distal TRF does not
                # depend on it while the proximal segment is still).
                ax_p = rotate(static.segments[parent].q_TRF_BCS, rotate(conjugate(static.segments[seg].q_TRF_BCS), ax))
                qp = dict(q, seen_from=seg, through="static pose")
            # Movements of the segment itself take precedence over a hinge seen from below.
            by_seg.setdefault(parent, {}).setdefault(mv.parent_axis, (ax_p, mv, qp, rec, False, False))
    segs = dict(static.segments)
    sources = list(static.sources)
    for seg in set(by_seg) | set(checks):
        found = by_seg.get(seg, {})
        base = static.segments[seg]
        R = as_matrix(base.q_TRF_BCS)  # columns: BCS axes in TRF
        cols = [R[:, i].copy() for i in range(3)]
        quality: dict = {"static": base.quality}
        new = {}
        for k, (ax, mv, q, rec, _, _) in found.items():
            ax = ax if np.dot(ax, cols[k]) >= 0 else -ax  # sign from the static estimate (2.3.1)
            quality[mv.name] = dict(q, axis_vs_static_deg=_angle_deg(ax, cols[k]))
            new[k] = ax / np.linalg.norm(ax)
            sources.append({"kind": "functional", "movement": mv.name, "segment": seg, "trial": str(rec.source.get("path", ""))})
        for k, (ax, mv, q) in checks.get(seg, {}).items():
            ax = ax if np.dot(ax, cols[k]) >= 0 else -ax
            quality[mv.name] = dict(q, axis_vs_static_deg=_angle_deg(ax, cols[k]))
            new.setdefault(-1 - k, ax / np.linalg.norm(ax))  # negative key: a check-only axis
        if not found:
            segs[seg] = SegmentCalibration(base.q_TRF_BCS, base.method, quality)
            _axes_angle(quality, new)
            continue
        prim = [k for k, v in found.items() if v[4]]
        if prim:
            p = prim[0]
            a_p = new[p]
        else:
            # No primary movement: the long axis, from the movement about it if there is one
            # (forearm pronation), else from the static pose (a hinge seen from below).
            p = 2
            a_p = new[2] if 2 in found else cols[2]
        rest = [k for k in found if k != p]
        if rest:
            s = rest[0]
            sec = new[s]
            own = found[s][5]
            if own and max_secondary_twist_deg is not None:
                # The rotation about the primary axis that this movement asks for beyond the static pose.
                twist = _twist_deg(a_p, sec, cols[s])
                quality[found[s][1].name]["twist_vs_static_deg"] = twist
                if twist > max_secondary_twist_deg:
                    quality["secondary_rejected"] = {"movement": found[s][1].name, "twist_deg": twist,
                                                     "max_deg": float(max_secondary_twist_deg)}
                    sec = cols[s]
        else:
            # One movement: the static estimate supplies the long axis (z), or x if z is the movement's.
            s = 2 if p != 2 else 0
            sec = cols[s]
        _axes_angle(quality, new)
        sec = sec - np.dot(sec, a_p) * a_p
        if np.linalg.norm(sec) < 1e-3:
            raise CalibrationError(f"functional calibration of {seg!r}: the two axes are parallel")
        sec = sec / np.linalg.norm(sec)
        t = 3 - p - s
        M = np.zeros((3, 3))
        M[:, p], M[:, s] = a_p, sec
        # Complete a right-handed frame: column t = column (t+1) × column (t+2).
        M[:, t] = np.cross(M[:, (t + 1) % 3], M[:, (t + 2) % 3])
        q_new = from_matrix(M)
        quality["change_deg"] = float(np.degrees(angle(relative(base.q_TRF_BCS, q_new))))
        # The method names the movements whose axes the frame is built from (a rejected
        # secondary axis is left out; quality["secondary_rejected"] says why).
        rejected = quality.get("secondary_rejected", {}).get("movement")
        order = [k for k in sorted(found, key=lambda k: (k != p, k)) if found[k][1].name != rejected]
        segs[seg] = SegmentCalibration(q_new, base.method + "+" + "+".join(found[k][1].name for k in order), quality)
    return BodyCalibration(static.q_ECS_VCS, segs, static.vcs, sources, static.body)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1))))


def _twist_deg(a_p: np.ndarray, sec: np.ndarray, sec_static: np.ndarray) -> float:
    """Angle about the unit axis ``a_p`` between two directions, each projected off it."""
    u = sec - np.dot(sec, a_p) * a_p
    v = sec_static - np.dot(sec_static, a_p) * a_p
    return _angle_deg(u, v)


def _axes_angle(quality: dict, axes: Mapping[int, np.ndarray]) -> None:
    """Record the angle between the two functional axes of a joint measured on one segment."""
    if len(axes) == 2:
        a, b = axes.values()
        quality["axes_angle_deg"] = float(np.degrees(np.arccos(np.clip(abs(np.dot(a, b)), 0, 1))))


def correct_heading(
    cal: BodyCalibration, pose: str, ml_axes_TRF: Iterable[tuple[str, np.ndarray]], body: BodyModel | None = None
) -> BodyCalibration:
    """Turn the VCS about the vertical so that medio-lateral functional axes point along y.

    The VCS heading of Eq. 3 relies on the root IMU's yaw on the body being known. When
    it is not, a movement about a medio-lateral axis (elbow, knee or ankle flexion)
    measures it: the axis, seen in the static segment frame, should lie along y. The
    heading error δ (circular mean over the sides) is removed from the VCS and from every
    segment of this pose: ``q_TRF_BCS' = q_TRF_BCS ⊗ pose* ⊗ Rz(δ) ⊗ pose``.

    Parameters
    ----------
    cal : BodyCalibration
        A single-pose static calibration.
    pose : str
        The pose it came from.
    ml_axes_TRF : iterable of (segment, axis (3,))
        Functional medio-lateral axes, each in the TRF of the named segment (sign arbitrary).
    body : BodyModel, optional
        Needed for the C-pose.

    Returns
    -------
    BodyCalibration
    """
    angles = []
    for seg, J in ml_axes_TRF:
        v = rotate(multiply(pose_orientation(pose, seg, body), conjugate(cal.segments[seg].q_TRF_BCS)), J)
        v = v if v[1] >= 0 else -v  # the axis sign is arbitrary: take the left-pointing one
        angles.append(np.arctan2(v[1], v[0]) - np.pi / 2)
    delta = float(np.arctan2(np.mean(np.sin(angles)), np.mean(np.cos(angles))))
    rz = from_axis_angle([0, 0, 1.0], delta)
    segs = {}
    for seg, sc in cal.segments.items():
        p = pose_orientation(pose, seg, body)
        q = multiply(multiply(multiply(sc.q_TRF_BCS, conjugate(p)), rz), p)
        segs[seg] = SegmentCalibration(q, sc.method, dict(sc.quality))
    vcs = dict(cal.vcs)
    vcs["quality"] = dict(vcs.get("quality", {}), heading_correction_deg=float(np.degrees(delta)))
    return BodyCalibration(multiply(cal.q_ECS_VCS, rz), segs, vcs, cal.sources, cal.body)


def calibrate(
    suit: Suit,
    static_trials: Mapping[str, Recording],
    functional_trials: Mapping[str, Recording] | None = None,
    body: BodyModel | None = None,
    use_accelerometer: bool = False,
    min_range_deg: float = 20.0,
    hinge_to_parent: bool = False,
    heading: HeadingSpec | str | None = None,
    hinge: str | None = None,
    max_secondary_twist_deg: float | None = MAX_SECONDARY_TWIST_DEG,
) -> BodyCalibration:
    """Full calibration: static poses (Markley mean if several), then functional axes.

    Every trial first gets the heading treatment (``heading``, default the suit's
    ``heading_alignment``; :mod:`ergocap.calibration.domain`), and the artifact records
    it with the trials' earth frame, sensors and rate (:attr:`BodyCalibration.domain`):
    kinematics gives every later take the same treatment, or refuses.

    Parameters
    ----------
    suit : Suit
    static_trials : mapping of pose name to Recording
        Windows of the static poses; the VCS comes from the first one.
    functional_trials : mapping of movement name to Recording, optional
    body : BodyModel, optional
        Needed for the C-pose; its anthropometry is recorded in the artifact.
    use_accelerometer : bool
    min_range_deg : float
    hinge_to_parent : bool
        See :func:`refine_functional`.
    heading : HeadingSpec or str, optional
        Heading method (and parameters) for every trial; default the suit's.
    hinge, max_secondary_twist_deg
        See :func:`refine_functional`.

    Returns
    -------
    BodyCalibration
    """
    if not static_trials:
        raise InputError("a body calibration needs at least one static pose (npose, tpose or cpose)")
    spec = suit_heading(suit, heading)
    static_trials = {k: _prepared(r, spec, suit) for k, r in static_trials.items()}
    functional_trials = {k: _prepared(r, spec, suit) for k, r in (functional_trials or {}).items()}
    # Each pose gets the VCS of its own trial: separate recordings need not share the
    # fusion's heading, while q_TRF_BCS (in the IMU case frame) does not depend on it.
    cals = [static_pose(rec, suit, pose, body, None, use_accelerometer) for pose, rec in static_trials.items()]
    if suit.vcs_heading is not None:
        mv = suit.vcs_heading
        if not functional_trials or mv not in functional_trials:
            raise InputError(
                f"suit {suit.path or suit.name}: vcs.heading = {mv!r} needs a functional trial of that movement"
            )
        # The hinge axis is seen from the root IMU *during the movement*, so the heading
        # comes from how the subject moved relative to the trunk (or pelvis), not from the
        # limb's rotation while it hung in the static pose.
        rec, root = functional_trials[mv], suit.vcs_segment
        axes = []
        for seg in (s for s in suit.segments if SEGMENTS[s].kind == MOVEMENTS[mv].segment_kind):
            J = functional_axis(rec, suit, seg, _joint_parent(seg, suit.segments), min_range_deg)[0]
            axes.append((root, axis_in_segment(rec, suit, seg, J, root)))
        cals = [correct_heading(c, pose, axes, body) for c, pose in zip(cals, static_trials)]
    cal = mean_static(cals)
    if functional_trials:
        cal = refine_functional(cal, functional_trials, suit, min_range_deg, hinge_to_parent, hinge, max_secondary_twist_deg)
        cal.warnings = functional_warnings(cal)
    if body is not None:
        cal.body = {"height_m": body.lengths.height_m, "model": body.lengths.model, "lengths_m": dict(body.overrides_m)}
    cal.domain = _domain(spec, suit, [*static_trials.values(), *functional_trials.values()])
    # A constraints heading method needs this calibration's joint axes for every later take.
    cal.domain = replace(cal.domain, heading=with_joint_axes(spec, cal, list(suit.segments)))
    return cal


def _prepared(rec: Recording, spec: HeadingSpec, suit: Suit) -> Recording:
    """A calibration trial in the heading method's frame.

    A heading method runs over a whole take from its start (VQF needs seconds to settle):
    a window cut before the treatment is refused, one cut after it is used as it is.
    """
    target = heading_method(spec.method).earth(suit.ecs, spec.params, suit)
    if "window_s" in rec.source and spec.method != "none" and recording_earth(rec, suit.ecs) != target:
        raise CalibrationError(
            f"{rec.source.get('path', 'trial')}: a window of a take that heading method {spec.method!r} has not "
            "treated; prepare the whole take first (ergocap.calibration.domain.prepare, or ergocap.pipeline.Pipeline."
            "calibrate, which does) and cut the window after"
        )
    out, _ = prepare(rec, spec, suit)
    return out


def _domain(spec: HeadingSpec, suit: Suit, trials: list[Recording]) -> CalibrationDomain:
    """What the calibration applies to, from its (prepared) trials; they must share one frame."""
    earths = {recording_earth(r, suit.ecs) for r in trials}
    if len(earths) > 1:
        raise CalibrationError("calibration trials are in different earth frames: "
                         + "; ".join(sorted(e.describe() for e in earths)))
    first = trials[0]
    try:
        cols = suit.match(first)
        ids = {seg: first.sensor_ids[c] for seg, c in cols.items()}
    except InputError:
        ids = {}
    return CalibrationDomain(earths.pop(), spec, "TRF", ids, float(first.rate_hz), first.source.get("format"))


def functional_warnings(
    cal: BodyCalibration,
    max_change_deg: float = MAX_FUNCTIONAL_CHANGE_DEG,
    max_disagreement_deg: float = MAX_AXES_DISAGREEMENT_DEG,
) -> list[str]:
    """Doubts about a functional calibration, in words (recorded in ``BodyCalibration.warnings``).

    A segment frame that the functional axes turned far from the static result, two
    functional movements of one joint whose axes are not perpendicular (each says the
    other was not a clean movement about its own axis), and a secondary axis left out
    because it disagreed with the static pose (:data:`MAX_SECONDARY_TWIST_DEG`).
    """
    out = []
    for seg, sc in cal.segments.items():
        q = sc.quality
        mvs = [k for k, v in q.items() if isinstance(v, dict) and "planarity" in v]
        if not mvs:
            continue
        change = q.get("change_deg")
        below = [k for k in mvs if "through" in q[k]]
        if below and change is not None and change > max_change_deg:
            # A hinge carried up from the distal segment: the static pose cannot fix this
            # rotation (the hanging arm's axial rotation), so it is news, not a fault.
            out.append(f"{seg}: the {' and '.join(below)} axis turns the segment frame {change:.1f}° about its long axis "
                       "from the static pose (the segment's axial rotation in the static pose, which the pose does not "
                       "control); the hinge axis is used")
        elif change is not None and change > max_change_deg:
            detail = ", ".join(f"{k} axis {q[k].get('axis_vs_static_deg', float('nan')):.0f}° from the static one" for k in mvs)
            out.append(f"{seg}: the functional axes turn the segment frame {change:.1f}° from the static pose ({detail}); "
                       "check that the static pose was held as assumed and the movements were about one axis")
        aa = q.get("axes_angle_deg")
        if aa is not None and abs(90.0 - aa) > max_disagreement_deg:
            out.append(f"{seg}: the {' and '.join(mvs)} axes are {aa:.1f}° apart, not perpendicular: "
                       "the two functional movements of this joint disagree")
        rej = q.get("secondary_rejected")
        if rej:
            out.append(f"{seg}: the {rej['movement']} axis would turn the segment frame {rej['twist_deg']:.1f}° about the "
                       f"primary axis from the static pose (more than {rej['max_deg']:.0f}°): not used, the static pose's "
                       "axis is kept (a movement off its anatomical plane, e.g. wrist deviation along the oblique "
                       "dart-thrower's path)")
    return out
