"""Virtual markers fixed in the segment frames (thesis 3.3.2), written as TRC and C3D.

The thesis drove its AnyBody model from the IMU skeleton through virtual markers placed
on the BVH skeleton at anatomical points, solved by least squares on marker distances.
ergocap does the same with a documented set: the 39 markers of Vicon's Plug-in-Gait full
body (head 4, trunk 5, each arm 7, pelvis 4, each leg 6) plus 8 that make every segment
determinate for an inverse-kinematics solver (medial knee and ankle, medial elbow, fifth
metatarsal head, each side): **47 markers** (:data:`MARKERS`, tabled in ``docs/exports.md``).
A suit carries the markers of its segments; head and acromion markers ride on the chest
when the suit has no head or shoulder IMU, and a limb without IMUs carries none.

Each marker rides on one segment and sits at a fixed offset from an anchor point of that
segment (a joint centre: ``right_knee`` for the knee markers …), given in the segment's
neutral axes (anterior, lateral, up) as a fraction of the stature, so the set scales with
the subject. It follows its segment rigidly: ``p(t) = o_s(t) + R_VCS_BCS,s(t) · (a_s − o_s + d)``
with ``o_s`` the segment origin (Eq. 16), ``a_s`` the anchor and ``d`` the offset, all in
the neutral pose.

Positions are in VCS axes with the floor at z = 0 (the root origin at its standing
height, :func:`~ergocap.export.skeleton.standing_height_m`; ergocap estimates no
translation, so the root does not travel). Files:

- TRC (OpenSim, AnyBody): millimetres, OpenSim's ground axes by default (x anterior,
  y up, z right: ``axes="opensim"``) so OpenSim's marker IK takes it as it is;
  ``axes="vcs"`` keeps VCS (z up).
- C3D (``ezc3d``): millimetres, VCS axes by default (z up, as most C3D software expects);
  gaps as C3D invalid points (residual −1).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import BodyModel, build_body_model
from ..errors import InputError, UsageError
from ..rotations import rotate
from ..segments import FULL_SUIT, SEGMENTS
from .model_motion import R_G_VCS
from .skeleton import neutral_origins, standing_height_m

__all__ = ["MarkerDef", "MARKERS", "MarkerSkeleton", "ergocap_skeleton", "VirtualMarkers", "virtual_markers", "write_trc",
           "write_c3d", "AXES"]

Array = NDArray[np.float64]

#: Output axes: VCS itself, or OpenSim's ground (x anterior, y up, z right).
AXES = {"vcs": np.eye(3), "opensim": R_G_VCS}


@dataclass(frozen=True)
class MarkerDef:
    """One virtual marker.

    Attributes
    ----------
    name : str
        Plug-in-Gait label (``RKNE``).
    segment : str
        ergocap segment it rides on.
    anchor : str
        A joint point of that segment (its origin or end), e.g. ``right_knee``.
    offset : tuple of float
        From the anchor, in the segment's neutral axes: (anterior, lateral, up), as a
        fraction of the stature (lateral is the subject's right for right-side markers,
        left for left-side ones and for midline markers).
    description : str
    side : str
        ``"right"``, ``"left"`` or ``""``: which way "lateral" points.
    """

    name: str
    segment: str
    anchor: str
    offset: tuple[float, float, float]
    description: str
    side: str = ""

    def offset_bcs(self) -> Array:
        """The offset in neutral BCS axes (x anterior, y left, z up), fraction of stature."""
        a, lat, up = self.offset
        return np.array([a, -lat if self.side == "right" else lat, up])


def _bilateral(name: str, kind: str, anchor: str, offset: tuple[float, float, float], desc: str) -> list[MarkerDef]:
    """The left and right marker (``L…``, ``R…``) on a limb segment, or on a midline one (pelvis, head)."""
    out = []
    for side, s in (("left", "L"), ("right", "R")):
        seg = kind if kind in SEGMENTS and not SEGMENTS[kind].side else f"{side}_{kind}"
        out.append(MarkerDef(f"{s}{name}", seg, anchor.format(side=side), offset, desc, side))
    return out


# Offsets are fractions of stature H (for H = 1.75 m, 0.01 = 17.5 mm), placed from typical
# adult anatomy relative to the joint centres ergocap models. Order: head, trunk, arms, pelvis, legs.
MARKERS: tuple[MarkerDef, ...] = tuple(
    [
        *_bilateral("FHD", "head", "neck", (0.050, 0.030, 0.105), "front head (above the temple)"),
        *_bilateral("BHD", "head", "neck", (-0.060, 0.030, 0.095), "back head (same plane as the front markers)"),
        MarkerDef("C7", "chest", "neck", (-0.045, 0.0, 0.010), "spinous process of C7"),
        MarkerDef("T10", "chest", "lumbar", (-0.065, 0.0, 0.120), "spinous process of T10"),
        MarkerDef("CLAV", "chest", "neck", (0.035, 0.0, -0.012), "jugular notch of the sternum"),
        MarkerDef("STRN", "chest", "neck", (0.065, 0.0, -0.110), "xiphoid process of the sternum"),
        MarkerDef("RBAK", "chest", "neck", (-0.060, 0.045, -0.070), "right scapula (asymmetric, to tell left from right)", "right"),
        *_bilateral("SHO", "shoulder", "{side}_shoulder", (0.0, 0.012, 0.025), "acromio-clavicular joint"),
        *_bilateral("UPA", "upper_arm", "{side}_shoulder", (-0.010, 0.030, -0.095), "lateral upper arm (between SHO and ELB)"),
        *_bilateral("ELB", "upper_arm", "{side}_elbow", (0.0, 0.022, 0.0), "lateral epicondyle of the humerus"),
        *_bilateral("ELM", "upper_arm", "{side}_elbow", (0.0, -0.022, 0.0), "medial epicondyle of the humerus (added)"),
        *_bilateral("FRM", "forearm", "{side}_elbow", (-0.018, 0.015, -0.085), "forearm, dorsal side (between ELB and the wrist)"),
        *_bilateral("WRA", "forearm", "{side}_wrist", (0.016, 0.0, 0.0), "radial styloid (thumb side of the wrist bar)"),
        *_bilateral("WRB", "forearm", "{side}_wrist", (-0.016, 0.0, 0.0), "ulnar styloid (little-finger side of the wrist bar)"),
        *_bilateral("FIN", "hand", "{side}_wrist", (0.015, 0.012, -0.045), "dorsum of the hand at the second metacarpal head"),
        *_bilateral("ASI", "pelvis", "{side}_hip", (0.035, 0.005, 0.045), "anterior superior iliac spine"),
        *_bilateral("PSI", "pelvis", "{side}_hip", (-0.080, -0.030, 0.055), "posterior superior iliac spine"),
        *_bilateral("THI", "thigh", "{side}_hip", (0.0, 0.045, -0.150), "lateral thigh (lower third)"),
        *_bilateral("KNE", "thigh", "{side}_knee", (0.0, 0.028, 0.0), "lateral femoral epicondyle"),
        *_bilateral("KNM", "thigh", "{side}_knee", (0.0, -0.028, 0.0), "medial femoral epicondyle (added)"),
        *_bilateral("TIB", "shank", "{side}_knee", (0.0, 0.040, -0.150), "lateral shank (lower third)"),
        *_bilateral("ANK", "shank", "{side}_ankle", (0.0, 0.020, 0.0), "lateral malleolus"),
        *_bilateral("MED", "shank", "{side}_ankle", (0.003, -0.020, 0.005), "medial malleolus (added)"),
        *_bilateral("HEE", "foot", "{side}_ankle", (-0.040, 0.0, -0.025), "calcaneus, same height as the toe marker"),
        *_bilateral("TOE", "foot", "{side}_ankle", (0.085, 0.0, -0.025), "second metatarsal head"),
        *_bilateral("5MT", "foot", "{side}_ankle", (0.070, 0.025, -0.030), "fifth metatarsal head (added)"),
    ]
)


@dataclass
class VirtualMarkers:
    """Marker trajectories of a take.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    names : tuple of str
    positions_m : numpy.ndarray, shape (N, M, 3)
        In VCS, metres, floor at z = 0.
    carriers : tuple of str
        The segment each marker rides on (after falling back to an ancestor).
    defs : tuple of MarkerDef
    """

    time_s: Array
    names: tuple[str, ...]
    positions_m: Array
    carriers: tuple[str, ...]
    defs: tuple[MarkerDef, ...]

    @property
    def rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.time_s))) if self.time_s.size > 1 else 1.0


#: Segments whose markers ride on the parent when the suit has no IMU on them: the head
#: (on the chest) and the shoulder girdle (the acromion on the chest). A limb without an
#: IMU carries no markers (gluing them to the trunk would show motion that was not measured).
_RIGID_WITH_PARENT = ("head", "shoulder")


def _anchor_neutral(body: BodyModel, anchor: str, origins: dict[str, Array]) -> Array | None:
    for p in body.points:
        if p.name == anchor:
            return origins[p.segment] + np.asarray(p.offset_m, dtype=float)
    return None


@dataclass(frozen=True)
class MarkerSkeleton:
    """The neutral geometry the markers ride on.

    Attributes
    ----------
    name : str
        ``"ergocap"`` for ergocap's own skeleton, else the model it was shaped on.
    parents : dict of str to (str or None)
        The segment tree (the body's effective parents).
    origins : dict of str to numpy.ndarray
        Each segment's origin (joint centre) in the neutral pose, VCS, the root's at 0.
    layout : tuple of (MarkerDef, str, numpy.ndarray)
        Each marker, the segment carrying it and its neutral position (VCS).
    root_m : numpy.ndarray
        Where the root origin stands (VCS axes): ``(0, 0, standing height)`` for
        ergocap's skeleton (floor at z = 0), the model's root position in its N-pose for a
        model-shaped one (so a model fixed to the ground, like Arm26, sees its markers
        where it stands).
    """

    name: str
    parents: dict[str, str | None]
    origins: dict[str, Array]
    layout: tuple[tuple[MarkerDef, str, Array], ...]
    root_m: Array


def ergocap_skeleton(body: BodyModel, defs: Sequence[MarkerDef] = MARKERS) -> MarkerSkeleton:
    """ergocap's skeleton (Eq. 16 geometry) with the markers ``body`` can carry (the rest left out)."""
    full = build_body_model(FULL_SUIT, body.lengths.height_m, body.lengths.model, dict(body.overrides_m))
    o_full = neutral_origins(full)
    o = neutral_origins(body)
    root_shift = o_full[body.root]  # the body's VCS origin is its root's origin
    H = body.lengths.height_m
    lay = []
    for d in defs:
        carrier: str | None = d.segment
        while carrier is not None and carrier not in body.segments and SEGMENTS[carrier].kind in _RIGID_WITH_PARENT:
            carrier = SEGMENTS[carrier].parent
        if carrier is None or carrier not in body.segments:
            continue
        a = _anchor_neutral(full, d.anchor, o_full)
        if a is None:
            raise InputError(f"marker {d.name}: unknown anchor point {d.anchor!r}")
        lay.append((d, carrier, a - root_shift + d.offset_bcs() * H))
    return MarkerSkeleton("ergocap", dict(body.parents), o, tuple(lay), np.array([0.0, 0.0, standing_height_m(body)]))


def virtual_markers(skeleton: MarkerSkeleton | BodyModel, segments: Sequence[str], q_VCS_BCS: Array, time_s: Array,
                    defs: Sequence[MarkerDef] = MARKERS) -> VirtualMarkers:
    """Trajectories of the markers a skeleton carries.

    Parameters
    ----------
    skeleton : MarkerSkeleton or BodyModel
        A body stands for its :func:`ergocap_skeleton` (with ``defs``).
    segments : sequence of str
        Order of the ``K`` axis of ``q_VCS_BCS`` (must cover the skeleton's segments).
    q_VCS_BCS : numpy.ndarray, shape (N, K, 4)
    time_s : numpy.ndarray, shape (N,)
    defs : sequence of MarkerDef

    Returns
    -------
    VirtualMarkers
    """
    sk = skeleton if isinstance(skeleton, MarkerSkeleton) else ergocap_skeleton(skeleton, defs)
    segs = list(segments)
    missing = [s for s in sk.origins if s not in segs]
    if missing:
        raise UsageError(f"virtual_markers: no orientations for segments {missing}")
    if not sk.layout:
        raise UsageError(f"no marker of the set rides on the segments {list(sk.origins)}")
    q = np.asarray(q_VCS_BCS, dtype=float)
    origin: dict[str, Array] = {}
    for s, o in sk.origins.items():  # parents first
        p = sk.parents.get(s)
        origin[s] = np.zeros((q.shape[0], 3)) if p is None else origin[p] + rotate(q[:, segs.index(p)], o - sk.origins[p])
    pos = np.empty((q.shape[0], len(sk.layout), 3))
    for m, (d, carrier, p0) in enumerate(sk.layout):
        pos[:, m] = origin[carrier] + rotate(q[:, segs.index(carrier)], p0 - sk.origins[carrier])
    pos += sk.root_m
    return VirtualMarkers(np.asarray(time_s, dtype=float), tuple(d.name for d, _, _ in sk.layout), pos,
                          tuple(c for _, c, _ in sk.layout), tuple(d for d, _, _ in sk.layout))


def _axes(axes: str) -> Array:
    if axes not in AXES:
        raise UsageError(f"axes = {axes!r}: expected one of {list(AXES)}")
    return AXES[axes]


def write_trc(path: str | Path, markers: VirtualMarkers, axes: Literal["opensim", "vcs"] = "opensim") -> None:
    """Write marker trajectories as a TRC file (millimetres; gaps as empty cells)."""
    R = _axes(axes)
    xyz = markers.positions_m @ R.T * 1000.0
    n, m = xyz.shape[:2]
    rate = markers.rate_hz
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate:.6f}\t{rate:.6f}\t{n}\t{m}\tmm\t{rate:.6f}\t1\t{n}",
        "Frame#\tTime\t" + "\t".join(f"{name}\t\t" for name in markers.names),
        "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(m)),
        "",
    ]
    for i in range(n):
        cells = ["" if not np.isfinite(v) else f"{v:.5f}" for v in xyz[i].ravel()]
        lines.append(f"{i + 1}\t{markers.time_s[i]:.6f}\t" + "\t".join(cells))
    Path(path).write_text("\n".join(lines) + "\n")


def write_c3d(path: str | Path, markers: VirtualMarkers, axes: Literal["opensim", "vcs"] = "vcs") -> None:
    """Write marker trajectories as a C3D file with ``ezc3d`` (millimetres; gaps as invalid points)."""
    import ezc3d  # local import: only the C3D writer needs it

    R = _axes(axes)
    xyz = markers.positions_m @ R.T * 1000.0  # (N, M, 3)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [markers.rate_hz]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(markers.names)
    c.add_parameter("POINT", "DESCRIPTIONS", [d.description[:80] for d in markers.defs])
    c.add_parameter("POINT", "UNITS", ["mm"])
    pts = np.ones((4, len(markers.names), xyz.shape[0]))
    pts[:3] = np.transpose(xyz, (2, 1, 0))
    bad = ~np.all(np.isfinite(pts[:3]), axis=0)
    pts[:3][:, bad] = 0.0
    c["data"]["points"] = pts
    res = np.zeros((1, len(markers.names), xyz.shape[0]))
    res[0][bad] = -1.0  # the C3D flag for an invalid point
    c["data"]["meta_points"] = {"residuals": res}
    c.write(str(path))
