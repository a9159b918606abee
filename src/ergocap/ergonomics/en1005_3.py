"""EN 1005-3 force limits and the upper-limb joint-torque limits derived from them.

- :func:`fb_n`: basic force limit F_B from the mean and SD of the female reference
  population (thesis 3.1.1, Eq. 4-7), and :data:`ACTIVITIES` (thesis Table 9).
- :func:`m_v`, :func:`m_f`, :func:`m_d`, :func:`assess_force`: the multipliers and risk
  zones of EN 1005-3 (``shared/reference/ergonomics_tables.md`` §5, tags [A]/[B] there).
- :func:`table14`, :func:`joint_torque_limits`: maximal joint moments of the arm from F_B
  and Drillis & Contini lever arms (thesis 3.4.1, Table 14), keyed like the loads
  columns (``right_shoulder_flexion_Nm``), for %MVC = torque / limit (thesis Eq. 11).

Why 0.5244 (Eq. 6): F_B is the 15th percentile of a working population of equal numbers
of women and men. Nearly all of its weakest 15 % are women, so it is about the 30th
percentile of the women's distribution, and z(0.30) = -0.5244. Eq. 6 uses the women's
log-normal with that z; it reproduces Table 9 to 0.3 N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Activity", "ACTIVITIES", "Z_FB", "fb_n", "m_v", "m_f", "m_d", "ForceAssessment", "assess_force", "risk_zone",
    "ARM_WORK_POSTURE", "THESIS_TABLE14", "FB_SOURCE", "TORQUE_SOURCE", "THESIS_AXES", "THESIS_SIGN", "table14", "joint_torque_limits", "TABLE14_STATURE_M",
]

#: -z of the 30th percentile of the standard normal (see the module docstring).
Z_FB = 0.5244

#: Provenance of the tables of this module, for reports: ``(source, confidence tag)``.
FB_SOURCE = ("EN 1005-3:2002+A1:2008 Table 1, basic force limits F_B for professional use (15th percentile of "
             "the adult working population), as printed in the thesis (Table 9) with the female reference mean and SD; "
             "F_B recomputed from them by thesis Eq. 4-7", "A-")
TORQUE_SOURCE = ("derived, thesis 3.4.1 (Table 14): the joint moments of F_B at the fingertip of a massless arm in "
                 "the arm-work posture (upper arm hanging, elbow at 90°, forearm and hand forward), with Drillis & "
                 "Contini segment lengths (1966) for the stature; per axis the smallest magnitude over the activities. "
                 "Not a limit printed in any standard", "B")


@dataclass(frozen=True)
class Activity:
    """One row of thesis Table 9 (EN 1005-3 Table 1, professional use).

    Attributes
    ----------
    key : str
        Identifier (``"arm_sitting_upwards"``).
    activity : str
        Human-readable name as in the thesis.
    mean_N, sd_N : float
        Mean and SD of the adult female population.
    fb_table_N : float
        F_B printed in the thesis (and in EN 1005-3), rounded.
    direction : tuple of float or None
        Force on the hand in VCS for the right arm (arm-work rows), for Table 14.
    """

    key: str
    activity: str
    mean_N: float
    sd_N: float
    fb_table_N: float
    direction: tuple[float, float, float] | None = None


ACTIVITIES: tuple[Activity, ...] = (
    Activity("hand_power_grip", "Hand work: power grip", 278.0, 62.2, 250.0),
    Activity("arm_sitting_upwards", "Arm work, sitting: upwards", 58.0, 18.4, 50.0, (0.0, 0.0, 1.0)),
    Activity("arm_sitting_downwards", "Arm work, sitting: downwards", 88.6, 33.2, 75.0, (0.0, 0.0, -1.0)),
    Activity("arm_sitting_outwards", "Arm work, sitting: outwards", 65.5, 26.2, 55.0, (0.0, -1.0, 0.0)),
    Activity("arm_sitting_inwards", "Arm work, sitting: inwards", 85.6, 24.6, 75.0, (0.0, 1.0, 0.0)),
    Activity("arm_sitting_pushing_with_trunk_support", "Arm work, sitting: pushing with trunk support", 312.0, 84.4, 275.0),
    Activity("arm_sitting_pushing_without_trunk_support", "Arm work, sitting: pushing without trunk support",
             78.0, 42.7, 62.0, (1.0, 0.0, 0.0)),
    Activity("arm_sitting_pulling_with_trunk_support", "Arm work, sitting: pulling with trunk support", 246.0, 45.7, 225.0),
    Activity("arm_sitting_pulling_without_trunk_support", "Arm work, sitting: pulling without trunk support",
             67.9, 33.5, 55.0, (-1.0, 0.0, 0.0)),
    Activity("whole_body_pushing", "Whole-body work: pushing", 233.7, 81.0, 200.0),
    Activity("whole_body_pulling", "Whole-body work: pulling", 164.6, 44.9, 145.0),
)


def fb_n(mean_N: float, sd_N: float, z: float = Z_FB) -> float:
    """Basic force limit F_B (thesis Eq. 4-7).

    Parameters
    ----------
    mean_N, sd_N : float
        Mean and standard deviation of the maximal force (female reference population).
    z : float
        Standard-normal distance below the log mean (0.5244, see the module docstring).

    Returns
    -------
    float
        ``exp(ln F̄ - z ln((F̄ + σ) / F̄))`` in N.
    """
    if not (mean_N > 0 and sd_N >= 0):
        raise ValueError(f"mean_N = {mean_N}, sd_N = {sd_N}: expected a positive mean and a non-negative SD")
    f_ln = math.log(mean_N)  # Eq. 4
    s_ln = math.log((mean_N + sd_N) / mean_N)  # Eq. 5
    return math.exp(f_ln - z * s_ln)  # Eq. 6-7


def m_v(movement: bool) -> float:
    """Velocity multiplier: 1.0 without movement, 0.8 with movement."""
    return 0.8 if movement else 1.0


def m_f(frequency_per_min: float, action_time_s: float) -> float:
    """Frequency multiplier (EN 1005-3, ergonomics_tables.md §5.2, tag [B]).

    Parameters
    ----------
    frequency_per_min : float
        Actions per minute (0-20).
    action_time_s : float
        Duration of one action; the rows split at 0.05 min = 3 s.

    Raises
    ------
    ValueError
        Above 20 actions/min, outside EN 1005-3's table (use OCRA / EN 1005-5 there).
    """
    if not (frequency_per_min >= 0 and action_time_s >= 0):
        raise ValueError(f"frequency {frequency_per_min}/min, action time {action_time_s} s: expected non-negative values")
    if frequency_per_min > 20:
        raise ValueError(f"frequency {frequency_per_min}/min is above EN 1005-3's table (≤ 20/min); "
                         "repetitive work at that rate is assessed with OCRA (ISO 11228-3, EN 1005-5)")
    col = 0 if frequency_per_min <= 0.2 else 1 if frequency_per_min <= 2 else 2
    row = (1.0, 0.8, 0.5) if action_time_s <= 3.0 else (0.8, 0.5, 0.3)
    return row[col]


def m_d(duration_h: float) -> float:
    """Duration multiplier: ≤ 1 h/day 1.0, > 1-2 h 0.8, > 2-8 h 0.5.

    Raises
    ------
    ValueError
        For negative durations or more than 8 h/day (outside the table).
    """
    if not 0 <= duration_h <= 8:
        raise ValueError(f"duration {duration_h} h/day: EN 1005-3's table covers 0-8 h")
    return 1.0 if duration_h <= 1 else 0.8 if duration_h <= 2 else 0.5


def risk_zone(m_r: float) -> str:
    """Zone of a risk multiplier ``m_r = F / F_Br``: green ≤ 0.5 < yellow ≤ 0.7 < red."""
    return "green" if m_r <= 0.5 else "yellow" if m_r <= 0.7 else "red"


@dataclass(frozen=True)
class ForceAssessment:
    """EN 1005-3 Steps A-C for one force.

    Attributes
    ----------
    fb_N, m_v, m_f, m_d, fbr_N, force_N, m_r : float
        ``F_Br = F_B m_v m_f m_d``, ``m_r = F / F_Br``.
    zone : str
        ``green``, ``yellow`` or ``red``.
    """

    fb_N: float
    m_v: float
    m_f: float
    m_d: float
    fbr_N: float
    force_N: float
    m_r: float
    zone: str


def assess_force(force_N: float, fb_N: float, movement: bool, frequency_per_min: float, action_time_s: float,
                 duration_h: float) -> ForceAssessment:
    """Reduce F_B by the multipliers and classify a measured force (EN 1005-3 §4.2)."""
    mv, mf, md = m_v(movement), m_f(frequency_per_min, action_time_s), m_d(duration_h)
    fbr = fb_N * mv * mf * md
    mr = float(force_N) / fbr
    return ForceAssessment(fb_N, mv, mf, md, fbr, float(force_N), mr, risk_zone(mr))


# --------------------------------------------------------------------------- Table 14

#: The posture of "arm work, sitting" used for Table 14: upper arm hanging, elbow flexed
#: 90°, forearm and hand horizontal and forward, thumb up; the force at the fingertip.
ARM_WORK_POSTURE = "upper arm vertical, elbow 90° flexion, forearm and hand horizontal forward, thumb up, force at the fingertip"

#: Thesis Table 14 (N·m), by activity key and the thesis's column.
THESIS_TABLE14: dict[str, dict[str, float]] = {
    "arm_sitting_upwards": {"Sz": 22, "Ez": 22, "Wz": 9},
    "arm_sitting_downwards": {"Sz": -33, "Ez": -33, "Wz": -14},
    "arm_sitting_outwards": {"Sx": -18, "Sy": 21, "Wx": -10},
    "arm_sitting_inwards": {"Sx": 24, "Sy": -33, "Wx": 14},
    "arm_sitting_pushing_without_trunk_support": {"Sz": 20},
    "arm_sitting_pulling_without_trunk_support": {"Sz": -18},
}

#: Thesis Table 14 columns → ergocap moment axes (same physical axis; the signs differ
#: by convention, see docs/validation.md).
THESIS_AXES = {"Sx": "shoulder_abduction", "Sy": "shoulder_rotation", "Sz": "shoulder_flexion",
               "Ey": "elbow_pronation", "Ez": "elbow_flexion", "Wx": "wrist_flexion", "Wz": "wrist_deviation"}

#: Sign relating each thesis column to the ergocap axis: ``thesis = sign × ergocap``.
#: One sign per axis reproduces every printed sign of Table 14: the thesis's axes point
#: the other way for flexion and wrist flexion (docs/validation.md).
THESIS_SIGN = {"Sx": 1.0, "Sy": 1.0, "Sz": -1.0, "Ey": 1.0, "Ez": -1.0, "Wx": -1.0, "Wz": 1.0}

#: Stature (m) used to reproduce Table 14: the thesis's AMS subject of 3.3.2 (1.72 m);
#: every cell but one rounds to the printed value for 1.7125-1.755 m (docs/validation.md).
TABLE14_STATURE_M = 1.72


def table14(height_m: float = TABLE14_STATURE_M, use_table_fb: bool = True) -> dict[str, dict[str, float]]:
    """Joint moments that balance each arm-work F_B in :data:`ARM_WORK_POSTURE` (right arm).

    Parameters
    ----------
    height_m : float
        Stature for the Drillis & Contini lengths (upper arm 0.186 H, forearm 0.146 H,
        hand 0.108 H).
    use_table_fb : bool
        Use the printed (rounded) F_B, as the thesis does, or Eq. 4-7's unrounded value.

    Returns
    -------
    dict
        ``{activity key: {"shoulder_flexion": N·m, …}}``, every one of the 9 moment axes
        of the loads stage (zeros included), signs as the loads stage: the moment the
        proximal segment exerts on the distal one, in the distal BCS (massless arm).
    """
    from ..body.anthropometry import segment_lengths
    from ..loads.newton_euler import JOINT_AXES
    from ..rotations import as_matrix, from_axis_angle

    L = segment_lengths(height_m, "drillis_contini")
    R_fore = as_matrix(from_axis_angle([0.0, -1.0, 0.0], np.pi / 2))  # elbow flexion 90°
    joints = {  # joint: (position in VCS, R_VCS_BCS of the distal segment)
        "shoulder": (np.zeros(3), np.eye(3)),
        "elbow": (np.array([0.0, 0.0, -L.upper_arm]), R_fore),
        "wrist": (np.array([L.forearm, 0.0, -L.upper_arm]), R_fore),
    }
    tip = np.array([L.forearm + L.hand, 0.0, -L.upper_arm])
    out: dict[str, dict[str, float]] = {}
    for a in ACTIVITIES:
        if a.direction is None:
            continue
        F = (a.fb_table_N if use_table_fb else fb_n(a.mean_N, a.sd_N)) * np.array(a.direction)
        row: dict[str, float] = {}
        for j, (p, R) in joints.items():
            M = -np.cross(tip - p, F)  # the joint balances the external moment
            Mb = R.T @ M
            for name, ax in JOINT_AXES[j]:
                row[f"{j}_{name}"] = float(Mb @ np.array(ax))
        out[a.key] = row
    return out


def joint_torque_limits(height_m: float | None = TABLE14_STATURE_M, sides: tuple[str, ...] = ("right", "left"),
                        source: str = "computed") -> dict[str, float]:
    """Maximal joint moments of the arm for %MVC = |torque| / limit (thesis 3.4.1, Eq. 11).

    As in the thesis, each axis takes the smallest magnitude over the arm-work activities
    that load it (a safe choice when the activity cannot be told apart online).

    Parameters
    ----------
    height_m : float, optional
        Stature for ``source="computed"`` (limits scale with it).
    sides : tuple of str
    source : {"computed", "thesis"}
        ``computed``: from :func:`table14` at ``height_m``; ``thesis``: the minima of the
        printed Table 14 (its subject, 1.72 m), which differ in ``shoulder_rotation``
        (21 printed vs 24 computed, see docs/validation.md).

    Returns
    -------
    dict of str to float
        Positive limits in N·m keyed like the loads columns, e.g.
        ``right_shoulder_flexion_Nm``. Only the six axes Table 14 loads: shoulder
        flexion, abduction, rotation; elbow flexion; wrist flexion, deviation. Elbow
        pronation (a DOF with no Table 14 entry) and the constraint axes (elbow
        abduction, wrist pronation, sternoclavicular) have no limit and are absent.
    """
    axes = [v for k, v in THESIS_AXES.items() if k != "Ey"]
    if source == "thesis":
        lim = {v: min(abs(r[k]) for r in THESIS_TABLE14.values() if k in r) for k, v in THESIS_AXES.items() if k != "Ey"}
    elif source == "computed":
        if height_m is None:
            raise ValueError("source='computed' needs height_m")
        t = table14(float(height_m))
        lim = {}
        for ax in axes:
            vals = [abs(r[ax]) for r in t.values() if abs(r[ax]) > 1e-9]
            lim[ax] = min(vals)
    else:
        raise ValueError(f"source = {source!r}: expected 'computed' or 'thesis'")
    return {f"{s}_{ax}_Nm": float(lim[ax]) for s in sides for ax in axes}
