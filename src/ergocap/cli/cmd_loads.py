"""``ergocap loads`` (joint moments by Newton-Euler with a hand F/T sensor) and ``ergocap limits`` (EN 1005-3)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from ..io.table import write_table_csv
from ._common import console, emit_table, errors, pipeline
from .main import app


@app.command("loads")
def loads_cmd(
    trial: Path = typer.Argument(..., metavar="TRIAL", help="Trial file or folder of per-sensor files."),
    suit_path: Path = typer.Option(..., "--suit", help="Suit file."),
    calibration: Path = typer.Option(..., "--calibration", help="Body calibration JSON."),
    output: Path = typer.Option(..., "-o", "--output", help="Joint moments CSV: time_s, <side>_<joint>_<axis>_Nm."),
    wrench: Optional[Path] = typer.Option(None, "--wrench", help="F/T CSV: time_s,fx_N,fy_N,fz_N,tx_Nm,ty_Nm,tz_Nm (sensor frame). "
                                          "Without it: the arms' own weight and motion only."),
    ft_pose: Optional[Path] = typer.Option(None, "--ft-pose", help="POSE.toml: sensor pose on the hand(s) and each hand's share."),
    forces: Optional[Path] = typer.Option(None, "--forces", help="Also write the joint reaction forces (N, distal BCS)."),
    mass_kg: Optional[float] = typer.Option(None, "--mass-kg", help="Body mass (default: [subject] mass_kg of the suit)."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Override the stature of the calibration."),
    inertia: str = typer.Option("winter", "--inertia", help="winter (thesis), deleva_male, deleva_female."),
    cutoff_hz: float = typer.Option(6.0, "--cutoff-hz", help="Smoothing of the differentiated kinematics."),
    angular_velocity: str = typer.Option("auto", "--angular-velocity", help="auto, gyroscope or orientation."),
    subject_axes: Optional[Path] = typer.Option(None, "--subject-axes", help="ARM.json (ergocap subject-axes): also the "
                                                "moments about the subject's functional elbow and wrist axes."),
) -> None:
    """Upper-limb joint moments (thesis 3.4.2) from a trial and a hand F/T recording."""
    from ..loads import LoadsConfig

    with errors():
        cfg = LoadsConfig(inertia_model=inertia, cutoff_hz=cutoff_hz, angular_velocity=angular_velocity)
        p = pipeline(suit_path, calibration, height_m=height_m, mass_kg=mass_kg, ft_pose=ft_pose, loads_config=cfg)
        rec = p.read(trial)
        kin = p.kinematics(rec)
        res = p.loads(rec, wrench, kin)
        if subject_axes is not None:
            from ..kinematics.reduced_arm import ReducedArm
            from ..loads.subject_axes import with_subject_axes

            res = with_subject_axes(res, kin, ReducedArm.load(subject_axes))
        output.parent.mkdir(parents=True, exist_ok=True)
        write_table_csv(output, res.table())
        if forces is not None:
            write_table_csv(forces, res.forces_table())
    from rich.markup import escape

    for n in res.notes:
        console.print(f"  {escape(n)}")
    missing = int((~np.isfinite(res.torques_Nm).all(axis=1)).sum())
    peak = np.nanmax(np.abs(res.torques_Nm), axis=0) if np.isfinite(res.torques_Nm).any() else np.zeros(len(res.names))
    top = int(np.argmax(peak))
    console.print(f"{res.time_s.size} frames, {len(res.names)} moments → {output}; peak |{res.names[top]}| = {peak[top]:.2f} N·m"
                  + (f" ([yellow]{missing} frames without a value, written as empty cells[/])" if missing else ""))


@app.command("limits")
def limits_cmd(
    as_json: bool = typer.Option(False, "--json", help="Print the Table 9 activities as JSON."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Also give the Table 14 joint moments and limits for this stature."),
) -> None:
    """EN 1005-3 basic force limits F_B (thesis Table 9) and the joint-torque limits derived from them."""
    from ..ergonomics.en1005_3 import ACTIVITIES, fb_n, joint_torque_limits

    from ..ergonomics.en1005_3 import table14

    rows = [{"activity": a.activity, "key": a.key, "mean_N": a.mean_N, "sd_N": a.sd_N,
             "fb_N": round(fb_n(a.mean_N, a.sd_N), 2), "fb_table_N": a.fb_table_N} for a in ACTIVITIES]
    lim = joint_torque_limits(height_m, sides=("right",)) if height_m is not None else None
    if height_m is not None:  # Table 14 rows: the joint moments that balance F_B (right arm)
        t14 = table14(height_m)
        for r in rows:
            if r["key"] in t14:
                r["joint_torques_Nm"] = {k: round(v, 3) for k, v in t14[r["key"]].items() if abs(v) > 1e-9}
    if as_json:
        print(json.dumps(rows, indent=1))
        return
    emit_table("EN 1005-3 F_B = exp(ln F̄ − 0.5244 ln((F̄+σ)/F̄)) (thesis Eq. 4-7)",
               ["activity", "mean N", "SD N", "F_B N", "printed"],
               [[r["activity"], f"{r['mean_N']:.1f}", f"{r['sd_N']:.1f}", f"{r['fb_N']:.1f}", f"{r['fb_table_N']:g}"]
                for r in rows])
    if lim is not None:
        typer.echo(f"joint-torque limits at {height_m:g} m (smallest Table 14 magnitude per axis, thesis 3.4.1):")
        for k, v in lim.items():
            typer.echo(f"  {k[len('right_'):]}: {v:.1f} N·m")
