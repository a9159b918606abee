"""Body model: the 17-segment tree of the thesis, any subset, and anthropometric lengths."""

from .anthropometry import MODELS, Lengths, segment_lengths
from .model import FULL_SUIT, SEGMENTS, BodyModel, Point, SegmentDef, build_body_model

__all__ = ["MODELS", "Lengths", "segment_lengths", "FULL_SUIT", "SEGMENTS", "BodyModel", "Point", "SegmentDef", "build_body_model"]
