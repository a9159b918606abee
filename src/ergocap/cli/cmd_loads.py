"""``ergocap loads`` (joint moments by Newton-Euler with a hand F/T sensor) and ``ergocap limits`` (EN 1005-3)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

from ..io.table import write_table_csv
from ._common import JSON_HELP, emit_json, emit_table, errors, note, pipeline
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
    external: Optional[Path] = typer.Option(None, "--external", help="Also write the part of the moments due to the "
                                            "wrench alone (same columns; the rest is the arm's own weight and motion)."),
    mass_kg: Optional[float] = typer.Option(None, "--mass-kg", help="Body mass (default: [subject] mass_kg of the suit)."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Override the stature of the calibration."),
    inertia: str = typer.Option("winter", "--inertia", help="winter (thesis), deleva_male, deleva_female."),
    cutoff_hz: float = typer.Option(6.0, "--cutoff-hz", help="Smoothing of the differentiated kinematics."),
    angular_velocity: str = typer.Option("auto", "--angular-velocity", help="auto, gyroscope or orientation."),
    subject_axes: Optional[Path] = typer.Option(None, "--subject-axes", help="ARM.json (ergocap subject-axes): also the "
                                                "moments about the subject's functional elbow and wrist axes."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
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
        if external is not None:
            if wrench is None:
                from ..errors import UsageError

                raise UsageError("--external needs --wrench (without a wrench the moments have no external part)")
            write_table_csv(external, res.table("external"))
    for n in res.notes:
        note(f"  {n}")
    missing = int((~np.isfinite(res.torques_Nm).all(axis=1)).sum())

    def peaks(x):
        ok = np.isfinite(x)
        return [float(np.max(np.abs(x[ok[:, j], j]))) if ok[:, j].any() else None for j in range(x.shape[1])]

    peak = peaks(res.torques_Nm)
    top = int(np.argmax([-1.0 if v is None else v for v in peak]))
    note(f"{res.time_s.size} frames, {len(res.names)} moments → {output}"
         + (f"; peak |{res.names[top]}| = {peak[top]:.2f} N·m" if peak[top] is not None else "")
         + (f" ({missing} frames without a value, written as empty cells)" if missing else ""))
    parts = {"total": peak}
    if res.external_torques_Nm is not None:
        parts.update(external=peaks(res.external_torques_Nm), own_weight_and_motion=peaks(res.body_torques_Nm))
    if as_json:
        emit_json({"output": str(output), "frames": int(res.time_s.size), "frames_without_value": missing,
                   "peak_abs_Nm": {part: dict(zip(res.names, v)) for part, v in parts.items()}, "notes": res.notes})
    else:
        cols = ["moment", "peak |τ| N·m"] + (["external load", "own weight and motion"] if len(parts) > 1 else [])
        emit_table(f"joint moments → {output}", cols,
                   [[n] + [("-" if parts[k][j] is None else f"{parts[k][j]:.3f}") for k in parts]
                    for j, n in enumerate(res.names)])


@app.command("limits")
def limits_cmd(
    as_json: bool = typer.Option(False, "--json", help="Print the activities, their F_B and the joint-torque limits as JSON."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Stature for the joint moments and torque limits "
                                             "(default 1.75 m, the pipeline's default stature)."),
) -> None:
    """EN 1005-3 basic force limits F_B (thesis Table 9) and the joint-torque limits derived from them (Table 14)."""
    from ..ergonomics.en1005_3 import ACTIVITIES, fb_n, joint_torque_limits, table14
    from ..pipeline import DEFAULT_HEIGHT_M

    h = DEFAULT_HEIGHT_M if height_m is None else height_m
    stature = {"height_m": h, "given": height_m is not None,
               "note": "--height-m" if height_m is not None else f"default stature {DEFAULT_HEIGHT_M} m (--height-m not given)"}
    with errors():
        if not 0.5 <= h <= 2.6:
            from ..errors import UsageError

            raise UsageError(f"--height-m {h:g}: expected a stature between 0.5 and 2.6 m")
        rows = [{"activity": a.activity, "key": a.key, "mean_N": a.mean_N, "sd_N": a.sd_N,
                 "fb_N": round(fb_n(a.mean_N, a.sd_N), 2), "fb_table_N": a.fb_table_N} for a in ACTIVITIES]
        lim = joint_torque_limits(h, sides=("right",))
        t14 = table14(h)  # Table 14 rows: the joint moments that balance F_B (right arm)
    for r in rows:
        if r["key"] in t14:
            r["joint_torques_Nm"] = {k: round(v, 3) for k, v in t14[r["key"]].items() if abs(v) > 1e-9}
    limits = {k[len("right_"):-len("_Nm")]: round(v, 3) for k, v in lim.items()}
    if as_json:
        emit_json({"activities": rows, "joint_torque_limits_Nm": limits, "stature": stature,
                   "limits_rule": "per axis the smallest |moment| over the arm-work activities (thesis 3.4.1); "
                                  "the same for both arms"})
        return
    if height_m is None:
        note(f"joint-torque limits at the default stature {DEFAULT_HEIGHT_M} m (--height-m to change it)")
    emit_table("EN 1005-3 F_B = exp(ln F̄ − 0.5244 ln((F̄+σ)/F̄)) (thesis Eq. 4-7)",
               ["activity", "mean N", "SD N", "F_B N", "printed"],
               [[r["activity"], f"{r['mean_N']:.1f}", f"{r['sd_N']:.1f}", f"{r['fb_N']:.1f}", f"{r['fb_table_N']:g}"]
                for r in rows])
    emit_table(f"joint-torque limits at {h:g} m (smallest Table 14 magnitude per axis, thesis 3.4.1)",
               ["axis", "limit N·m"], [[k.replace("_", " "), f"{v:.2f}"] for k, v in limits.items()])
