"""Optical ground truth: ISB segment frames from markers, mapped onto the ergocap BCS.

Segment frames follow Wu et al. (2005, J. Biomech. 38(5), 981-992), each defined in
the ISB anatomical position (standing, arms hanging, **palms forward**), with
X anterior, Y proximal (up), Z to the subject's right:

* thorax (``chest``): origin IJ; Y from mid(PX, T8) to mid(IJ, C7); Z normal to the
  plane (IJ, C7, mid(PX, T8)) pointing right; X = Y × Z.
* humerus (``<side>_upper_arm``, option 1): origin GHJC; Y from mid(EL, EM) to GHJC;
  X normal to the plane (GHJC, EL, EM) pointing forward; Z = X × Y.
* forearm (``<side>_forearm``): origin US; Y from US to mid(EL, EM); X normal to the
  plane (US, RS, mid(EL, EM)) pointing forward (palmar in supination); Z = X × Y.
* hand (``<side>_hand``, built like the forearm since Wu 2005 gives no MCP-marker
  frame): origin MCP3; Y from MCP3 to mid(US, RS); X normal to the plane
  (MCP2, MCP5, mid(US, RS)) pointing palmar; Z = X × Y.

The ergocap BCS (``docs/conventions.md``) is x anterior, y left, z up in the **neutral**
pose (palms facing the thighs, thumbs forward). Thorax and humerus keep their
directions between the two poses, so ``x = X, y = -Z, z = Y``. The forearm and hand
are pronated by 90° in the neutral pose: for the right arm the radial side (ISB +Z)
points forward and the palm (ISB +X) faces medially (left), so ``x = Z, y = X, z = Y``;
for the left arm ``x = -Z, y = -X, z = Y``. These mappings are checked on the N-pose
trial by :func:`neutral_pose_report` (all frames nearly parallel).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

from ..io.recording import MarkerRecording
from ..rotations import angle, conjugate, from_matrix, markley_mean, multiply
from ..kinematics.angles import joint_angles

__all__ = [
    "ISB_TO_BCS",
    "OpticalSegments",
    "isb_frames",
    "segment_orientations",
    "optical_joint_angles",
    "neutral_pose_report",
    "JOINT_CHAIN",
]

Array = NDArray[np.float64]

#: Columns: the BCS axes (x, y, z) expressed in the ISB segment frame, ``R_ISB_BCS``,
#: per (segment kind, side). ``R_GCS_BCS = R_GCS_ISB @ R_ISB_BCS``.
ISB_TO_BCS: dict[tuple[str, str], Array] = {
    # x = X, y = -Z, z = Y
    ("chest", ""): np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    ("upper_arm", "right"): np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    ("upper_arm", "left"): np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    # right: x = Z, y = X, z = Y
    ("forearm", "right"): np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),
    ("hand", "right"): np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),
    # left: x = -Z, y = -X, z = Y
    ("forearm", "left"): np.array([[0.0, -1, 0], [0, 0, 1], [-1, 0, 0]]),
    ("hand", "left"): np.array([[0.0, -1, 0], [0, 0, 1], [-1, 0, 0]]),
}

#: Joints measured optically: (joint, parent segment kind, child segment kind).
JOINT_CHAIN: tuple[tuple[str, str, str], ...] = (
    ("shoulder", "chest", "upper_arm"),
    ("elbow", "upper_arm", "forearm"),
    ("wrist", "forearm", "hand"),
)


def _unit(v: Array) -> Array:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _frame_from_y_and_right(y: Array, right: Array) -> Array:
    """``R_GCS_ISB`` (N, 3, 3) from a proximal axis and a vector pointing to the subject's right.

    ``right`` lies in the defining plane together with ``y``; X is the plane normal
    ``Y × right`` (anterior), Z = X × Y.
    """
    Y = _unit(y)
    X = _unit(np.cross(Y, right))
    Z = np.cross(X, Y)
    return np.stack([X, Y, Z], axis=-1)


def isb_frames(markers: MarkerRecording, side: str = "right") -> dict[str, Array]:
    """ISB segment frames ``R_GCS_ISB`` of thorax, humerus, forearm and hand.

    Parameters
    ----------
    markers : MarkerRecording
        Needs IJ, C7, T8, PX, GHJC, EL, EM, US, RS, MCP2, MCP3, MCP5 (Wu 2005 names).
    side : {"right", "left"}
        Arm the limb markers are on.

    Returns
    -------
    dict of str to numpy.ndarray, shape (N, 3, 3)
        Keyed by ergocap segment name (``chest``, ``<side>_upper_arm``,
        ``<side>_forearm``, ``<side>_hand``); columns are the ISB X, Y, Z axes in the
        lab frame. NaN where a marker needed by that frame is missing.
    """
    if side not in ("right", "left"):
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")
    m = markers.marker
    s = 1.0 if side == "right" else -1.0  # lateral-minus-medial points right on the right arm
    ij, c7, t8, px = m("IJ"), m("C7"), m("T8"), m("PX")
    gh, el, em = m("GHJC"), m("EL"), m("EM")
    us, rs = m("US"), m("RS")
    mcp2, mcp3, mcp5 = m("MCP2"), m("MCP3"), m("MCP5")

    low = 0.5 * (px + t8)
    up = 0.5 * (ij + c7)
    yt = up - low
    # Z normal to plane (IJ, C7, low): (IJ - C7) ≈ +X, Y in plane, X × Y = Z.
    zt = _unit(np.cross(ij - c7, yt))
    Yt = _unit(yt)
    Xt = np.cross(Yt, zt)
    thorax = np.stack([Xt, Yt, np.cross(Xt, Yt)], axis=-1)

    emid = 0.5 * (el + em)
    humerus = _frame_from_y_and_right(gh - emid, s * (el - em))
    forearm = _frame_from_y_and_right(emid - us, s * (rs - us))
    wmid = 0.5 * (us + rs)
    hand = _frame_from_y_and_right(wmid - mcp3, s * (mcp2 - mcp5))
    return {"chest": thorax, f"{side}_upper_arm": humerus, f"{side}_forearm": forearm, f"{side}_hand": hand}


@dataclass
class OpticalSegments:
    """Segment orientations measured optically, in the ergocap BCS convention.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    rate_hz : float
    side : str
    q_GCS_BCS : dict of str to numpy.ndarray, shape (N, 4)
        Orientation of each segment's BCS in the lab frame; NaN where markers are missing.
    source : dict
    """

    time_s: Array
    rate_hz: float
    side: str
    q_GCS_BCS: dict[str, Array]
    source: dict = field(default_factory=dict)

    def segment(self, kind: str) -> Array:
        """Orientation of a segment by kind (``chest``, ``upper_arm``, ``forearm``, ``hand``)."""
        name = kind if kind == "chest" else f"{self.side}_{kind}"
        return self.q_GCS_BCS[name]


def segment_orientations(
    markers: MarkerRecording, side: str = "right", mapping: Mapping[tuple[str, str], Array] | None = None
) -> OpticalSegments:
    """Optical ``q_GCS_BCS`` of thorax, upper arm, forearm and hand.

    Parameters
    ----------
    markers : MarkerRecording
    side : {"right", "left"}
    mapping : mapping, optional
        ``R_ISB_BCS`` per (segment kind, side); :data:`ISB_TO_BCS` by default.

    Returns
    -------
    OpticalSegments
    """
    mp = ISB_TO_BCS if mapping is None else mapping
    frames = isb_frames(markers, side)
    out: dict[str, Array] = {}
    for name, R in frames.items():
        kind = "chest" if name == "chest" else name.split("_", 1)[1]
        key = (kind, "" if kind == "chest" else side)
        Rb = R @ mp[key]
        ok = np.all(np.isfinite(Rb), axis=(-2, -1))
        q = np.full(Rb.shape[:-2] + (4,), np.nan)
        if ok.any():
            q[ok] = from_matrix(Rb[ok])
        out[name] = _continuous(q)
    return OpticalSegments(
        time_s=np.asarray(markers.time_s, dtype=float), rate_hz=float(markers.rate_hz), side=side,
        q_GCS_BCS=out, source=dict(markers.source),
    )


def _continuous(q: Array) -> Array:
    """Flip quaternion signs so consecutive finite samples are in the same hemisphere."""
    q = q.copy()
    prev = None
    for i in range(len(q)):
        if not np.all(np.isfinite(q[i])):
            continue
        if prev is not None and np.dot(q[i], prev) < 0:
            q[i] = -q[i]
        prev = q[i]
    return q


def joint_rotation(segments: OpticalSegments, parent_kind: str, child_kind: str) -> Array:
    """``q_BCSp_BCSc = q_GCS_BCSp* ⊗ q_GCS_BCSc`` (N, 4), NaN where either is missing."""
    return multiply(conjugate(segments.segment(parent_kind)), segments.segment(child_kind))


def optical_joint_angles(segments: OpticalSegments) -> dict[str, Array]:
    """Shoulder, elbow and wrist angles from optical segment orientations.

    Uses the same decomposition as the IMU side (``ergocap.kinematics.angles.joint_angles``).

    Parameters
    ----------
    segments : OpticalSegments

    Returns
    -------
    dict of str to numpy.ndarray, shape (N,)
        Radians, keyed ``<side>_<joint>_<dof>`` (``right_elbow_flexion``); NaN where
        markers are missing.
    """
    out: dict[str, Array] = {}
    for joint, p, c in JOINT_CHAIN:
        q = joint_rotation(segments, p, c)
        ok = np.all(np.isfinite(q), axis=-1)
        ang = {}
        if ok.any():
            ang = joint_angles(q[ok], joint, segments.side)
        for dof, v in ang.items():
            full = np.full(len(q), np.nan)
            full[ok] = v
            out[f"{segments.side}_{joint}_{dof}"] = full
    return out


def neutral_pose_report(segments: OpticalSegments) -> dict[str, float]:
    """Mean orientation differences between segment frames over a (static) neutral-pose take.

    In the neutral pose every BCS is parallel, so every pairwise angle should be small
    (a few degrees: how well the subject matched the pose and the marker placement).

    Parameters
    ----------
    segments : OpticalSegments

    Returns
    -------
    dict of str to float
        ``"<a>|<b>"`` → angle in radians between the time-averaged orientations of
        segments a and b.
    """
    names = list(segments.q_GCS_BCS)
    means = {n: markley_mean(segments.q_GCS_BCS[n]) for n in names}
    out: dict[str, float] = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            out[f"{a}|{b}"] = float(angle(multiply(conjugate(means[a]), means[b])))
    return out
