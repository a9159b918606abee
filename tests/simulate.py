"""Physically simulated suits with known truth, shared by the kinematics and calibration tests."""

from __future__ import annotations

import numpy as np

from ergocap import rotations as rot
from ergocap.body import SEGMENTS
from ergocap.io import Recording, Suit


def random_quat(rng: np.random.Generator, n: int | tuple = ()) -> np.ndarray:
    shape = (n,) if isinstance(n, int) else tuple(n)
    return rot.normalize(rng.normal(size=shape + (4,)))


def make_suit(segments, q_TRF_BCS_root: np.ndarray, vcs_segment: str) -> Suit:
    """A suit whose sensor ids are the segment names; the VCS forward axis is the root BCS x in TRF."""
    fwd = rot.rotate(q_TRF_BCS_root, [1.0, 0, 0])
    return Suit(name="sim", segments={s: s for s in segments}, ecs="ENU", vcs_segment=vcs_segment, vcs_forward_axis=fwd)


def recording_from_bcs(q_VCS_BCS: np.ndarray, segments, q_ECS_VCS, q_TRF_BCS: dict, rate_hz=100.0) -> Recording:
    """IMU outputs q_ECS_TRF = q_ECS_VCS ⊗ q_VCS_BCS ⊗ q_TRF_BCS* for given segment orientations (N, K, 4)."""
    qs = np.stack([q_TRF_BCS[s] for s in segments])
    q = rot.multiply(rot.multiply(q_ECS_VCS, q_VCS_BCS), rot.conjugate(qs))
    n = q.shape[0]
    return Recording(np.arange(n) / rate_hz, tuple(segments), q, rate_hz, source={"path": "simulated"})


def posture(segments, rotations: dict) -> np.ndarray:
    """(K, 4) segment orientations in VCS where each listed segment's *joint* rotation is applied.

    rotations maps a segment to its rotation relative to its anatomical parent (q_BCSp_BCSc);
    orientations compose down the tree, so rotating the upper arm carries the forearm and hand.
    """
    out: dict[str, np.ndarray] = {}
    for s in SEGMENTS:
        p = SEGMENTS[s].parent
        base = out[p] if p is not None else rot.identity()
        out[s] = rot.multiply(base, rotations.get(s, rot.identity()))
    return np.stack([out[s] for s in segments])
