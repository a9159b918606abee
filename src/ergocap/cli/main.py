"""The ``ergocap`` command: a thin shell over the stages (no computation lives here)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import NoReturn, Optional

import numpy as np
import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from ..body.model import build_body_model
from ..calibration import MOVEMENTS, POSES, BodyCalibration, calibrate
from ..io.recording import InputError, Recording
from ..io.suit import Suit, load_suit
from ..io.table import write_table_csv
from ..kinematics import compute_kinematics

app = typer.Typer(add_completion=False, no_args_is_help=True, help="ergocap: wearable-IMU ergonomics.")
# soft_wrap: an error message is one line whatever the terminal width (paths stay greppable).
console = Console(stderr=True, soft_wrap=True)

_SPEC = re.compile(r"^(?P<name>[a-z_]+)=(?P<path>.+?)(?::(?P<t0>[0-9.]+)-(?P<t1>[0-9.]+))?$")


def _fail(msg: str) -> NoReturn:
    """Print a one-line error and exit with status 2 (bad input), the CLI's only error path."""
    console.print(f"[bold red]error:[/] {msg}", markup=True, highlight=False)
    raise typer.Exit(2)


def _read(path: Path, suit: Suit, heading_alignment: Optional[str] = None, heading_prior: Optional[dict] = None,
          heading: bool = True) -> Recording:
    """Read a trial as the suit says; re-fuse it into one shared heading if asked to.

    Every take of a calibration and of its analysis goes through the same alignment:
    a calibration made in one set of fusion headings does not carry over to another.
    With a ``[heading]`` method in the suit, the heading stage brings every sensor into
    the reference sensor's frame (``heading_prior``: the calibration's ``heading["prior"]``).
    """
    from ..calibration.heading import align_headings
    from ..io import read_trial

    rec = read_trial(path, format=suit.format)
    rec.source.setdefault("path", str(path))
    method = heading_alignment or suit.heading_alignment
    if method != "none":
        rec, q = align_headings(rec, method)
        if not q.consistent:
            console.print(f"[yellow]warning:[/] {path}: the IMUs do not see one magnetic field "
                          f"(dip angles spread {q.dip_spread_deg:.0f}°): headings may still disagree")
    if heading and suit.heading_config.method != "none":
        from ..heading import MagnetometerPrior, apply_heading

        prior = MagnetometerPrior.from_dict(heading_prior, "calibration heading prior") if heading_prior else None
        rec, rep = apply_heading(rec, suit, prior)
        for w in rep.warnings:
            console.print(f"[yellow]warning:[/] {path}: heading: {w}")
    return rec


_ALIGN_HELP = "Re-fuse raw acc/gyr/mag so all IMUs share one heading: none, vqf9d, vqf9d_online (default: the suit's)."


def _parse_spec(spec: str, allowed: tuple[str, ...], option: str) -> tuple[str, Path, Optional[tuple[float, float]]]:
    m = _SPEC.match(spec)
    if not m:
        _fail(f"{option} {spec!r}: expected NAME=TRIAL or NAME=TRIAL:T0-T1 (seconds)")
    name = m["name"]
    if name not in allowed:
        _fail(f"{option} {spec!r}: {name!r} is not one of {', '.join(allowed)}")
    win = (float(m["t0"]), float(m["t1"])) if m["t0"] is not None else None
    if win is not None and not win[1] > win[0]:
        _fail(f"{option} {spec!r}: the window end must be after its start")
    return name, Path(m["path"]), win


def _body_for(suit: Suit, cal: Optional[BodyCalibration], height_m: Optional[float], model: Optional[str]):
    subj = suit.subject
    cb = cal.body if cal is not None else {}
    h = height_m or cb.get("height_m") or subj.get("height_m")
    if h is None:
        console.print("[yellow]warning:[/] no stature given (--height-m or [subject] height_m in the suit): using 1.75 m")
        h = 1.75
    mdl = model or cb.get("model") or subj.get("model", "drillis_contini")
    lengths = dict(subj.get("lengths_m", {}))
    lengths.update(cb.get("lengths_m", {}) or {})
    try:
        return build_body_model(list(suit.segments), float(h), mdl, lengths)
    except ValueError as e:
        _fail(str(e))


@app.command("calibrate-body")
def calibrate_body(
    suit_path: Path = typer.Argument(..., metavar="SUIT.toml", help="Suit file."),
    static: list[str] = typer.Option(..., "--static", help="POSE=TRIAL[:T0-T1], POSE in tpose|npose|cpose; window defaults to the first second."),
    functional: list[str] = typer.Option([], "--functional", help="MOVEMENT=TRIAL[:T0-T1] (elbow_flexion, elbow_pronation, wrist_flexion, wrist_deviation, knee_flexion, ankle_flexion, ankle_inversion)."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Stature in metres (for segment lengths and the C-pose)."),
    model: Optional[str] = typer.Option(None, "--model", help="drillis_contini (default), deleva_male, deleva_female."),
    accelerometer: bool = typer.Option(False, "--accelerometer-up", help="Take the vertical from the accelerometer instead of the fusion frame."),
    heading_alignment: Optional[str] = typer.Option(None, "--heading-alignment", help=_ALIGN_HELP),
    heading_trials: list[Path] = typer.Option([], "--heading-trial", help="Further TRIAL of the session for the [heading] stage's magnetometer prior only (e.g. arm movements that turn the upper-arm IMU)."),
    output: Path = typer.Option(..., "-o", "--output", help="Calibration JSON to write."),
) -> None:
    """Sensor-to-segment calibration from static poses and functional movements."""
    try:
        suit = load_suit(suit_path)
        body = _body_for(suit, None, height_m, model)
        # Whole recordings first: the heading stage fits its session prior on all of them.
        st = [_parse_spec(spec, POSES, "--static") for spec in static]
        fu = [_parse_spec(spec, tuple(MOVEMENTS), "--functional") for spec in functional]
        st_recs = [_read(path, suit, heading_alignment, heading=False) for _, path, _ in st]
        fu_recs = [_read(path, suit, heading_alignment, heading=False) for _, path, _ in fu]
        notes: list[str] = []
        if suit.heading_config.method != "none":
            from ..heading import headings_for_calibration

            extra = [_read(p, suit, heading_alignment, heading=False) for p in heading_trials]
            st_recs, fu_recs, prior, notes = headings_for_calibration(suit, st_recs, fu_recs, extra)
        statics: dict[str, Recording] = {}
        for (pose, _, win), rec in zip(st, st_recs):
            t0, t1 = win if win is not None else (0.0, 1.0)
            w = rec.window(t0, t1)
            w.source["window_offset_s"] = t0
            statics[pose] = w
        funcs: dict[str, Recording] = {mv: (rec.window(*win) if win is not None else rec) for (mv, _, win), rec in zip(fu, fu_recs)}
        cal = calibrate(suit, statics, funcs, body=body, use_accelerometer=accelerometer)
        # Kinematics must read its trials with the same alignment as the calibration's.
        cal.vcs["heading_alignment"] = heading_alignment or suit.heading_alignment
        if suit.heading_config.method != "none":
            cal.heading = {"config": suit.heading_config.to_dict(), "prior": prior.to_dict() if prior is not None else None,
                           "notes": notes}
    except InputError as e:
        _fail(str(e))
    for n in notes:
        console.print(f"[yellow]warning:[/] {n}")
    for w in cal.warnings:
        console.print(f"[yellow]warning:[/] calibration: {w}")
    output.parent.mkdir(parents=True, exist_ok=True)
    cal.save(output)
    t = Table(title=f"body calibration → {output}")
    for c in ("segment", "method", "static spread °", "planarity", "change °"):
        t.add_column(c)
    for seg, sc in cal.segments.items():
        q = sc.quality
        st = q.get("static", q)
        plan = [f"{v['planarity']:.3f}" for k, v in q.items() if isinstance(v, dict) and "planarity" in v]
        t.add_row(seg, sc.method, f"{st.get('spread_deg', float('nan')):.2f}", " ".join(plan) or "-",
                  f"{q['change_deg']:.1f}" if "change_deg" in q else "-")
    console.print(t)


@app.command("kinematics")
def kinematics(
    trial: Path = typer.Argument(..., metavar="TRIAL", help="Trial file or folder of per-sensor files."),
    suit_path: Path = typer.Option(..., "--suit", help="Suit file."),
    calibration: Path = typer.Option(..., "--calibration", help="Body calibration JSON."),
    output: Path = typer.Option(..., "-o", "--output", help="Joint angles, .csv or .parquet."),
    positions: Optional[Path] = typer.Option(None, "--positions", help="Segment positions CSV (m, in VCS)."),
    bvh: Optional[Path] = typer.Option(None, "--bvh", help="BVH animation."),
    mot: Optional[Path] = typer.Option(None, "--mot", help="OpenSim .mot of the joint angles."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="PNG plot of the joint angles."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Override the stature of the calibration."),
    heading_alignment: Optional[str] = typer.Option(None, "--heading-alignment", help=_ALIGN_HELP + " Use the calibration's."),
) -> None:
    """Joint angles and segment positions of a trial."""
    try:
        suit = load_suit(suit_path)
        cal = BodyCalibration.load(calibration)
        body = _body_for(suit, cal, height_m, None)
        with Progress(console=console, transient=True) as prog:
            task = prog.add_task("reading", total=3)
            rec = _read(trial, suit, heading_alignment or cal.vcs.get("heading_alignment"), (cal.heading or {}).get("prior"))
            prog.update(task, advance=1, description="kinematics")
            res = compute_kinematics(rec, suit, cal, body)
            prog.update(task, advance=1, description="writing")
            table = res.angles_table_deg()
            output.parent.mkdir(parents=True, exist_ok=True)
            if output.suffix == ".parquet":
                from ..io import write_table_parquet

                write_table_parquet(output, table)
            else:
                write_table_csv(output, table)
            if positions is not None:
                write_table_csv(positions, res.positions_table())
            if mot is not None:
                from ..io import write_mot

                write_mot(mot, res.time_s, {k[:-4]: v for k, v in table.items() if k != "time_s"})
            if bvh is not None:
                from ..io import write_bvh

                write_bvh(bvh, res.time_s, res.segments, [body.parents[s] for s in res.segments],
                          np.stack([body.origin_offset_m[s] for s in res.segments]), res.q_VCS_BCS)
            if plot is not None:
                from .plots import plot_angles

                plot_angles(plot, res, title=f"{trial.name}")
            prog.update(task, advance=1)
    except InputError as e:
        _fail(str(e))
    gaps = int((~res.valid).sum())
    console.print(
        f"{res.time_s.size} frames, {len(res.angle_names)} angles → {output}"
        + (f" ([yellow]{gaps} sensor-samples missing, written as empty cells[/])" if gaps else "")
    )


def _register_stage_commands() -> None:
    """Import every ``ergocap/cli/cmd_*.py``: each registers its commands on :data:`app`.

    Stages add commands in a module of their own (``from .main import app`` then
    ``@app.command(...)`` or ``app.add_typer(...)``) without editing this file.
    """
    import importlib
    import pkgutil

    from .. import cli

    for m in sorted(pkgutil.iter_modules(cli.__path__), key=lambda m: m.name):
        if m.name.startswith("cmd_"):
            importlib.import_module(f"ergocap.cli.{m.name}")


_register_stage_commands()


def main() -> None:  # pragma: no cover - entry point
    app()
