"""Cobot commands (thesis chapter 4): a thin shell over :mod:`ergocap.robot`.

* ``ergocap cobot nullspace STATES.json [--json]`` — Eq. 3-4 for given robot states and arm poses.
* ``ergocap cobot sim [--out DIR] [--duration-s S] [--projector P] [--json]`` — the thesis's
  test (4.4) in MuJoCo: Fig. 5-like plots, end-effector drift.
* ``ergocap cobot run --robot 127.0.0.1 --suit SUIT --calibration CAL --source SRC`` — the
  libfranka client: the live pipeline feeds the 1 kHz null-space controller.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NoReturn, Optional

import typer

from ..errors import ErgocapError
from .main import app, console

__all__ = ["cobot_app"]

cobot_app = typer.Typer(no_args_is_help=True, add_completion=False,
                        help="Cobot hand guiding with null-space collision avoidance (thesis ch. 4).")
app.add_typer(cobot_app, name="cobot")


def _fail(e: ErgocapError) -> NoReturn:
    """One line on stderr, the error class's exit status."""
    console.print(f"[bold red]error:[/] {e}", markup=True, highlight=False)
    raise typer.Exit(e.exit_code)


@cobot_app.command("nullspace")
def nullspace(
    states: Path = typer.Argument(..., help="JSON list of {q, human_rcs_m, params?} (robot base frame, m, rad)."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON on stdout."),
    projector: Optional[str] = typer.Option(None, "--projector", help="kinematic (Eq. 3, default) or dynamic (dynamically consistent)."),
) -> None:
    """Null-space torque, distance, gain and witness points for each state (Eq. 3-4)."""
    from ..robot.states import evaluate_states, read_states

    try:
        out = evaluate_states(read_states(states, projector))
    except ErgocapError as e:
        _fail(e)
    if as_json:
        typer.echo(json.dumps(out))
        return
    from rich.table import Table

    t = Table("#", "distance m", "gain N", "segments", "τ_null N·m")
    for i, r in enumerate(out):
        t.add_row(str(i), f"{r['distance_m']:.4f}", f"{r['gain']:.4f}", f"{r['robot_segment']} / {r['human_segment']}",
                  " ".join(f"{x:+.3f}" for x in r["tau_nullspace_Nm"]))
    from rich.console import Console

    Console().print(t)
