"""Muscle activity → %MVC per joint → the OCRA force multiplier (thesis 3.2.2, Eq. 10, Table 12).

The thesis substitutes the EMG's %MVC with the activity ``A`` of the model's muscles
(force over maximal isometric force; here activation, force over the capacity at full
activation) and takes, per joint, its most active muscle: ``%MVC_j = 1/T Σ Δt max(A_j)``
(Eq. 10; every frame is one Δt). The limb's force multiplier is that of its worst joint
(thesis 3.4.4: "the maximal value is of the right shoulder", FoM from it), through
ergocap's own Table 12 code (:class:`ergocap.ergonomics.ocra.ForceExposure`: mean,
interpolation and the peak rule).

Worked value (3.3.3, a golden test): supraspinatus 0.45 during the drilling half of the
cycle, near zero otherwise → 22.5 %MVC → FoM 0.65 (Table 12 read by column).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .activity import MuscleActivity

__all__ = ["MuscleForce", "force_from_activity"]

Array = NDArray[np.float64]


@dataclass
class MuscleForce:
    """The force multiplier of one limb from muscle activity, and what drives it.

    Attributes
    ----------
    limb : str
    multiplier : float
        FoM (Table 12).
    how : str
        One line for the report's source column.
    joint : str
        The joint that sets it (highest %MVC, or the peak rule).
    joint_mvc_pct : dict of str to float
        Mean %MVC of each joint (Eq. 10).
    joint_multiplier : dict of str to float
    drivers : list of dict
        The driving joint's muscles, most active first: ``muscle``, ``mean_pct``,
        ``peak_pct``, ``share_most_active`` (share of frames it is the joint's most
        active muscle).
    mvc_pct : numpy.ndarray, shape (N,)
        The driving joint's per-frame %MVC.
    time_s : numpy.ndarray, shape (N,)
    model : str
    notes : list of str
    """

    limb: str
    multiplier: float
    how: str
    joint: str
    joint_mvc_pct: dict[str, float]
    joint_multiplier: dict[str, float]
    drivers: list[dict[str, Any]]
    mvc_pct: Array
    time_s: Array
    model: str
    notes: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """JSON-ready form (``assess --json``)."""
        return {"limb": self.limb, "force_multiplier": self.multiplier, "how": self.how, "joint": self.joint,
                "joint_mvc_pct": self.joint_mvc_pct, "joint_multiplier": self.joint_multiplier,
                "drivers": self.drivers, "model": self.model, "notes": self.notes}


def force_from_activity(activity: MuscleActivity, limb: str = "right", tables=None, interpolation: str = "linear",
                        top: int = 3) -> MuscleForce:
    """Force multiplier of a limb from its muscle activity.

    Parameters
    ----------
    activity : MuscleActivity
    limb : str
        The limb the model's muscles belong to.
    tables : OcraTables, optional
    interpolation : {"linear", "column"}
        Table 12 between its columns, or the column at or below (as the thesis's 3.3.3).
    top : int
        How many driving muscles to list.

    Raises
    ------
    ValueError
        When every frame is a gap.
    """
    from ..ergonomics.ocra import ForceExposure
    from ..ergonomics.ocra_tables import get_tables

    tables = tables or get_tables()
    ja = activity.joint_activity()
    if not ja:
        raise ValueError(f"{activity.model}: no muscle crosses a balanced coordinate")
    mvc, fom, how = {}, {}, {}
    for j, a in ja.items():
        fe = ForceExposure(tables, interpolation)
        fe.update(100.0 * a)
        if fe.frames == 0:
            raise ValueError(f"{activity.model}: no frame with muscle activity (all gaps)")
        mvc[j] = fe.mean_pct
        fom[j], how[j] = fe.multiplier()
    joint = min(fom, key=lambda k: (fom[k], -mvc[k]))
    names = activity.muscle_names
    cols = [i for i, m in enumerate(names) if joint in activity.muscle_joints[m]]
    a = activity.activation[:, cols]
    ok = np.isfinite(a).all(axis=1)
    most = np.argmax(a[ok], axis=1) if ok.any() else np.array([], int)
    order = np.argsort(-np.nanmean(a, axis=0))[:top]
    drivers = [{"muscle": names[cols[k]], "mean_pct": float(100 * np.nanmean(a[:, k])),
                "peak_pct": float(100 * np.nanmax(a[:, k])),
                "share_most_active": float(np.mean(most == k)) if most.size else 0.0} for k in order]
    lead = drivers[0]["muscle"] if drivers else "?"
    line = (f"muscle activity ({activity.model}, static optimisation): {joint} {how[joint]}, "
            f"driven by {lead} (thesis Eq. 10)")
    notes = list(activity.notes)
    rf = int(activity.reserve_frames().sum())
    if rf:
        notes.append(f"{rf} frames needed reserve moments: the muscles alone could not produce the joint moments "
                     "there, so activity (and %MVC) is underestimated on those frames")
    return MuscleForce(limb, float(fom[joint]), line, joint, mvc, {k: float(v) for k, v in fom.items()}, drivers,
                       100.0 * ja[joint], activity.time_s, activity.model, notes)
