"""``ergocap fleet assess``: every worker of a manifest (or a shift archive), locally or on Ray."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ._common import console, emit_json, emit_table, errors, fail, note, warn
from .main import app

fleet = typer.Typer(help="Many workers at once: assess a fleet's recordings or a shift archive (local or Ray).",
                    no_args_is_help=True)
app.add_typer(fleet, name="fleet")


@fleet.command("assess")
def fleet_assess(
    manifest: Path = typer.Argument(..., metavar="MANIFEST.toml", help="[[workers]] (name, recording, suit, calibration, "
                                    "task; optional wrench, ft_pose, torque_limits) and/or [[archives]]; see docs/fleet.md."),
    output: Path = typer.Option(..., "-o", "--output", help="Folder: <name>.json (as assess --json), <name>.html, "
                                "index.html (the fleet page), fleet.json."),
    engine: str = typer.Option("local", "--engine", help="local (this process, one worker after another) or ray "
                               "(one task per worker and per archive partition; extra 'fleet')."),
    ray_address: Optional[str] = typer.Option(None, "--ray-address", help="A running Ray cluster (auto, HOST:PORT, "
                                              "ray://...); default a local one for the run."),
    num_cpus: Optional[int] = typer.Option(None, "--num-cpus", help="CPUs of the local Ray cluster (default all)."),
    as_json: bool = typer.Option(False, "--json", help="Print fleet.json (the ranked table, engine, timings) on stdout "
                                 "instead of the table."),
) -> None:
    """Assess every worker of a fleet: each worker's JSON and report, and a fleet page ranking them."""
    from ..fleet import assess_fleet, load_manifest, make_engine, ray_session
    from ..fleet.engines import ENGINES

    with errors():
        if engine not in ENGINES:
            from ..errors import UsageError

            raise UsageError(f"--engine {engine!r}: expected one of {', '.join(ENGINES)}")
        m = load_manifest(manifest)
        note(f"{len(m.workers)} workers from {manifest}; engine {engine}")

        def progress(o) -> None:
            for w in o.warnings:
                warn(f"{o.name}: {w}")
            if o.ok:
                note(f"  {o.name}: {o.summary['verdict']} ({o.wall_s:.1f} s on {o.host})")
            else:
                console.print(f"  [red]{o.name}: failed[/]: ", end="")
                note(o.error or "")

        if engine == "ray":
            with ray_session(ray_address, num_cpus) as ray:
                res = assess_fleet(m, make_engine("ray", ray), output, on_outcome=progress)
        else:
            res = assess_fleet(m, make_engine("local"), output, on_outcome=progress)
    if as_json:
        emit_json(res.doc)
    else:
        rows = []
        for r in res.rows:
            if r["error"] is not None:
                rows.append(["", r["worker"], "failed", "", "", r["error"]])
                continue
            tr = r["time_in_red"] or {}
            rows.append([str(r["rank"]), r["worker"], r["verdict"],
                         f"{r['worst_ocra']:.2f}" if r["worst_ocra"] is not None else "",
                         f"{100 * tr['share']:.1f}" if tr else "", tr.get("label", "")])
        emit_table(f"fleet — {manifest}", ["rank", "worker", "verdict", "OCRA (worst limb)", "time in red %", "in"],
                   rows)
    console.print(f"fleet page → {res.page} ({res.elapsed_s:.1f} s, engine {res.engine.get('engine')})")
    if res.failed:
        first = res.failed[0]
        fail(f"{len(res.failed)} of {len(res.outcomes)} workers failed; first: {first.name}: {first.error}",
             first.exit_code or 1)
