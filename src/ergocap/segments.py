"""The segment catalogue: the 17 segments of the thesis's body (ch. 2.1), their tree and joints.

A base module (it imports nothing of ergocap): suit files (``ergocap.io``) validate
segment names against it and the body model (``ergocap.body``) builds on it.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SegmentDef", "SEGMENTS", "FULL_SUIT"]


@dataclass(frozen=True)
class SegmentDef:
    """Static facts about one segment.

    Attributes
    ----------
    name : str
    parent : str or None
        Anatomical parent segment.
    side : str
        ``"right"``, ``"left"`` or ``""`` (midline).
    kind : str
        Side-free segment type (``"upper_arm"``, ``"thigh"`` …).
    origin_joint : str
        Name of the joint point at the segment's proximal end.
    end_point : str
        Name of the point at the distal end.
    """

    name: str
    parent: str | None
    side: str
    kind: str
    origin_joint: str
    end_point: str


def _limb(side: str) -> list[SegmentDef]:
    s = side
    return [
        SegmentDef(f"{s}_shoulder", "chest", s, "shoulder", f"{s}_sternoclavicular", f"{s}_shoulder"),
        SegmentDef(f"{s}_upper_arm", f"{s}_shoulder", s, "upper_arm", f"{s}_shoulder", f"{s}_elbow"),
        SegmentDef(f"{s}_forearm", f"{s}_upper_arm", s, "forearm", f"{s}_elbow", f"{s}_wrist"),
        SegmentDef(f"{s}_hand", f"{s}_forearm", s, "hand", f"{s}_wrist", f"{s}_fingertip"),
        SegmentDef(f"{s}_thigh", "pelvis", s, "thigh", f"{s}_hip", f"{s}_knee"),
        SegmentDef(f"{s}_shank", f"{s}_thigh", s, "shank", f"{s}_knee", f"{s}_ankle"),
        SegmentDef(f"{s}_foot", f"{s}_shank", s, "foot", f"{s}_ankle", f"{s}_toe"),
    ]


SEGMENTS: dict[str, SegmentDef] = {
    d.name: d
    for d in [
        SegmentDef("pelvis", None, "", "pelvis", "mid_hip", "lumbar"),
        SegmentDef("chest", "pelvis", "", "chest", "lumbar", "neck"),
        SegmentDef("head", "chest", "", "head", "neck", "vertex"),
        *_limb("right"),
        *_limb("left"),
    ]
}

#: The thesis's 17-IMU suit.
FULL_SUIT: tuple[str, ...] = tuple(SEGMENTS)
