"""The assessment of one recording: OCRA posture and force exposure, index and checklist, RULA, REBA.

The stages are the ergonomics package's own, and both paths run them:

- batch, :func:`assess`: each stage updated once with the whole take;
- live, :meth:`ergocap.pipeline.Pipeline.run_live` (``assess --live``): the live engine's
  stages updated tick by tick (:class:`~ergocap.live.ocra_stage.OcraStage`,
  :class:`~ergocap.live.scores.IndexScoreStage`).

The stages are chunk-invariant, and :func:`assessment_from_stages` turns either into the
same :class:`Assessment` (the OCRA index, the checklist, the verdict), so the two give
the same numbers. :mod:`ergocap.ergonomics.report` renders it as HTML.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, InputError
from ..kinematics.conditioning import ScoringAngles
from .ocra import (ForceExposure, PostureConfig, PostureExposure, compute_ocra, detect_cycles, mvc_from_torques,
                   ocra_checklist, torque_part_summary, torques_for_force)
from .ocra_tables import get_tables
from .reba import RebaConfig, reba_scores
from .regions import AxialExposure, region_lights
from .rula import RulaConfig, rula_scores
from .task import TaskFile

__all__ = ["Assessment", "assess", "assessment_from_stages", "arm_limbs", "MAX_GAP_SHARE", "BAND_ORDER"]

#: Above this share of frames with gaps in a limb's angles, the posture share would rest
#: on too little of the recording: :func:`assess` refuses (the report states smaller gaps).
MAX_GAP_SHARE = 0.2

BAND_ORDER = {"green": 0, "yellow": 1, "light_red": 2, "red": 3, "purple": 4}


def arm_limbs(names: Sequence[str]) -> list[str]:
    """The sides with an upper-limb angle (shoulder, elbow or wrist): OCRA's limbs."""
    return [limb for limb in ("right", "left")
            if any(n.startswith(limb + "_") and n.split("_")[1] in ("shoulder", "elbow", "wrist") for n in names)]


@dataclass
class Assessment:
    """Everything the report shows; :meth:`summary` is its JSON form.

    Attributes
    ----------
    trial : str
    time_s : numpy.ndarray, shape (N,)
    angle_names : tuple of str
    angles_rad : numpy.ndarray, shape (N, D)
    ocra : dict
        Limb → :class:`~ergocap.ergonomics.ocra.LimbOcra`.
    posture : dict
        Limb → :class:`~ergocap.ergonomics.ocra.PostureResult` (limbs with angles).
    checklist : dict
    rula, reba : dict
        Side → per-frame result.
    cycles : dict
    torques : dict or None
        ``{"time_s", "names", "torques_Nm", "external_Nm" (or None), "limits_Nm", "force_from",
        "mvc_pct": {limb: (N,)}}``: the whole moments, their external-wrench part, which of
        the two the %MVC came from (the task's ``force_from_torques``).
    notes : list of str
    regions : dict
        Body region → its traffic light (:func:`~ergocap.ergonomics.regions.region_lights`).
    """

    trial: str
    task_source: str
    table_version: str
    time_s: NDArray[np.float64]
    angle_names: tuple[str, ...]
    angles_rad: NDArray[np.float64]
    ocra: dict[str, Any]
    posture: dict[str, Any]
    checklist: dict[str, Any]
    rula: dict[str, Any]
    reba: dict[str, Any]
    cycles: dict[str, Any]
    torques: dict[str, Any] | None
    notes: list[str] = field(default_factory=list)
    regions: dict[str, Any] = field(default_factory=dict)
    muscles: dict[str, Any] | None = None  # limb → ergocap.muscles.MuscleForce (assess --muscles)

    def not_measured(self) -> dict[str, list[str]]:
        """What the verdict does not rest on, in words: ``{"regions": [...], "scored_neutral": [...],
        "taken_as_absent": [...]}`` (body regions without angles, the RULA/REBA parts scored as
        neutral, the OCRA postures not measured and so taken as absent)."""
        regions = [v["label"] + (f" ({v['why']})" if v.get("why") else "") for v in self.regions.values()
                   if v["level"] is None]
        neutral = sorted({n for side in self.rula for n in set(self.rula[side].assumed) | set(self.reba[side].assumed)})
        absent = [f"{limb}: {m}" for limb, pr in self.posture.items() for m in pr.missing]
        return {"regions": regions, "scored_neutral": [n.replace("_", " ") for n in neutral], "taken_as_absent": absent}

    def verdict(self) -> tuple[str, list[str]]:
        """Traffic light (the worst OCRA 3-band class of the limbs) and what drives it."""
        worst, drivers = "green", []
        for limb, r in self.ocra.items():
            if BAND_ORDER[r.risk_band] > BAND_ORDER[worst]:
                worst = r.risk_band
        for limb, r in self.ocra.items():
            m = r.multipliers
            # The lowest multipliers cut RTA most: name them, and the frequency against kf.
            mults = sorted(((m[k], k) for k in ("force_multiplier", "posture_multiplier", "repetitiveness_multiplier",
                                                "additional_multiplier", "recovery_multiplier", "duration_multiplier")),
                           key=lambda x: x[0])
            low = [f"{k.replace('_multiplier', '')} {v:.2f}" for v, k in mults if v < 1.0][:3]
            txt = (f"{limb}: OCRA {r.ocra_index:.2f} ({r.risk_band}); {m['frequency_per_min']:.1f} actions/min "
                   f"against {m['kf']:.0f} reference")
            if low:
                txt += "; lowest multipliers: " + ", ".join(low)
            pr = self.posture.get(limb)
            if pr is not None and pr.multiplier < 1.0:
                txt += f"; posture driven by {pr.driver}"
            drivers.append(txt)
        return worst, drivers

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (``ergocap assess --json``)."""
        worst, drivers = self.verdict()
        out: dict[str, Any] = {
            "trial": self.trial, "task": self.task_source, "table_version": self.table_version,
            "frames": int(self.time_s.size),
            "duration_s": float(self.time_s[-1] - self.time_s[0]) if self.time_s.size else 0.0,
            "verdict": worst, "drivers": drivers,
            "ocra": {k: v.to_dict() for k, v in self.ocra.items()},
            "posture": {k: {"multiplier": v.multiplier, "driver": v.driver, "joint_multipliers": v.joint_multipliers,
                            "shares": v.shares, "gap_share": v.gap_share, "not_measured": v.missing}
                        for k, v in self.posture.items()},
            "ocra_checklist": self.checklist,
            "rula": {k: v.summary() for k, v in self.rula.items()},
            "reba": {k: v.summary() for k, v in self.reba.items()},
            "cycles": self.cycles, "notes": self.notes,
            "regions": self.regions, "not_measured": self.not_measured(),
        }
        if self.torques is not None:
            tq = self.torques
            out["torques"] = {"limits_Nm": tq["limits_Nm"], "force_from": tq.get("force_from", "total"),
                              "mean_mvc_pct": {k: float(np.nanmean(v)) for k, v in tq["mvc_pct"].items()},
                              "axes": torque_part_summary(tq["names"], tq["torques_Nm"], tq.get("external_Nm"),
                                                          tq["limits_Nm"])}
        if self.muscles:
            out["muscles"] = {k: v.summary() for k, v in self.muscles.items()}
        return out


def assess(time_s: NDArray[np.float64], angle_names: Sequence[str], angles_rad: NDArray[np.float64], task: TaskFile,
           trial: str = "", torques: Mapping[str, Any] | None = None,
           rula_config: Mapping[str, Any] | None = None, reba_config: Mapping[str, Any] | None = None,
           max_gap_share: float = MAX_GAP_SHARE, muscles: Mapping[str, Any] | None = None) -> Assessment:
    """Assess one recording against a task file (the batch path: every stage on the whole take).

    Parameters
    ----------
    time_s : array, shape (N,)
    angle_names : sequence of str
    angles_rad : array, shape (N, D)
    task : TaskFile
        The recording is taken to show its first task.
    trial : str
        Label for the report.
    torques : mapping, optional
        ``{"time_s": (N,), "names": [...], "torques_Nm": (N, J), "external_Nm": (N, J),
        "limits_Nm": {name: limit}}`` on the same clock as the angles; gives the force
        multiplier (Eq. 11) of limbs whose task entry has no force_multiplier, from the
        part the task's ``force_from_torques`` names (``external_Nm``, the external
        wrench's moments, by default; see :func:`~ergocap.ergonomics.ocra.torques_for_force`).
    rula_config, reba_config : mapping, optional
        Fields of :class:`RulaConfig` / :class:`RebaConfig` (side excluded).
    max_gap_share : float
    muscles : mapping, optional
        Limb → :class:`ergocap.muscles.MuscleForce` (force multiplier from muscle
        activity, thesis Eq. 10); takes precedence over the torques' for those limbs.

    Raises
    ------
    InputError
        Too many gaps in a limb's angles, torques on another clock, or a multiplier with
        neither a value in the task file nor a measurement.
    """
    t = np.asarray(time_s, float)
    a = np.asarray(angles_rad, float)
    names = tuple(angle_names)
    tb = get_tables(task.table_version)
    sa = ScoringAngles(names)(a)  # the scorers' reading near a decomposition's lock (kinematics.conditioning)
    posture = {}
    for limb in arm_limbs(names):
        pe = PostureExposure(PostureConfig(limb, names, tb))
        pe.update(sa)
        posture[limb] = pe
    force, mvc = {}, {}
    if torques is not None:
        tt = np.asarray(torques["time_s"], float)
        if tt.shape != t.shape or np.nanmax(np.abs(tt - t)) > 0.5 * float(np.median(np.diff(t))):
            raise InputError(f"{trial}: the torques are not on the angles' clock "
                             f"({tt.size} vs {t.size} samples); resample them first")
        used = torques_for_force(torques["torques_Nm"], torques.get("external_Nm"), task.force_from_torques,
                                 trial or "torques")
        for limb in ("right", "left"):
            try:
                m, _ = mvc_from_torques(used, torques["names"], torques["limits_Nm"], limb)
            except ConfigError:  # no torque of this limb has a limit: its force is not measured
                continue
            fe = ForceExposure(tb, task.force_interpolation)
            fe.update(m)
            force[limb] = fe
            mvc[limb] = m
    rula, reba = {}, {}
    for side in ("right", "left"):
        if f"{side}_shoulder_flexion" in names:
            rula[side] = rula_scores(sa, names, RulaConfig(side=side, **dict(rula_config or {})))
            reba[side] = reba_scores(sa, names, RebaConfig(side=side, **dict(reba_config or {})))
    tq = None
    if torques is not None:
        tq = dict(torques)
        tq["mvc_pct"] = mvc
        tq["force_from"] = task.force_from_torques
    return assessment_from_stages(trial, task, t, names, a, posture, force, rula, reba, tq, max_gap_share, muscles)


def assessment_from_stages(trial: str, task: TaskFile, time_s: NDArray[np.float64], angle_names: Sequence[str],
                           angles_rad: NDArray[np.float64], posture: Mapping[str, PostureExposure],
                           force: Mapping[str, ForceExposure], rula: Mapping[str, Any], reba: Mapping[str, Any],
                           torques: Mapping[str, Any] | None = None,
                           max_gap_share: float = MAX_GAP_SHARE, muscles: Mapping[str, Any] | None = None) -> Assessment:
    """The assessment from the stages' state after a whole take (batch or live).

    Parameters
    ----------
    trial : str
    task : TaskFile
    time_s, angle_names, angles_rad
        The take's joint angles (for cycle detection and the report's figures).
    posture : mapping of limb to PostureExposure
    force : mapping of limb to ForceExposure
        Limbs with a measured %MVC (from torques).
    rula, reba : mapping of side to the per-frame scorer result
    torques : mapping, optional
        As :func:`assess` takes it, with ``"mvc_pct"`` per limb (for the report).
    max_gap_share : float
    muscles : mapping, optional
        See :func:`assess`.

    Raises
    ------
    InputError
        See :func:`assess`.
    """
    t = np.asarray(time_s, float)
    a = np.asarray(angles_rad, float)
    names = tuple(angle_names)
    tb = get_tables(task.table_version)
    notes: list[str] = []
    measured = task.tasks[0]
    limb_notes: dict[str, list[str]] = {}
    posture_res: dict[str, Any] = {}
    for limb, pe in posture.items():
        grips = measured.limbs[limb].grips if limb in measured.limbs else {}
        pr = pe.result(grips)
        bad = {k: v for k, v in pr.gap_share.items() if v > 0}
        if any(v > max_gap_share for v in bad.values()):
            raise InputError(f"{trial}: {limb} limb angles have gaps over {100 * max_gap_share:.0f} % of the frames "
                             f"({', '.join(f'{k} {100 * v:.1f} %' for k, v in bad.items())}): posture shares would not "
                             "represent the cycle")
        if bad:
            limb_notes.setdefault(limb, []).append(
                f"{limb}: frames with gaps left out of the posture shares: "
                + ", ".join(f"{k} {100 * v:.1f} %" for k, v in bad.items()))
        posture_res[limb] = pr
    force_res: dict[str, tuple[float, str]] = {}
    for limb, fe in force.items():
        if fe.frames == 0:
            raise InputError(f"{trial}: {limb} torques are all gaps")
        force_res[limb] = fe.multiplier()
        if fe.gap_frames:
            limb_notes.setdefault(limb, []).append(
                f"{limb}: {100 * fe.gap_frames / (fe.frames + fe.gap_frames):.1f} % torque frames with gaps left out of %MVC")
    if torques is not None and force and not muscles:
        notes.append(_force_basis_note(torques))
    for limb, mf in (muscles or {}).items():  # muscle activity replaces the torque-based force level
        force_res[limb] = (mf.multiplier, mf.how)
    cols = [i for i, n in enumerate(names) if n.split("_")[1] in ("shoulder", "elbow", "wrist")]
    cyc = detect_cycles(t, a[:, cols] if cols else a)
    cyc["task_cycle_time_s"] = measured.cycle_time_s
    if measured.cycle_time_s is None:  # cycle_time_s = "measured": the detected period sets the frequency
        if cyc["period_s"] is None:
            raise InputError(f"{trial}: the task's cycle_time_s is 'measured' but no repeating cycle was found in the "
                             f"recording (autocorrelation {cyc['strength']:.2f} < 0.3): give the cycle time in seconds")
        task = task.with_cycle_time(measured.name, cyc["period_s"])
        measured = task.tasks[0]
        cyc["measured"] = True
        notes.append(f"cycle time measured from the recording: {cyc['period_s']:.2f} s ({cyc['n_cycles']} cycles, "
                     f"autocorrelation {cyc['strength']:.2f}); the action frequency follows from it")
    elif cyc["period_s"] is None:
        notes.append(f"no repeating cycle found in the recording; the task's cycle time {measured.cycle_time_s:g} s is "
                     "used unchecked")
    else:
        rel = abs(cyc["period_s"] - measured.cycle_time_s) / measured.cycle_time_s
        cyc["agrees"] = bool(rel <= 0.25)
        msg = (f"recording repeats every {cyc['period_s']:.2f} s ({cyc['n_cycles']} cycles, autocorrelation "
               f"{cyc['strength']:.2f}); task cycle time {measured.cycle_time_s:g} s")
        notes.append(msg + (": consistent" if rel <= 0.25 else f": differs by {100 * rel:.0f} %, check the task file "
                            f"(proposed cycle_time_s = {cyc['period_s']:.1f})"))
    try:
        ocra = compute_ocra(task, posture_res, force_res, measured.name, limb_notes)
    except ConfigError as e:  # a multiplier the task file neither gives nor the take measures
        raise ConfigError(f"{trial}: {e}") from None
    checklist = ocra_checklist(task, posture_res)
    for side in rula:
        assumed = sorted(set(rula[side].assumed) | set(reba[side].assumed))
        if assumed:
            notes.append(f"RULA/REBA {side} side: not measured, scored as neutral (0°): "
                         f"{', '.join(n.replace('_', ' ') for n in assumed)}")
    axial = AxialExposure(names)
    axial.update(a)
    regions = region_lights(posture_res, axial, tb)
    return Assessment(trial, task.source, tb.version, t, names, a, ocra, posture_res, checklist, dict(rula), dict(reba),
                      cyc, None if torques is None else dict(torques), notes, regions,
                      dict(muscles) if muscles else None)


def _force_basis_note(torques: Mapping[str, Any]) -> str:
    """What the measured force level stands on, in words (the report's note)."""
    if torques.get("force_from", "total") == "total":
        return ("force level: the whole joint moments (the arm's own weight and motion included) over the EN 1005-3 "
                "joint-torque limits, the worst axis per frame (thesis Eq. 11; the task file asks for the whole moment)")
    parts = torque_part_summary(torques["names"], torques["torques_Nm"], torques.get("external_Nm"),
                                torques["limits_Nm"])
    body = max(((v["body"]["peak_abs_Nm"], k) for k, v in parts.items() if "body" in v
                and np.isfinite(v["body"]["peak_abs_Nm"])), default=None)
    txt = ("force level: the joint moments of the external load at the hand over the EN 1005-3 joint-torque limits "
           "(the moments a basic force limit F_B at the hand produces), the worst axis per frame (thesis Eq. 11)")
    if body is not None:
        txt += (f"; the arm's own weight and motion (up to {body[0]:.1f} N·m, {body[1].replace('_', ' ')}) are "
                "shown apart: F_B is a force exerted at the hand, and raised arms are scored by the posture multiplier")
    return txt
