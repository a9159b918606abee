"""The 17-segment body of the thesis (ch. 2.1) and any subset of it.

Five kinematic chains start at the pelvis: pelvis → chest → head; chest → shoulder →
upper arm → forearm → hand (two); pelvis → thigh → shank → foot (two). A suit may
carry any subset (a 4-IMU right arm: chest, right upper arm, forearm, hand); a segment
whose parent has no IMU hangs from the nearest ancestor that has one.

Every segment frame BCS is defined so that in the **neutral pose** (the N-pose:
standing, arms along the body, palms facing the thighs, thumbs forward) all BCS are
parallel to the virtual frame VCS: x anterior, y to the subject's left, z up. Segment
vectors (joint to joint) are therefore given in neutral BCS coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Mapping

import numpy as np

from ..segments import FULL_SUIT, SEGMENTS, SegmentDef
from .anthropometry import Lengths, segment_lengths

__all__ = ["SegmentDef", "SEGMENTS", "FULL_SUIT", "BodyModel", "build_body_model", "Point"]


@dataclass(frozen=True)
class Point:
    """A named point carried by a segment, at ``offset_m`` (neutral BCS) from its origin."""

    name: str
    segment: str
    offset_m: np.ndarray


@dataclass(frozen=True)
class BodyModel:
    """An immutable body: the segments present, their tree and their geometry.

    Attributes
    ----------
    segments : tuple of str
        Present segments, parents before children.
    parents : dict of str to str or None
        Effective parent of each present segment (nearest present ancestor).
    origin_offset_m : dict of str to numpy.ndarray
        Position of each segment's origin joint relative to its effective parent's
        origin, in the parent's BCS (neutral coordinates). The root's is zero.
    points : tuple of Point
        Every joint and end point whose position kinematics reports.
    lengths : Lengths
        The anthropometric lengths used (after overrides).
    """

    segments: tuple[str, ...]
    parents: Mapping[str, str | None]
    origin_offset_m: Mapping[str, np.ndarray]
    points: tuple[Point, ...]
    lengths: Lengths
    overrides_m: Mapping[str, float] = field(default_factory=dict)

    @property
    def root(self) -> str:
        """The root segment (pelvis if present, else chest, else the first)."""
        return self.segments[0]

    def index(self, segment: str) -> int:
        """Position of a segment in :attr:`segments`."""
        return self.segments.index(segment)


def _vectors(L: Lengths, overrides: Mapping[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """For each segment: (origin relative to the anatomical parent's origin, end point) in neutral BCS."""
    half_sh = 0.5 * L.shoulder_width
    half_hip = 0.5 * L.hip_width
    pelvis_h = 0.1 * L.trunk  # mid-hip to the lumbar joint: a short pelvis segment
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {
        "pelvis": (np.zeros(3), np.array([0, 0, pelvis_h])),
        "chest": (np.array([0, 0, pelvis_h]), np.array([0, 0, L.trunk - pelvis_h])),
        "head": (np.array([0, 0, L.trunk - pelvis_h]), np.array([0, 0, L.neck + L.head])),
    }
    for side, sgn in (("right", -1.0), ("left", 1.0)):
        out[f"{side}_shoulder"] = (np.array([0, 0, L.trunk - pelvis_h - 0.02 * L.trunk]), np.array([0, sgn * half_sh, 0.02 * L.trunk]))
        out[f"{side}_upper_arm"] = (out[f"{side}_shoulder"][1].copy(), np.array([0, 0, -L.upper_arm]))
        out[f"{side}_forearm"] = (np.array([0, 0, -L.upper_arm]), np.array([0, 0, -L.forearm]))
        out[f"{side}_hand"] = (np.array([0, 0, -L.forearm]), np.array([0, 0, -L.hand]))
        out[f"{side}_thigh"] = (np.array([0, sgn * half_hip, 0]), np.array([0, 0, -L.thigh]))
        out[f"{side}_shank"] = (np.array([0, 0, -L.thigh]), np.array([0, 0, -L.shank]))
        # Ankle to toe: the ankle sits about a quarter of the foot length in front of the heel.
        out[f"{side}_foot"] = (np.array([0, 0, -L.shank]), np.array([0.75 * L.foot, 0, -L.ankle_height]))
    # Measured lengths replace the modelled length of a segment's own vector, and move its children.
    for seg, length in overrides.items():
        o, e = out[seg]
        n = np.linalg.norm(e)
        e = e / n * float(length)
        out[seg] = (o, e)
        for child, d in SEGMENTS.items():
            if d.parent == seg:
                out[child] = (e.copy(), out[child][1])
    return out


def build_body_model(
    segments: Iterable[str],
    height_m: float = 1.75,
    model: str = "drillis_contini",
    lengths_m: Mapping[str, float] | None = None,
) -> BodyModel:
    """Build the body model of a suit.

    Parameters
    ----------
    segments : iterable of str
        Segments that carry an IMU (any subset of :data:`SEGMENTS`).
    height_m : float
        Stature of the subject.
    model : str
        Anthropometric model (see :data:`ergocap.body.anthropometry.MODELS`).
    lengths_m : mapping, optional
        Measured segment lengths (joint to joint, or to the end point for hands, feet
        and head) overriding the model, keyed by segment name.

    Returns
    -------
    BodyModel
    """
    segs = list(dict.fromkeys(segments))
    for s in segs:
        if s not in SEGMENTS:
            raise ValueError(f"unknown segment {s!r}; expected one of {list(SEGMENTS)}")
    if not segs:
        raise ValueError("a body model needs at least one segment")
    overrides = dict(lengths_m or {})
    for s, v in overrides.items():
        if s not in SEGMENTS:
            raise ValueError(f"lengths_m: unknown segment {s!r}")
        if not (0.01 < float(v) < 2.0):
            raise ValueError(f"lengths_m.{s} = {v}: expected a length in metres between 0.01 and 2")
    L = segment_lengths(height_m, model)
    vec = _vectors(L, overrides)
    present = set(segs)
    order = [s for s in SEGMENTS if s in present]  # SEGMENTS is in tree order

    def ancestors(s: str) -> list[str]:
        out, p = [], SEGMENTS[s].parent
        while p is not None:
            out.append(p)
            p = SEGMENTS[p].parent
        return out

    parents: dict[str, str | None] = {}
    offsets: dict[str, np.ndarray] = {}
    points: list[Point] = []
    for s in order:
        anc = ancestors(s)
        eff = next((a for a in anc if a in present), None)
        parents[s] = eff
        # The origin relative to the effective parent's origin: sum the neutral vectors of the
        # skipped (IMU-less) ancestors; in neutral all BCS are parallel, so vectors add.
        off = vec[s][0].copy()
        for a in anc:
            if a == eff:
                break
            off = off + vec[a][0]
        offsets[s] = off if eff is not None else np.zeros(3)
        points.append(Point(SEGMENTS[s].origin_joint, s, np.zeros(3)))
        points.append(Point(SEGMENTS[s].end_point, s, vec[s][1].copy()))
    # An end point that is another present segment's origin is reported once, by that segment.
    origins = {SEGMENTS[s].origin_joint for s in order}
    points = [p for p in points if not (np.any(p.offset_m) and p.name in origins)]
    return BodyModel(tuple(order), parents, offsets, tuple(points), L, overrides)
