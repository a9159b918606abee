"""``ergocap calibrate-body`` and ``ergocap kinematics`` (thesis 2.2.2-2.3.1, 2.2.3)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ._common import (JSON_HELP, emit_json, emit_table, errors, note, parse_trial_spec, pipeline, warn,
                      write_angles)
from .main import app

_HEADING_HELP = ("Heading method for every trial: none, magnetometer (per recording from the magnetometers, "
                 "ergocap.heading), vqf9d (re-fuse raw acc/gyr/mag online, all IMUs in one magnetic-north frame), "
                 "vqf9d_offline (acausal, batch only). Default: the suit's [heading]. The calibration records it and "
                 "kinematics, loads, assess and serve apply it.")
_LIVE_HELP = "Run the take frame by frame through the live service's path (ergocap serve, sources aside)."


@app.command("calibrate-body")
def calibrate_body(
    suit_path: Path = typer.Argument(..., metavar="SUIT.toml", help="Suit file."),
    static: list[str] = typer.Option(..., "--static", help="POSE=TRIAL[:T0-T1], POSE in tpose|npose|cpose; window defaults to the first second."),
    functional: list[str] = typer.Option([], "--functional", help="MOVEMENT=TRIAL[:T0-T1] (elbow_flexion, elbow_pronation, wrist_flexion, wrist_deviation, knee_flexion, ankle_flexion, ankle_inversion)."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Stature in metres (for segment lengths and the C-pose)."),
    model: Optional[str] = typer.Option(None, "--model", help="drillis_contini (default), deleva_male, deleva_female."),
    accelerometer: bool = typer.Option(False, "--accelerometer-up", help="Take the vertical from the accelerometer instead of the fusion frame."),
    heading: Optional[str] = typer.Option(None, "--heading-alignment", help=_HEADING_HELP),
    heading_trials: list[Path] = typer.Option([], "--heading-trial", help="Further TRIAL of the session for the heading "
                                              "stage's magnetometer prior only (e.g. arm movements that turn the upper-arm IMU)."),
    output: Path = typer.Option(..., "-o", "--output", help="Calibration JSON to write."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Sensor-to-segment calibration from static poses and functional movements."""
    from ..calibration import MOVEMENTS, POSES

    with errors():
        p = pipeline(suit_path, height_m=height_m, body_model=model)
        statics, funcs = {}, {}
        for spec in static:
            pose, path, win = parse_trial_spec(spec, POSES, "--static")
            statics[pose] = (path, win or (0.0, 1.0))
        for spec in functional:
            mv, path, win = parse_trial_spec(spec, tuple(MOVEMENTS), "--functional")
            funcs[mv] = (path, win)
        before = len(p.notes)
        cal = p.calibrate(statics, funcs, heading=heading, use_accelerometer=accelerometer, heading_trials=heading_trials)
        for n in p.notes[before:]:  # what the heading method found in the trials
            warn(n)
        for w in cal.warnings:
            warn(f"calibration: {w}")
        output.parent.mkdir(parents=True, exist_ok=True)
        cal.save(output)
    note(f"body calibration → {output} ({cal.domain.describe()})")
    quality = {}
    rows = []
    for seg, sc in cal.segments.items():
        q = sc.quality
        st = q.get("static", q)
        plan = {k: v["planarity"] for k, v in q.items() if isinstance(v, dict) and "planarity" in v}
        quality[seg] = {"method": sc.method, "static_spread_deg": st.get("spread_deg"), "planarity": plan,
                        "change_deg": q.get("change_deg")}
        rows.append([seg, sc.method, f"{st.get('spread_deg', float('nan')):.2f}",
                     " ".join(f"{v:.3f}" for v in plan.values()) or "-",
                     f"{q['change_deg']:.1f}" if "change_deg" in q else "-"])
    if as_json:
        emit_json({"calibration": str(output), "domain": cal.domain.describe(), "segments": quality})
    else:
        emit_table(f"body calibration → {output}", ["segment", "method", "static spread °", "planarity", "change °"],
                   rows)


@app.command("kinematics")
def kinematics(
    trial: Path = typer.Argument(..., metavar="TRIAL", help="Trial file or folder of per-sensor files."),
    suit_path: Path = typer.Option(..., "--suit", help="Suit file."),
    calibration: Path = typer.Option(..., "--calibration", help="Body calibration JSON."),
    output: Path = typer.Option(..., "-o", "--output", help="Joint angles, .csv or .parquet."),
    positions: Optional[Path] = typer.Option(None, "--positions", help="Segment positions CSV (m, in VCS)."),
    bvh: Optional[Path] = typer.Option(None, "--bvh", help="BVH animation."),
    mot: Optional[Path] = typer.Option(None, "--mot", help="OpenSim .mot of the joint angles."),
    mot_model: Optional[Path] = typer.Option(None, "--mot-model", help="Write --mot in this OpenSim model's coordinates "
                                             "(.osim; see ergocap export)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="PNG plot of the joint angles."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Override the stature of the calibration."),
    live: bool = typer.Option(False, "--live", help=_LIVE_HELP),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Joint angles and segment positions of a trial (in the calibration's heading frame)."""
    with errors():
        p = pipeline(suit_path, calibration, height_m=height_m)
        rec = p.read(trial)
        if live:
            from ..service.offline import run_offline

            run = run_offline(p, rec)
            res = run.kinematics()
            _report_live(run)
        else:
            from ..pipeline.pipeline import kinematics_notes

            res = p.kinematics(rec)
            for n in kinematics_notes(res):
                warn(f"{trial}: {n}")
        write_angles(res, p.body, output, positions, bvh, None if mot_model else mot, plot, title=trial.name)
        model_mot = None
        if mot_model is not None:
            from .cmd_export import kinematics_model_mot

            model_mot = kinematics_model_mot(res, p.body, mot_model, mot, trial.stem or trial.name, as_json)
    gaps = int((~res.valid).sum())
    note(f"{res.time_s.size} frames, {len(res.angle_names)} angles → {output}"
         + (f" ({gaps} sensor-samples missing, written as empty cells)" if gaps else ""))
    if as_json:
        import numpy as np

        deg = np.degrees(res.angles_rad)
        ok = np.isfinite(deg)
        emit_json({"output": str(output), "frames": int(res.time_s.size), "duration_s": float(res.time_s[-1] - res.time_s[0])
                   if res.time_s.size else 0.0, "missing_sensor_samples": gaps,
                   "angles_deg": {n: {"min": float(np.min(deg[ok[:, i], i])) if ok[:, i].any() else None,
                                      "max": float(np.max(deg[ok[:, i], i])) if ok[:, i].any() else None,
                                      "missing_frames": int((~ok[:, i]).sum())}
                                  for i, n in enumerate(res.angle_names)},
                   "files": {k: str(v) for k, v in (("positions", positions), ("bvh", bvh), ("mot", mot), ("plot", plot))
                             if v is not None}}
                  | ({"mot_model": {"model": str(mot_model), "mapping": model_mot["mapping"], "motion": model_mot["motion"]}}
                     if model_mot is not None else {}))


def _report_live(run) -> None:
    """One line on what the live path did (frames, drops, warnings raised)."""
    st = run.service.pipeline.stats
    raised = run.service.alerts.counts.get("raised", 0)
    note(f"live path: {st.frames} frames through ergocap serve's engine ({st.frames_dropped} dropped, "
         f"{st.heading_gaps} without a heading), {raised} warnings raised")
