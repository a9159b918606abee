"""CLI of the ergonomic indices: ``ocra``, ``niosh`` and ``assess`` (the HTML report)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import typer

from ..errors import InputError, UsageError
from ._common import emit_table, errors, note, pipeline
from .main import app


@app.command("ocra")
def ocra_cmd(
    task_path: Path = typer.Argument(..., metavar="TASK.toml", help="Task description (see ergocap.ergonomics.task)."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON object keyed by limb."),
    checklist: bool = typer.Option(False, "--checklist", help="Also print the revised OCRA checklist score."),
) -> None:
    """OCRA index per upper limb from a task file (every multiplier given or derivable)."""
    from ..ergonomics.ocra import compute_ocra, ocra_checklist
    from ..ergonomics.task import load_task
    from ..io.jsonable import jsonable

    with errors():
        task = load_task(task_path)
        res = compute_ocra(task)
    if as_json:
        out = {k: v.to_dict() for k, v in res.items()}
        if checklist:
            for k, c in ocra_checklist(task).items():
                out[k]["checklist"] = c
        typer.echo(json.dumps(jsonable(out), indent=2))
        return
    rows = []
    for limb, r in res.items():
        m = r.multipliers
        rows.append([limb, f"{r.ocra_index:.2f}", r.risk_band, r.risk_band_5, f"{r.ata:.0f}", f"{r.rta:.0f}",
                     f"{m['frequency_per_min']:.1f}", *(f"{m[k]:.2f}" for k in (
                         "force_multiplier", "posture_multiplier", "repetitiveness_multiplier", "additional_multiplier",
                         "recovery_multiplier", "duration_multiplier"))])
    emit_table(f"OCRA index — {task_path} ({task.table_version})",
               ["limb", "OCRA", "band", "5-band", "ATA", "RTA", "F/min", "FoM", "PoM", "ReM", "AdM", "RcM", "DuM"], rows)
    if checklist:
        for k, c in ocra_checklist(task).items():
            typer.echo(f"checklist {k}: {c['score']:.1f} ({c['band']})")


@app.command("niosh")
def niosh_cmd(
    task_path: Path = typer.Argument(..., metavar="LIFTS.toml", help="[[lifts]] tables (see ergocap.ergonomics.niosh)."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per lift."),
) -> None:
    """Revised NIOSH lifting equation: RWL and lifting index of each lift."""
    from ..ergonomics.niosh import lifting_index, load_lifting_tasks
    from ..io.jsonable import jsonable

    with errors():
        res = [lifting_index(x) for x in load_lifting_tasks(task_path)]
    if as_json:
        typer.echo(json.dumps(jsonable(res), indent=2))
        return
    emit_table(f"NIOSH lifting index — {task_path}", ["lift", "RWL kg", "LI", "HM", "VM", "DM", "AM", "FM", "CM", ""],
               [[r["name"], f"{r['rwl_kg']:.2f}", f"{r['lifting_index']:.2f}",
                 *(f"{r[k]:.3f}" for k in ("hm", "vm", "dm", "am", "fm", "cm")), r["interpretation"]] for r in res])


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
    external_torques: Optional[Path] = typer.Option(None, "--external-torques", help="With --torques: their part due "
                                                    "to the external wrench (ergocap loads --external), which the force "
                                                    "multiplier uses."),
    torque_limits: Optional[Path] = typer.Option(None, "--torque-limits", help="TOML of joint-torque limits (N·m) by torque name."),
    summary: Optional[Path] = typer.Option(None, "--json", help="Also write the summary as JSON to this file "
                                           "(`-`: to stdout, instead of the verdict lines)."),
    live: bool = typer.Option(False, "--live", help="Run the take frame by frame through the live service's path "
                              "(ergocap serve, sources aside): its stages give the assessment."),
    muscles: Optional[str] = typer.Option(None, "--muscles", help="myoarm: force multiplier from muscle activity "
                                          "(static optimisation; with --wrench the load is on the hand)."),
) -> None:
    """Assess a trial against a task: OCRA, checklist, RULA, REBA, as a self-contained HTML report."""
    from ..ergonomics.report import summary_json

    with errors():
        p = pipeline(suit_path, calibration, task=task_path, ft_pose=ft_pose)
        if wrench is not None and torques is not None:
            raise UsageError("give --wrench or --torques, not both")
        rec = p.read(trial)
        if live:
            if torques is not None:
                raise UsageError("--live computes the torques live: give --wrench, not --torques")
            if muscles is not None:
                raise UsageError("--muscles is a batch stage (static optimisation per frame): run it without --live")
            from ..service.offline import run_offline

            run = run_offline(p, rec, wrench)
            ass = run.assessment(torque_limits, trial=trial.name)
            from .cmd_body import _report_live

            _report_live(run)
        else:
            if external_torques is not None and torques is None:
                raise UsageError("--external-torques goes with --torques")
            tq = _torques_from_csv(torques, external_torques) if torques is not None else None
            ass = p.assess(rec, wrench, tq, torque_limits, trial=trial.name, muscles=muscles)
        if ass.torques is not None:
            for n in ass.torques.get("notes", []) or []:
                note(f"note: {n}")
        output.parent.mkdir(parents=True, exist_ok=True)
        p.write_report(ass, output)
        to_stdout = summary is not None and str(summary) == "-"
        if summary is not None and not to_stdout:
            summary.parent.mkdir(parents=True, exist_ok=True)
            summary.write_text(summary_json(ass))
    note(f"report → {output}" + (f", summary → {summary}" if summary is not None and not to_stdout else ""))
    if to_stdout:
        typer.echo(summary_json(ass))
        return
    verdict, drivers = ass.verdict()  # the result: on stdout
    typer.echo(f"verdict {verdict}")
    for d in drivers:
        typer.echo(f"  {d}")
    nm = ass.not_measured()
    if nm["regions"]:
        typer.echo("  not measured: " + "; ".join(nm["regions"]))


def _torques_from_csv(path: Path, external: Optional[Path] = None) -> dict[str, Any]:
    import numpy as np

    from ..io.table import read_table_csv

    tab = read_table_csv(path)
    if "time_s" not in tab:
        raise InputError(f"{path}: no time_s column")
    names = [k for k in tab if k.endswith("_Nm")]
    if not names:
        raise InputError(f"{path}: no <side>_<joint>_<axis>_Nm column")
    out = {"time_s": tab["time_s"], "names": names, "torques_Nm": np.stack([tab[k] for k in names], axis=1),
           "external_Nm": None}
    if external is not None:
        ext = read_table_csv(external)
        missing = [k for k in ["time_s", *names] if k not in ext]
        if missing:
            raise InputError(f"{external}: missing columns {missing} of {path}")
        if ext["time_s"].shape != tab["time_s"].shape or not np.allclose(ext["time_s"], tab["time_s"]):
            raise InputError(f"{external}: its time_s differs from {path}'s (the two files of one ergocap loads run)")
        out["external_Nm"] = np.stack([ext[k] for k in names], axis=1)
    return out
