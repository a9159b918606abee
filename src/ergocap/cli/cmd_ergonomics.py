"""CLI of the ergonomic indices: ``ocra``, ``niosh`` and ``assess`` (the HTML report)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Optional

import numpy as np
import typer
from rich.table import Table

from ..io.files import read_toml_file
from ..io.recording import InputError
from .main import _body_for, _fail, _read, app, console


def _clean(o: Any) -> Any:
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


@app.command("ocra")
def ocra_cmd(
    task_path: Path = typer.Argument(..., metavar="TASK.toml", help="Task description (see ergocap.ergonomics.task)."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON object keyed by limb."),
    checklist: bool = typer.Option(False, "--checklist", help="Also print the revised OCRA checklist score."),
) -> None:
    """OCRA index per upper limb from a task file (every multiplier given or derivable)."""
    from ..ergonomics.ocra import compute_ocra, ocra_checklist
    from ..ergonomics.task import load_task

    try:
        task = load_task(task_path)
        res = compute_ocra(task)
    except (InputError, ValueError) as e:
        _fail(str(e))
    if as_json:
        out = {k: v.to_dict() for k, v in res.items()}
        if checklist:
            for k, c in ocra_checklist(task).items():
                out[k]["checklist"] = c
        typer.echo(json.dumps(_clean(out), indent=2))
        return
    t = Table(title=f"OCRA index — {task_path} ({task.table_version})")
    for c in ("limb", "OCRA", "band", "5-band", "ATA", "RTA", "F/min", "FoM", "PoM", "ReM", "AdM", "RcM", "DuM"):
        t.add_column(c)
    for limb, r in res.items():
        m = r.multipliers
        t.add_row(limb, f"{r.ocra_index:.2f}", r.risk_band, r.risk_band_5, f"{r.ata:.0f}", f"{r.rta:.0f}",
                  f"{m['frequency_per_min']:.1f}", *(f"{m[k]:.2f}" for k in (
                      "force_multiplier", "posture_multiplier", "repetitiveness_multiplier", "additional_multiplier",
                      "recovery_multiplier", "duration_multiplier")))
    console.print(t)
    if checklist:
        for k, c in ocra_checklist(task).items():
            console.print(f"checklist {k}: {c['score']:.1f} ({c['band']})")


@app.command("niosh")
def niosh_cmd(
    task_path: Path = typer.Argument(..., metavar="LIFTS.toml", help="[[lifts]] tables (see ergocap.ergonomics.niosh)."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per lift."),
) -> None:
    """Revised NIOSH lifting equation: RWL and lifting index of each lift."""
    from ..ergonomics.niosh import lifting_index, load_lifting_tasks

    try:
        res = [lifting_index(x) for x in load_lifting_tasks(task_path)]
    except InputError as e:
        _fail(str(e))
    if as_json:
        typer.echo(json.dumps(_clean(res), indent=2))
        return
    t = Table(title=f"NIOSH lifting index — {task_path}")
    for c in ("lift", "RWL kg", "LI", "HM", "VM", "DM", "AM", "FM", "CM", ""):
        t.add_column(c)
    for r in res:
        t.add_row(r["name"], f"{r['rwl_kg']:.2f}", f"{r['lifting_index']:.2f}",
                  *(f"{r[k]:.3f}" for k in ("hm", "vm", "dm", "am", "fm", "cm")), r["interpretation"])
    console.print(t)


def _torques_from_csv(path: Path, limits_path: Optional[Path], height_m: Optional[float] = None) -> dict[str, Any]:
    from ..io.table import read_table_csv

    tab = read_table_csv(path)
    if "time_s" not in tab:
        raise InputError(f"{path}: no time_s column")
    names = [k for k in tab if k.endswith("_Nm")]
    if not names:
        raise InputError(f"{path}: no <side>_<joint>_<axis>_Nm column")
    return {"time_s": tab["time_s"], "names": names, "torques_Nm": np.stack([tab[k] for k in names], axis=1),
            "limits_Nm": _limits(limits_path, names, height_m)}


def _limits(limits_path: Optional[Path], names: list[str], height_m: Optional[float] = None) -> dict[str, float]:
    if limits_path is not None:
        d = read_toml_file(limits_path, "torque limits file")
        lim = d.get("limits_Nm", d)
        bad = [k for k, v in lim.items() if isinstance(v, bool) or not isinstance(v, (int, float)) or v == 0]
        if bad:
            raise InputError(f"{limits_path}: limits must be non-zero numbers (N·m): {bad}")
        return {k: float(v) for k, v in lim.items()}
    try:  # EN 1005-3 joint-torque limits (thesis 3.4.1, Table 14) from the loads stage
        from ..ergonomics.en1005_3 import joint_torque_limits  # type: ignore[attr-defined]
    except ImportError:
        raise InputError("no joint-torque limits: give --torque-limits LIMITS.toml (name = N·m), "
                         "the EN 1005-3 limits module is not available in this build") from None
    # Limits scale with stature (lever arms of Table 14); without one, the thesis's 1.72 m subject.
    lim = joint_torque_limits(height_m) if height_m else joint_torque_limits()
    return {(k[:-3] if k.endswith("_Nm") else k): abs(float(v)) for k, v in dict(lim).items()}


@app.command("assess")
def assess_cmd(
    trial: Path = typer.Argument(..., metavar="TRIAL", help="Trial file or folder."),
    suit_path: Path = typer.Option(..., "--suit", help="Suit file."),
    calibration: Path = typer.Option(..., "--calibration", help="Body calibration JSON."),
    task_path: Path = typer.Option(..., "--task", help="OCRA task file (TOML)."),
    output: Path = typer.Option(..., "-o", "--output", help="HTML report to write."),
    wrench: Optional[Path] = typer.Option(None, "--wrench", help="Hand F/T sensor CSV: joint torques by Newton-Euler."),
    ft_pose: Optional[Path] = typer.Option(None, "--ft-pose", help="F/T sensor pose relative to the hand (TOML), with --wrench."),
    torques: Optional[Path] = typer.Option(None, "--torques", help="Joint torques CSV (ergocap loads output) instead of --wrench."),
    torque_limits: Optional[Path] = typer.Option(None, "--torque-limits", help="TOML of joint-torque limits (N·m) by torque name."),
    summary: Optional[Path] = typer.Option(None, "--json", help="Also write the summary as JSON."),
) -> None:
    """Assess a trial against a task: OCRA, checklist, RULA, REBA, as a self-contained HTML report."""
    from ..calibration import BodyCalibration
    from ..ergonomics.report import assess, summary_json, write_html
    from ..ergonomics.task import load_task
    from ..io.suit import load_suit
    from ..kinematics import compute_kinematics

    try:
        task = load_task(task_path)
        suit = load_suit(suit_path)
        cal = BodyCalibration.load(calibration)
        body = _body_for(suit, cal, None, None)
        rec = _read(trial, suit, heading_prior=(cal.heading or {}).get("prior"))  # the heading stage starts from the session prior
        kin = compute_kinematics(rec, suit, cal, body)
        tq = None
        if wrench is not None and torques is not None:
            _fail("give --wrench or --torques, not both")
        if wrench is not None:
            tq = _torques_from_wrench(rec, suit, cal, body, kin, wrench, ft_pose, torque_limits)
        elif torques is not None:
            tq = _torques_from_csv(torques, torque_limits, _stature(suit, cal))
        ass = assess(kin.time_s, kin.angle_names, kin.angles_rad, task, trial=trial.name, torques=tq)
    except (InputError, ValueError) as e:
        _fail(str(e))
    output.parent.mkdir(parents=True, exist_ok=True)
    write_html(ass, output)
    if summary is not None:
        summary.parent.mkdir(parents=True, exist_ok=True)
        summary.write_text(summary_json(ass))
    verdict, drivers = ass.verdict()
    console.print(f"verdict [bold]{verdict}[/] → {output}")
    for d in drivers:
        console.print(f"  {d}")


def _stature(suit, cal) -> Optional[float]:
    h = (getattr(cal, "body", {}) or {}).get("height_m") or (suit.subject or {}).get("height_m")
    return float(h) if h else None


def _torques_from_wrench(rec, suit, cal, body, kin, wrench: Path, ft_pose: Optional[Path],
                         limits_path: Optional[Path]) -> dict[str, Any]:
    try:
        from ..loads import loads_for_trial
    except ImportError:
        raise InputError("--wrench needs the joint-loads stage (ergocap.loads), not available in this build; "
                         "compute torques elsewhere and pass --torques TORQUES.csv") from None
    res = loads_for_trial(rec, suit, cal, body, kin, wrench, ft_pose)
    for n in getattr(res, "notes", []) or []:
        console.print(f"[yellow]note:[/] {n}")
    names = list(res.names)
    return {"time_s": np.asarray(res.time_s), "names": names, "torques_Nm": np.asarray(res.torques_Nm),
            "limits_Nm": _limits(limits_path, names, _stature(suit, cal))}
