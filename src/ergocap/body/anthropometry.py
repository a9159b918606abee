"""Segment lengths from stature: Drillis & Contini (1966) and de Leva (1996).

Tables are the CSV copies in ``ergocap/data`` (from ``shared/reference/anthropometry``,
sources and confidence tags there). Drillis & Contini gives every length as a fraction
of stature H (Winter 2009, Fig. 4.1). De Leva gives mean lengths of male and female
reference subjects; they are scaled by ``H / stature_ref``. De Leva has no breadths
(shoulder, hip width), so those come from Drillis & Contini for every model.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from ..data import read_csv

__all__ = ["MODELS", "Lengths", "segment_lengths"]

MODELS = ("drillis_contini", "deleva_male", "deleva_female")

#: Mean statures of de Leva's reference subjects (m), per the sources in the tables README.
DELEVA_STATURE_M = {"deleva_male": 1.741, "deleva_female": 1.735}


@dataclass(frozen=True)
class Lengths:
    """Lengths in metres used to build a body model.

    Attributes
    ----------
    upper_arm, forearm, hand : float
        Shoulder (glenohumeral) to elbow, elbow to wrist, wrist to fingertip.
    thigh, shank : float
        Hip to knee, knee to ankle.
    foot, ankle_height : float
        Heel to toe length; ankle joint height above the floor.
    trunk : float
        Mid-hip to shoulder level (vertical).
    neck, head : float
        Shoulder level to chin, chin to vertex.
    shoulder_width, hip_width : float
        Between the glenohumeral joints; between the hip joints.
    model : str
    height_m : float
    """

    upper_arm: float
    forearm: float
    hand: float
    thigh: float
    shank: float
    foot: float
    ankle_height: float
    trunk: float
    neck: float
    head: float
    shoulder_width: float
    hip_width: float
    model: str
    height_m: float


@lru_cache(maxsize=None)
def _table(name: str) -> dict[str, dict[str, str]]:
    rows = read_csv(name)
    key = "quantity" if "quantity" in rows[0] else "segment"
    return {r[key]: r for r in rows}


def _dc(q: str) -> float:
    return float(_table("drillis_contini_1966_fig.csv")[q]["fraction_of_H"])


def segment_lengths(height_m: float, model: str = "drillis_contini") -> Lengths:
    """Segment lengths for a subject of stature ``height_m``.

    Parameters
    ----------
    height_m : float
        Stature in metres (0.5-2.5).
    model : {"drillis_contini", "deleva_male", "deleva_female"}

    Returns
    -------
    Lengths
    """
    if not 0.5 <= height_m <= 2.5:
        raise ValueError(f"height_m = {height_m}: expected a stature in metres between 0.5 and 2.5")
    if model not in MODELS:
        raise ValueError(f"unknown anthropometric model {model!r}; expected one of {MODELS}")
    H = float(height_m)
    dc = dict(
        upper_arm=_dc("upper_arm_length") * H,
        forearm=_dc("forearm_length") * H,
        hand=_dc("hand_length") * H,
        thigh=_dc("thigh_length") * H,
        shank=_dc("shank_length") * H,
        foot=_dc("foot_length") * H,
        ankle_height=_dc("ankle_height") * H,
        trunk=_dc("trunk_length_shoulder_to_hip") * H,
        neck=_dc("neck_length") * H,
        head=_dc("head_height") * H,
        shoulder_width=_dc("shoulder_width") * H,
        hip_width=_dc("hip_width") * H,
    )
    if model != "drillis_contini":
        sex = "M" if model == "deleva_male" else "F"
        t = _table("deleva1996_table4.csv")
        k = H / DELEVA_STATURE_M[model]
        mm = lambda seg: float(t[seg][f"len_mm_{sex}"]) / 1000.0 * k  # noqa: E731
        dc.update(
            upper_arm=mm("upper_arm"),  # SJC-EJC
            forearm=mm("forearm"),  # EJC-WJC
            hand=mm("hand_2"),  # WJC-DAC3 (fingertip), to match Drillis' wrist-fingertip
            thigh=mm("thigh"),  # HJC-KJC
            shank=mm("shank_2"),  # KJC-AJC
            foot=mm("foot"),  # HEEL-TTIP
            trunk=mm("trunk_3"),  # MIDS-MIDH (mid shoulder to mid hip joint centres)
            head=mm("head"),  # VERT-MIDG
        )
    return Lengths(model=model, height_m=H, **dc)
