"""``ergocap export``: OpenSim motions for a named model, virtual markers (TRC, C3D) and BVH.

Also ``ergocap kinematics --mot-model`` (``cli/cmd_body.py``) goes through
:func:`write_model_outputs` here, so both commands print the same mapping report.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from ._common import JSON_HELP, console, emit_json, emit_table, errors, note, pipeline, warn
from .main import app

_INPUT_HELP = ("A trial (with --suit and --calibration: kinematics are computed first) or a joint-angle table "
               "(.csv/.parquet written by ergocap kinematics -o).")


@app.command("export")
def export_cmd(
    source: Optional[Path] = typer.Argument(None, metavar="INPUT", help=_INPUT_HELP),
    suit_path: Optional[Path] = typer.Option(None, "--suit", help="Suit file (INPUT is a trial)."),
    calibration: Optional[Path] = typer.Option(None, "--calibration", help="Body calibration JSON (INPUT is a trial)."),
    mot_model: Optional[Path] = typer.Option(None, "--mot-model", help="OpenSim model (.osim) whose coordinates --mot holds."),
    mot: Optional[Path] = typer.Option(None, "--mot", help="OpenSim .mot of the model's coordinates (needs --mot-model)."),
    trc: Optional[Path] = typer.Option(None, "--trc", help="Virtual markers on ergocap's skeleton, TRC (mm, OpenSim axes: y up)."),
    c3d: Optional[Path] = typer.Option(None, "--c3d", help="Virtual markers on ergocap's skeleton, C3D (mm, VCS axes: z up)."),
    bvh: Optional[Path] = typer.Option(None, "--bvh", help="BVH animation of ergocap's skeleton."),
    opensim_dir: Optional[Path] = typer.Option(None, "--opensim-dir", help="Folder for markers shaped on --mot-model, its "
                                               "marker set, static trial, scale and IK setups (run OpenSim there)."),
    follow: str = typer.Option("model", "--markers-follow", help="What --opensim-dir's markers carry: model (the motion "
                               "the model can follow: IK returns the .mot), joints (ergocap's measured joint rotations, "
                               "each on its parent as the model places it) or measured (ergocap's segment orientations)."),
    unlock: list[str] = typer.Option([], "--unlock", help="A locked model coordinate to fit anyway (repeat; 'all')."),
    ignore_ranges: bool = typer.Option(False, "--ignore-ranges", help="Fit clamped coordinates beyond the model's ranges "
                                       "(for a model whose ranges you will widen); default: clamp as OpenSim does."),
    fit_twist: bool = typer.Option(False, "--fit-twist", help="Fit the child's axial rotation that a 1-DoF joint cannot "
                                   "make by least squares on the whole rotation (as OpenSense does) instead of setting it aside."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Stature (segment lengths of markers and BVH)."),
    mass_kg: Optional[float] = typer.Option(None, "--mass-kg", help="Body mass written into the scale setup."),
    mapping: bool = typer.Option(False, "--mapping", help="Print how each coordinate of --mot-model relates to ergocap's "
                                 "angles (for a full-body suit, or --suit's segments) and stop."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Write a take for OpenSim and other tools: a model's .mot, virtual markers (TRC/C3D), BVH."""
    from ..errors import UsageError

    with errors():
        if mapping:
            if mot_model is None:
                raise UsageError("--mapping needs --mot-model MODEL.osim")
            _print_mapping(mot_model, suit_path, as_json)
            return
        if source is None:
            raise UsageError("INPUT is missing: a trial (with --suit, --calibration) or a joint-angle table")
        take = _take(source, suit_path, calibration, height_m)
        summary = write_model_outputs(take, mot_model=mot_model, mot=mot, trc=trc, c3d=c3d, bvh=bvh,
                                      opensim_dir=opensim_dir, unlock=unlock, follow=follow, mass_kg=mass_kg,
                                      clamp=not ignore_ranges, absorb_twist=not fit_twist, as_json=as_json)
    if not as_json:
        console.print(f"{summary['frames']} frames → " + ", ".join(f"{k}: {v}" for k, v in summary["written"].items()))


def _take(source: Path, suit_path: Optional[Path], calibration: Optional[Path], height_m: Optional[float]) -> Any:
    """The take from a trial (suit + calibration) or from a joint-angle table."""
    from ..errors import UsageError
    from ..export import Take

    if (suit_path is None) != (calibration is None):
        raise UsageError("a trial needs both --suit and --calibration (or give a joint-angle table alone)")
    if suit_path is not None:
        p = pipeline(suit_path, calibration, height_m=height_m)
        res = p.kinematics(p.read(source))
        return Take.from_result(res, p.body, name=source.stem or source.name)
    from ..body.model import build_body_model
    from ..io import read_table_parquet
    from ..io.table import read_table_csv
    from ..pipeline import DEFAULT_HEIGHT_M

    if source.suffix.lower() not in (".csv", ".parquet"):
        raise UsageError(f"{source}: a joint-angle table is .csv or .parquet; for a trial give --suit and --calibration")
    if not source.is_file():
        raise UsageError(f"{source}: no such file")
    table = read_table_parquet(source) if source.suffix.lower() == ".parquet" else read_table_csv(source)
    h = height_m
    if h is None:
        note(f"no stature given (--height-m): using {DEFAULT_HEIGHT_M} m for the segment lengths")
        h = DEFAULT_HEIGHT_M
    take = Take.from_table(table, lambda segs: build_body_model(segs, h), where=str(source), name=source.stem)
    return take


def kinematics_model_mot(result: Any, body: Any, model: Path, mot: Optional[Path], name: str,
                         as_json: bool = False) -> dict:
    """``ergocap kinematics --mot-model``: the take's .mot in the model's coordinates (with ``as_json``
    the mapping table is left out of stdout: the command prints its own JSON, which holds the summary)."""
    from ..errors import UsageError
    from ..export import Take

    if mot is None:
        raise UsageError("--mot-model needs --mot OUT.mot (the file to write the model's coordinates to)")
    return write_model_outputs(Take.from_result(result, body, name=name), mot_model=model, mot=mot, table=not as_json)


def write_model_outputs(take: Any, *, as_json: bool = False, table: bool = True, **kw: Any) -> dict:
    """Run :func:`ergocap.export.export_take` and report it (mapping table or JSON on stdout, notes on stderr)."""
    from ..export import export_take

    summary = export_take(take, **kw)
    for n in summary["notes"]:
        note(n)
    mo = summary.get("motion")
    if mo is not None:
        clamped = mo["clamped_frames"]
        for c, k in clamped.items():
            warn(f"{c}: {k} of {mo['frames']} frames at or past the model's range limit "
                 "(clamped; --ignore-ranges on ergocap export fits past it)")
        if mo["not_followed"]:
            note(f"the model's joints do not follow: {', '.join(mo['not_followed'])} (residual per body below)")
    if as_json:
        emit_json(summary)
    elif mo is not None and table:
        _emit_mapping(summary["mapping"], mo)
    return summary


def _emit_mapping(rows: list[dict], motion: dict | None = None) -> None:
    """The mapping table on stdout; with a take, each coordinate's body residual and clamped frames."""
    cols = ["coordinate", "ergocap angle", "gain", "cross-talk", "N-pose", "status"]
    if motion is not None:
        cols += ["body residual RMS °", "clamped frames"]
    out_rows = []
    for r in rows:
        row = [r["coordinate"], r["ergocap"] or "-", f"{r['gain']:+.3f}" if r["gain"] is not None else "-",
               f"{r['crosstalk']:.3f}" if r["crosstalk"] is not None else "-", f"{r['npose']:.4g}", r["status"]]
        if motion is not None:
            res = motion["residual"].get(r.get("body") or "", {}).get("rms_deg")
            row += [f"{res:.2f}" if res is not None else "-", str(motion["clamped_frames"].get(r["coordinate"], 0))]
        out_rows.append(row)
    emit_table("model coordinates from ergocap's angles (gain: degrees of the ergocap angle per degree of the coordinate)",
               cols, out_rows)


def _print_mapping(model_path: Path, suit_path: Optional[Path], as_json: bool) -> None:
    from ..export import MotionMapping, read_osim
    from ..io import load_suit
    from ..segments import FULL_SUIT

    segs = tuple(load_suit(suit_path).segments) if suit_path is not None else FULL_SUIT
    model = read_osim(model_path)
    mp = MotionMapping.build(model, segs)
    for n in mp.notes:
        note(n)
    rows = mp.table()
    if as_json:
        emit_json({"model": model.name, "profile": mp.profile.name, "segments": list(segs),
                   "mapping": rows, "not_followed": mp.unfollowed()})
        return
    _emit_mapping(rows)
    if mp.unfollowed():
        note(f"ergocap angles no coordinate follows: {', '.join(mp.unfollowed())}")
