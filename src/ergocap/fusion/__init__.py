"""Fusion stage: calibrated raw IMU data → orientation ``q_ECS_TRF`` (VQF), BROAD reader and error metric."""

from .broad import read_broad
from .metrics import OrientationErrors, broad_errors, heading_offset
from .vqf_fusion import MODES, FusionResult, fuse

__all__ = ["fuse", "FusionResult", "MODES", "read_broad", "broad_errors", "heading_offset", "OrientationErrors"]
