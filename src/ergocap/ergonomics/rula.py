"""RULA (McAtamney & Corlett 1993) per frame from joint angles, vectorised over frames.

Angles follow ``docs/conventions.md`` (degrees at the edges only). What the IMUs do not
see (shoulder raised, arm supported, working across the midline, leg support, muscle use,
load) comes from :class:`RulaConfig`; a body part whose angles are absent (the upper-limb
example has no neck or pelvis IMU) is scored from an assumed neutral angle and listed in
:attr:`RulaResult.assumed`. A frame with a gap in any angle it uses gets no score (0,
``valid`` False) rather than a guessed one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._posture import Angles, PostureScoreConfig, PostureScores, clamp, select
from .rula_reba_tables import RULA_A, RULA_B, RULA_C, SOURCE

__all__ = ["RulaConfig", "RulaResult", "rula_scores", "RULA_LEVELS"]

#: Action levels of the grand score (ergonomics_tables.md §2.5, [A]).
RULA_LEVELS = ((1, 2, "acceptable"), (3, 4, "investigate further"), (5, 6, "investigate, change soon"),
               (7, 7, "investigate, change now"))


@dataclass(frozen=True)
class RulaConfig(PostureScoreConfig):
    """RULA options for one side: the shared ones (:class:`PostureScoreConfig`) and

    Attributes
    ----------
    across_midline, legs_supported : bool
    muscle_use_a, muscle_use_b : int
        +1 when the posture is mainly static (> 1 min) or repeated >= 4 times/min.
    force_a, force_b : int
        Force/load score 0-3.
    """

    across_midline: bool = False
    legs_supported: bool = True
    muscle_use_a: int = 0
    muscle_use_b: int = 0
    force_a: int = 0
    force_b: int = 0


@dataclass
class RulaResult(PostureScores):
    """Per-frame RULA scores of one side (int8; 0 where ``valid`` is False)."""

    TOP: ClassVar[int] = 7
    LEVELS: ClassVar[tuple[tuple[int, int, str], ...]] = RULA_LEVELS
    SOURCE: ClassVar[str] = SOURCE

    upper_arm: NDArray[np.int8]
    lower_arm: NDArray[np.int8]
    wrist: NDArray[np.int8]
    wrist_twist: NDArray[np.int8]
    neck: NDArray[np.int8]
    trunk: NDArray[np.int8]
    legs: NDArray[np.int8]
    score_a: NDArray[np.int8]
    score_b: NDArray[np.int8]
    score: NDArray[np.int8]
    valid: NDArray[np.bool_]
    assumed: list[str] = field(default_factory=list)


def _upper_arm(flex: NDArray, abd: NDArray, c: Any) -> NDArray:
    s = select([flex < -20, flex <= 20, flex <= 45, flex <= 90], [2, 1, 2, 3], 4)
    return s + (abd > c.abducted_deg) + int(c.shoulder_raised) - int(c.arm_supported)


def _lower_arm(elb: NDArray) -> NDArray:
    return np.where((elb >= 60) & (elb <= 100), 1, 2)


def rula_scores(angles_rad: ArrayLike, angle_names: Sequence[str], config: RulaConfig | None = None) -> RulaResult:
    """RULA scores of every frame.

    Parameters
    ----------
    angles_rad : array_like, shape (N, D)
    angle_names : sequence of str
    config : RulaConfig, optional

    Returns
    -------
    RulaResult
    """
    c = config or RulaConfig()
    A = Angles(np.asarray(angles_rad, float), angle_names)
    s = c.side
    ua = clamp(_upper_arm(A.get(f"{s}_shoulder_flexion"), A.get(f"{s}_shoulder_abduction"), c), 1, 6)
    la = clamp(_lower_arm(A.get(f"{s}_elbow_flexion", 80.0)) + int(c.across_midline), 1, 3)
    wf, wd = A.get(f"{s}_wrist_flexion"), A.get(f"{s}_wrist_deviation")
    aw = np.abs(wf)
    wr = clamp(select([aw <= c.neutral_tol_deg, aw <= 15], [1, 2], 3) + (np.abs(wd) > c.wrist_deviation_deg), 1, 4)
    tw = clamp(1 + (np.abs(A.get(f"{s}_elbow_pronation")) > c.twist_end_range_deg), 1, 2)
    nf = A.get("neck_flexion")
    nk = select([nf < -c.neutral_tol_deg, nf <= 10, nf <= 20], [4, 1, 2], 3)
    nk = clamp(nk + (np.abs(A.get("neck_rotation")) > c.twist_deg) + (np.abs(A.get("neck_lateral_bending")) > c.side_bend_deg), 1, 6)
    tf = A.get("trunk_flexion")
    tk = select([np.abs(tf) <= c.neutral_tol_deg, tf <= 20, tf <= 60], [1, 2, 3], 4)
    tk = clamp(tk + (np.abs(A.get("trunk_rotation")) > c.twist_deg) + (np.abs(A.get("trunk_lateral_bending")) > c.side_bend_deg), 1, 6)
    lg = np.full(A.n, 1 if c.legs_supported else 2, dtype=np.int8)
    sa = clamp(RULA_A[ua - 1, la - 1, wr - 1, tw - 1] + c.muscle_use_a + c.force_a, 1, 8)
    sb = clamp(RULA_B[nk - 1, tk - 1, lg - 1] + c.muscle_use_b + c.force_b, 1, 7)
    g = RULA_C[sa - 1, sb - 1].astype(np.int8)
    valid = ~A.invalid
    res = RulaResult(ua, la, wr, tw, nk, tk, lg, sa, sb, g, valid, A.assumed)
    res.mask_invalid()
    return res
