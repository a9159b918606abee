"""Traffic lights per body region: what the OCRA posture multiplier says of each joint, in three colours.

The OCRA posture multiplier PoM is the lowest of the joint multipliers (shoulder, elbow,
wrist, hand; thesis Table 8), each set by the share of the cycle spent in that joint's
awkward postures. A region's light reads that joint multiplier:

- green: 1.0 (no awkward posture for a quarter of the time or more);
- yellow: 0.7 (…between a quarter and a half of the time, or of the "late" schedule's band);
- red: 0.6 or less (more than half the time).

The trunk and the neck are not part of OCRA. When their angles are measured, their
light is ergocap's convention, stated wherever it is shown: the share of time in REBA's
flexed classes (trunk > 20°, neck > 20°; Hignett & McAtamney 2000) on OCRA's time
schedule (< 25 % green, 25–50 % yellow, > 50 % red). A region without its angles is
"not measured", never green.

:class:`AxialExposure` counts the trunk and neck frames (chunk-invariant, like the OCRA
stages), :func:`region_lights` makes the lights, batch (:func:`~ergocap.ergonomics.assess`)
and live (:class:`~ergocap.live.ocra_stage.OcraStage`) alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .ocra import schedule_multiplier
from .ocra_tables import OcraTables, get_tables

__all__ = ["AXIAL_REGIONS", "AxialRegion", "AxialExposure", "region_lights", "LIGHTS", "level_of_multiplier"]

#: Light names by level.
LIGHTS = ("green", "yellow", "red")

_JOINTS = ("shoulder", "elbow", "wrist", "hand")


@dataclass(frozen=True)
class AxialRegion:
    """A region OCRA does not score: its angle and the threshold of its flexed class."""

    name: str
    angle: str
    threshold_deg: float
    label: str


#: Trunk and neck: REBA's flexed classes (trunk flexion > 20° scores 3, neck > 20° scores 2).
AXIAL_REGIONS: tuple[AxialRegion, ...] = (
    AxialRegion("trunk", "trunk_flexion", 20.0, "trunk flexion > 20°"),
    AxialRegion("neck", "neck_flexion", 20.0, "neck flexion > 20°"),
)
AXIAL_SOURCE = ("REBA flexed classes (Hignett & McAtamney 2000) on OCRA's time schedule "
                "(< 25 % green, 25-50 % yellow, > 50 % red): ergocap's convention, not part of OCRA")


def level_of_multiplier(m: float | None) -> int | None:
    """0 green (1.0), 1 yellow (0.7 up to 1.0), 2 red (below 0.7); None when not measured."""
    if m is None or m != m:
        return None
    return 0 if m >= 1.0 else 1 if m >= 0.7 else 2


class AxialExposure:
    """Frames of the trunk and neck beyond their flexed-class threshold (any number of chunks)."""

    def __init__(self, angle_names: Sequence[str]) -> None:
        names = list(angle_names)
        self.regions = [(r, names.index(r.angle)) for r in AXIAL_REGIONS if r.angle in names]
        self.beyond = {r.name: 0 for r, _ in self.regions}
        self.valid = {r.name: 0 for r, _ in self.regions}

    def update(self, angles_rad: ArrayLike) -> None:
        """Add ``(n, D)`` frames in the constructor's angle order."""
        a = np.asarray(angles_rad, float)
        for r, c in self.regions:
            d = np.degrees(a[:, c])
            ok = np.isfinite(d)
            self.valid[r.name] += int(ok.sum())
            self.beyond[r.name] += int(np.count_nonzero(d[ok] > r.threshold_deg))

    def share(self, name: str) -> float | None:
        """Share of valid frames beyond the threshold (None when not measured)."""
        n = self.valid.get(name, 0)
        return self.beyond[name] / n if n else None


def region_lights(posture: Mapping[str, Any], axial: AxialExposure | None = None,
                  tables: OcraTables | None = None) -> dict[str, dict[str, Any]]:
    """The light of every body region.

    Parameters
    ----------
    posture : mapping
        Limb → :class:`~ergocap.ergonomics.ocra.PostureResult` (the limbs assessed).
    axial : AxialExposure, optional
        Trunk and neck counts; absent regions are "not measured".
    tables : OcraTables, optional
        For the trunk and neck schedule (the "early" posture schedule).

    Returns
    -------
    dict
        ``{"right_shoulder": {"label", "level" (0-2 or None), "light", "why", "source"}, …, "trunk": …, "neck": …}``
        in reading order: each arm's joints, then trunk and neck.
    """
    tb = tables or get_tables()
    out: dict[str, dict[str, Any]] = {}
    for side in ("right", "left"):
        pr = posture.get(side)
        for joint in _JOINTS:
            key = f"{side}_{joint}"
            label = f"{side.capitalize()} {joint}"
            if pr is None:
                out[key] = _light(label, None, "arm not measured", "")
                continue
            m = pr.joint_multipliers.get(joint)
            shares = {k: v for k, v in pr.shares.get(joint, {}).items() if v is not None}
            if m is None:
                why = ("grip not given in the task file" if joint == "hand" else
                       f"{joint} angles not measured")
                out[key] = _light(label, None, why, pr.source)
                continue
            if shares:
                k, v = max(shares.items(), key=lambda kv: kv[1])
                why = f"{pr.labels.get(k, k.replace('_', ' '))} {100 * v:.0f} % of the time: multiplier {m:.2f}"
            else:
                why = f"multiplier {m:.2f}"
            out[key] = _light(label, level_of_multiplier(m), why, pr.source)
    sched = tb.posture_schedules.value["early"]
    for r in AXIAL_REGIONS:
        sh = axial.share(r.name) if axial is not None else None
        if sh is None:
            out[r.name] = _light(r.name.capitalize(), None, f"{r.angle.replace('_', ' ')} not measured", AXIAL_SOURCE)
        else:
            lvl = level_of_multiplier(schedule_multiplier(sh, sched))
            out[r.name] = _light(r.name.capitalize(), lvl, f"{r.label} {100 * sh:.0f} % of the time", AXIAL_SOURCE)
    return out


def _light(label: str, level: int | None, why: str, source: str) -> dict[str, Any]:
    return {"label": label, "level": level, "light": "not measured" if level is None else LIGHTS[level], "why": why,
            "source": source}
