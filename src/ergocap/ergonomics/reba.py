"""REBA (Hignett & McAtamney 2000) per frame from joint angles, vectorised over frames.

Conventions as in :mod:`.rula`: what the IMUs cannot see comes from :class:`RebaConfig`,
absent body parts are scored from an assumed neutral angle (listed in ``assumed``), and a
frame with a gap in an angle it uses is not scored (0, ``valid`` False).

Walking scores as bilateral weight bearing (legs 1), as the method says; one public
implementation (rs9000/ergonomics) scores it 2, which ``tests`` pin as a regression.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._posture import Angles, PostureScoreConfig, PostureScores, clamp, select
from .rula_reba_tables import REBA_A, REBA_B, REBA_C, SOURCE

__all__ = ["RebaConfig", "RebaResult", "reba_scores", "REBA_LEVELS"]

#: Action levels (ergonomics_tables.md §3.4, [A]).
REBA_LEVELS = ((1, 1, "negligible"), (2, 3, "low"), (4, 7, "medium"), (8, 10, "high"), (11, 15, "very high"))


@dataclass(frozen=True)
class RebaConfig(PostureScoreConfig):
    """REBA options for one side: the shared ones (:class:`PostureScoreConfig`) and

    Attributes
    ----------
    rotated_deg : float
        |Upper-arm internal-external rotation| for the "+1 abducted or rotated".
    unilateral : bool
        Legs base 2 (one-legged or unstable) instead of 1 (bilateral, walking, sitting).
    sitting : bool
        No knee-flexion adjustment when seated.
    load : int
        Load/force score 0-3 (added to A).
    coupling : int
        0 good, 1 fair, 2 poor, 3 unacceptable (added to B).
    activity : int
        0-3 (added to C).
    """

    rotated_deg: float = 45.0
    unilateral: bool = False
    sitting: bool = False
    load: int = 0
    coupling: int = 0
    activity: int = 0


@dataclass
class RebaResult(PostureScores):
    """Per-frame REBA scores of one side (int8; 0 where ``valid`` is False)."""

    TOP: ClassVar[int] = 15
    LEVELS: ClassVar[tuple[tuple[int, int, str], ...]] = REBA_LEVELS
    SOURCE: ClassVar[str] = SOURCE

    neck: NDArray[np.int8]
    trunk: NDArray[np.int8]
    legs: NDArray[np.int8]
    upper_arm: NDArray[np.int8]
    lower_arm: NDArray[np.int8]
    wrist: NDArray[np.int8]
    table_a: NDArray[np.int8]
    table_b: NDArray[np.int8]
    score_a: NDArray[np.int8]
    score_b: NDArray[np.int8]
    score_c: NDArray[np.int8]
    score: NDArray[np.int8]
    valid: NDArray[np.bool_]
    assumed: list[str] = field(default_factory=list)



def reba_scores(angles_rad: ArrayLike, angle_names: Sequence[str], config: RebaConfig | None = None) -> RebaResult:
    """REBA scores of every frame.

    Parameters
    ----------
    angles_rad : array_like, shape (N, D)
    angle_names : sequence of str
    config : RebaConfig, optional

    Returns
    -------
    RebaResult
    """
    c = config or RebaConfig()
    A = Angles(np.asarray(angles_rad, float), angle_names)
    s, tol = c.side, c.neutral_tol_deg
    nf = A.get("neck_flexion")
    nk = np.where((nf > 20) | (nf < -tol), 2, 1)
    nk = clamp(nk + ((np.abs(A.get("neck_rotation")) > c.twist_deg) | (np.abs(A.get("neck_lateral_bending")) > c.side_bend_deg)), 1, 3)
    tf = A.get("trunk_flexion")
    tk = select([np.abs(tf) <= tol, (tf >= -20) & (tf <= 20), (tf >= -20) & (tf <= 60) | (tf < -20)], [1, 2, 3], 4)
    tk = clamp(tk + ((np.abs(A.get("trunk_rotation")) > c.twist_deg) | (np.abs(A.get("trunk_lateral_bending")) > c.side_bend_deg)), 1, 5)
    knee = np.maximum(A.get("right_knee_flexion"), A.get("left_knee_flexion"))
    lg = np.full(A.n, 2 if c.unilateral else 1)
    if not c.sitting:
        lg = lg + select([knee > 60, knee >= 30], [2, 1], 0)
    lg = clamp(lg, 1, 4)
    fl = A.get(f"{s}_shoulder_flexion")
    ua = select([fl < -20, fl <= 20, fl <= 45, fl <= 90], [2, 1, 2, 3], 4)
    ua = ua + ((A.get(f"{s}_shoulder_abduction") > c.abducted_deg) | (np.abs(A.get(f"{s}_shoulder_rotation")) > c.rotated_deg))
    ua = clamp(ua + int(c.shoulder_raised) - int(c.arm_supported), 1, 6)
    el = A.get(f"{s}_elbow_flexion", 80.0)
    la = clamp(np.where((el >= 60) & (el <= 100), 1, 2), 1, 2)
    wf = A.get(f"{s}_wrist_flexion")
    wr = np.where(np.abs(wf) <= 15, 1, 2)
    wr = clamp(wr + ((np.abs(A.get(f"{s}_wrist_deviation")) > c.wrist_deviation_deg)
                     | (np.abs(A.get(f"{s}_elbow_pronation")) > c.twist_end_range_deg)), 1, 3)
    ta = REBA_A[nk - 1, tk - 1, lg - 1]
    tb = REBA_B[ua - 1, la - 1, wr - 1]
    sa = clamp(ta + c.load, 1, 12)
    sb = clamp(tb + c.coupling, 1, 12)
    sc = REBA_C[sa - 1, sb - 1].astype(np.int8)
    g = clamp(sc + c.activity, 1, 15)
    valid = ~A.invalid
    res = RebaResult(nk, tk, lg, ua, la, wr, ta.astype(np.int8), tb.astype(np.int8), sa, sb, sc, g, valid, A.assumed)
    res.mask_invalid()
    return res
