"""``ergocap muscles``: muscle activations by static optimisation (thesis 3.2-3.3) on MyoArm or an OpenSim model."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from ._common import console, errors
from .main import app


@app.command("muscles")
def muscles_cmd(
    motion: Path = typer.Argument(..., metavar="MOTION", help="ergocap angles CSV (ergocap kinematics -o) or an OpenSim "
                                  ".mot/.sto of the model's coordinates."),
    model: str = typer.Option("myoarm", "--model", help="myoarm (embedded MyoArm, right arm) or PATH.osim (needs the "
                              "optional opensim package)."),
    output: Path = typer.Option(..., "-o", "--output", help="ACT.csv: time_s, one activation (0..1) per muscle, and "
                                "reserve_<coordinate>_Nm when a moment could not be met."),
    wrench: Optional[Path] = typer.Option(None, "--wrench", help="Hand F/T CSV (time_s,fx_N,...,tz_Nm, sensor frame) "
                                          "on the motion's clock."),
    ft_pose: Optional[Path] = typer.Option(None, "--ft-pose", help="POSE.toml: sensor pose in the hand BCS (as ergocap "
                                           "loads)."),
    cutoff_hz: float = typer.Option(6.0, "--cutoff-hz", help="Low-pass of the coordinates before differentiation "
                                    "(0: none)."),
    reserves: bool = typer.Option(False, "--reserves", help="Always write the reserve columns."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary (peaks, means, reserves, timing) as JSON."),
) -> None:
    """Muscle activations of a motion by static optimisation (min Σ a², the muscles balancing the joint moments)."""
    from ..io.table import write_table_csv
    from ..muscles import load_model, muscle_activity, read_motion

    with errors():
        m = load_model(model)
        mo = read_motion(motion)
        act = muscle_activity(m, mo, wrench, ft_pose, cutoff_hz=cutoff_hz if cutoff_hz > 0 else None)
        output.parent.mkdir(parents=True, exist_ok=True)
        write_table_csv(output, act.table(True if reserves else None))
    from rich.markup import escape

    for n in act.notes:
        console.print(f"  {escape(n)}")
    s = act.summary()
    top = sorted(((v["peak"] or 0.0, k) for k, v in s["muscles"].items()), reverse=True)[:4]
    console.print(f"{act.time_s.size} frames, {len(act.muscle_names)} muscles → {output}; "
                  f"{act.timing['ms_per_frame']:.2f} ms per frame; peak activations "
                  + ", ".join(f"{k} {v:.2f}" for v, k in top))
    if as_json:
        typer.echo(json.dumps(s, indent=2))
