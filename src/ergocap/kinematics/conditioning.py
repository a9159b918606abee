"""Where a joint's Euler decomposition is ill-conditioned: the spans near its gimbal lock.

Every three-angle decomposition has a singularity. In the Tait-Bryan sequences of
``docs/conventions.md`` (ZXY for shoulder, hip, knee, ankle, trunk and neck) it is the
middle angle at ±90°: the first and third axes line up and only one combination of the
first and third angles is defined. Near it, an orientation error of δ moves the first and
third angles by up to δ / cos(middle) each — 5.8 δ at 80° of shoulder abduction — and the
two can swap tens of degrees between them while the orientation barely changes. The
angles are still the right decomposition of the orientation; what they no longer are is a
robust reading of flexion and axial rotation, so a report says where this happened.

Only joints whose middle angle is one of their named DOFs are checked (elbow and wrist
keep theirs, the carrying angle and the radio-ulnar twist, far from ±90°).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .angles import JOINTS, dof_names

__all__ = ["DEFAULT_MARGIN_DEG", "GimbalLock", "near_gimbal_lock", "gimbal_lock_notes", "ScoringAngles"]

#: Middle angle within this of ±90°: the first and third angles' error gain exceeds 3.9 (on the
#: shoulder-abduction trial 14 their RMSE against optical angles is 2.6-2.9° below 60° of
#: abduction, 28-30° at 70-75°, 47-55° at 75-80°: docs/validation.md).
DEFAULT_MARGIN_DEG = 15.0


@dataclass(frozen=True)
class GimbalLock:
    """One joint's samples near its decomposition's singularity.

    Attributes
    ----------
    joint : str
        ``<side>_<joint>`` (``right_shoulder``) or the midline joint's name.
    middle : str
        The DOF that is the middle angle (``right_shoulder_abduction``).
    outer : tuple of str
        The two DOFs that are ill-conditioned there (first and third angles).
    sequence : str
        The decomposition (``ZXY``).
    mask : numpy.ndarray of bool, shape (N,)
        True where the middle angle is within the margin of ±90°.
    """

    joint: str
    middle: str
    outer: tuple[str, ...]
    sequence: str
    mask: NDArray[np.bool_]

    @property
    def elevation(self) -> str | None:
        """The DOF the ergonomic scorers read as the segment's elevation in the span
        (:class:`ScoringAngles`): the first angle when it is a flexion, else None."""
        return self.outer[0] if self.outer[0].endswith("_flexion") else None


def near_gimbal_lock(angle_names: Sequence[str], angles_rad: ArrayLike,
                     margin_deg: float = DEFAULT_MARGIN_DEG) -> list[GimbalLock]:
    """Per joint, the samples whose middle Euler angle is within ``margin_deg`` of ±90°.

    Parameters
    ----------
    angle_names : sequence of str
        Column names of ``angles_rad`` (``KinematicsResult.angle_names``).
    angles_rad : array_like, shape (N, D)
    margin_deg : float
        Distance from ±90° below which the decomposition counts as ill-conditioned.

    Returns
    -------
    list of GimbalLock
        One entry per joint whose middle angle is among the columns (NaN samples are not
        near anything), in the order of :data:`ergocap.kinematics.JOINTS`.
    """
    if not 0.0 < margin_deg < 90.0:
        raise ValueError(f"margin_deg must be in (0, 90), got {margin_deg!r}")
    a = np.asarray(angles_rad, dtype=float)
    names = list(angle_names)
    if a.ndim != 2 or a.shape[1] != len(names):
        raise ValueError(f"angles_rad must be (N, {len(names)}) for {len(names)} names, got {a.shape}")
    limit = math.radians(90.0 - margin_deg)
    out = []
    for joint, jd in JOINTS.items():
        middle = [d for d, i, _ in jd.dofs if i == 1]
        if not middle:
            continue
        for side in ("right", "left", ""):
            cols = dict(zip((d for d, _, _ in jd.dofs), dof_names(joint, side)))
            if cols[middle[0]] not in names:
                continue
            m = a[:, names.index(cols[middle[0]])]
            with np.errstate(invalid="ignore"):
                mask = np.abs(m) > limit
            outer = tuple(cols[d] for d, i, _ in jd.dofs if i != 1)
            out.append(GimbalLock(f"{side}_{joint}" if side else joint, cols[middle[0]], outer, jd.sequence, mask))
    return out


def _spans(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``[start, stop)`` index pairs of the True runs."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def gimbal_lock_notes(time_s: ArrayLike, angle_names: Sequence[str], angles_rad: ArrayLike,
                      margin_deg: float = DEFAULT_MARGIN_DEG) -> list[str]:
    """Report notes for the joints that came near their decomposition's singularity.

    Parameters
    ----------
    time_s : array_like, shape (N,)
    angle_names, angles_rad, margin_deg
        As :func:`near_gimbal_lock`.

    Returns
    -------
    list of str
        One sentence per joint that did (how long, how many spans, the first), empty when
        none did.
    """
    t = np.asarray(time_s, dtype=float)
    dt = None
    notes = []
    for g in near_gimbal_lock(angle_names, angles_rad, margin_deg):
        if not g.mask.any():
            continue
        if dt is None:  # when a note is written: np.median imports numpy.ma (0.01 CPU s) on its first call
            dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        spans = _spans(g.mask)
        dur = float(g.mask.sum()) * dt
        label = g.joint.replace("_", " ")
        mid = g.middle.rsplit("_", 1)[1]
        outer = " and ".join(o.rsplit("_", 1)[1] for o in g.outer)
        notes.append(
            f"{label}: {mid} within {margin_deg:g}° of ±90° for {dur:.1f} s ({100.0 * g.mask.mean():.0f} % of the take, "
            f"{len(spans)} span{'s' if len(spans) > 1 else ''} from {t[spans[0][0]]:.1f} s): the gimbal lock of its "
            f"{g.sequence} decomposition, where {outer} are ill-conditioned (only one combination of the two is defined; "
            f"a degree of orientation error moves each by up to {1.0 / math.sin(math.radians(margin_deg)):.0f}°). "
            f"Their values there are not a robust reading of either motion"
            + (f"; the ergonomic scores read the {g.outer[0].rsplit('_', 1)[1]} there as the segment's elevation "
               f"({90 - margin_deg:g}-{90 + margin_deg:g}°: raised to the side)." if g.elevation else "."))
    return notes


class ScoringAngles:
    """The joint angles the ergonomic scorers read: the decomposition's, made robust near its lock.

    RULA, REBA and OCRA bin the first angle of a ZXY joint (shoulder, hip, trunk, neck
    flexion). Within ``margin_deg`` of the lock (the middle angle near ±90°: for the
    shoulder, the arm raised to the side) that angle is the sagittal projection of a
    segment pointing nearly sideways: noise and small orientation errors swing it widely
    (on trial 14 it reads 50-160° at each abduction to 80°; with 1.5° of noise an arm held
    at 86° swings by more than 40° and into extension: tests). There the scorers read the segment's *elevation* instead, the
    angle between its long axis and the parent's, ``acos(cos(flexion) · cos(middle))``: it
    depends on the ill-conditioned angle only through ``cos(flexion) · cos(middle)``, whose
    second factor is below ``sin(margin)``, so it is well-conditioned (between 90° ∓ margin
    and 90° ± margin: "raised to shoulder height", which is what the scorers' bins ask).
    Outside the spans the angles are passed through unchanged; the kinematics output is
    never altered (the report's note says where this applies).

    Parameters
    ----------
    angle_names : sequence of str
        Column names of the angle blocks that will be passed (``KinematicsResult.angle_names``).
    margin_deg : float
        As :func:`near_gimbal_lock`.
    """

    def __init__(self, angle_names: Sequence[str], margin_deg: float = DEFAULT_MARGIN_DEG) -> None:
        names = list(angle_names)
        self.margin_deg = float(margin_deg)
        self._limit = math.radians(90.0 - margin_deg)
        probe = np.zeros((1, len(names)))
        # (first-angle column, middle-angle column) of every checked joint whose first DOF is a flexion.
        self.pairs = [(names.index(g.elevation), names.index(g.middle))
                      for g in near_gimbal_lock(names, probe, margin_deg) if g.elevation]
        self._mid_cols = [mc for _, mc in self.pairs]

    def __call__(self, angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """Angles for scoring, ``(N, D)`` radians: the input itself when no sample is near a lock.

        Parameters
        ----------
        angles_rad : numpy.ndarray, shape (N, D)

        Returns
        -------
        numpy.ndarray, shape (N, D)
            A copy with the first angle replaced by the elevation where the middle angle is
            within the margin of ±90°; NaN samples stay NaN.
        """
        if not self.pairs:
            return angles_rad
        # One test over every joint's middle angle (the live path calls this every tick and
        # almost always finds nothing); a NaN compares False, so it is never near.
        near_all = np.abs(angles_rad[:, self._mid_cols]) > self._limit
        if not near_all.any():
            return angles_rad
        out = angles_rad.copy()
        for k, (fc, mc) in enumerate(self.pairs):
            near = near_all[:, k]
            if near.any():
                out[near, fc] = np.arccos(np.clip(np.cos(angles_rad[near, fc]) * np.cos(angles_rad[near, mc]),
                                                  -1.0, 1.0))
        return out
