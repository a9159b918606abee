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

from ..errors import ErgocapError, UsageError
from ._common import console, fail
from .main import app

__all__ = ["cobot_app"]

#: Seconds to bring the robot to the test's posture before the cobot-sim run.
MOVE_S = 3.0

cobot_app = typer.Typer(no_args_is_help=True, add_completion=False,
                        help="Cobot hand guiding with null-space collision avoidance (thesis ch. 4).")
app.add_typer(cobot_app, name="cobot")


def _fail(e: ErgocapError) -> NoReturn:
    """One line on stderr, the error class's exit status."""
    fail(str(e), e.exit_code)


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


@cobot_app.command("sim")
def sim(
    out: Path = typer.Option(Path("cobot_sim"), "--out", help="Folder of the figures (Fig. 5, drift, scenes) and summary.json."),
    projector: str = typer.Option("kinematic", "--projector", help="kinematic (Eq. 3), dynamic, or none (unprojected, for comparison)."),
    compare: bool = typer.Option(False, "--compare", help="Also run the other projectors and plot their end-effector drift."),
    h: float = typer.Option(3.0, "--h", help="Gain constant h of Eq. 4 (N)."),
    s: float = typer.Option(30.0, "--s", help="Sigmoid steepness s (1/m)."),
    w_mid: float = typer.Option(0.6, "--w-mid", help="Sigmoid middle w_mid (m)."),
    stop_stream_at_s: Optional[float] = typer.Option(None, "--stop-stream-at-s", help="Stop the suit stream then (watchdog)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON on stdout."),
) -> None:
    """The thesis's test (4.4) in MuJoCo: the right arm approaches the elbow while the left hand holds the handle."""
    from dataclasses import replace

    from ..robot.nullspace import PROJECTORS, NullSpaceParams
    from ..robot.plots import plot_drift, plot_fig5, plot_scenes
    from ..robot.sim import SimConfig, run_sim

    try:
        base = SimConfig(stop_stream_at_s=stop_stream_at_s)
        ns = NullSpaceParams(h=h, s=s, w_mid=w_mid, projector=projector)
        base = replace(base, controller=replace(base.controller, nullspace=ns))
        runs = [run_sim(base)]
        if compare:
            runs += [run_sim(base.with_projector(p)) for p in PROJECTORS if p != projector]
    except ErgocapError as e:
        _fail(e)
    out.mkdir(parents=True, exist_ok=True)
    files = [plot_fig5(runs[0], out / "cobot_sim_fig5.png"), plot_scenes(runs[0], out / "cobot_sim_scenes.png"),
             plot_drift(runs, out / "cobot_sim_drift.png")]
    summary = {"runs": [r.summary() for r in runs], "figures": [str(f) for f in files],
               "command": "ergocap cobot sim" + (" --compare" if compare else "")}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    for e in runs[0].events:
        console.print(f"watchdog {e.kind} at {e.time_s:.3f} s: {e.reason}")
    if as_json:
        typer.echo(json.dumps(summary))
        return
    r = summary["runs"][0]
    console.print(f"distance {r['distance_m']['start']:.3f} → min {r['distance_m']['min']:.3f} m "
                  f"(robot still: {r['distance_m']['min_if_robot_still']:.3f} m); τ_null peak "
                  f"{max(r['tau_null_peak_Nm']):.3f} N·m, {100 * (r['tau_null_share_joints_1_3'] or 0):.0f} % on joints 1-3; "
                  f"end-effector drift {r['ee_drift_max_mm']:.2f} mm; figures in {out}")


@cobot_app.command("run")
def run(
    robot: str = typer.Option("127.0.0.1", "--robot", help="Robot (FCI) address; franka-sim: 127.0.0.1."),
    source: str = typer.Option(..., "--source", help="A live source as for 'ergocap serve' (needs --suit and --calibration), or cobot-sim (the simulated suit of test 4.4; the robot is first brought to the test's posture)."),
    suit: Optional[Path] = typer.Option(None, "--suit", help="Suit file of the live source."),
    calibration: Optional[Path] = typer.Option(None, "--calibration", help="Body calibration JSON of the worker."),
    registration: Optional[Path] = typer.Option(None, "--registration", help="Cobot registration JSON (default: operator facing the robot, 180° about z)."),
    config: Optional[Path] = typer.Option(None, "--config", help="Cobot config TOML/JSON ([nullspace], [failsafe], damping, friction)."),
    worker: Optional[str] = typer.Option(None, "--worker", help="Worker to follow (default: the first that sends)."),
    duration_s: float = typer.Option(10.0, "--duration-s", help="Robot time to run for."),
    hand_stiffness: float = typer.Option(0.0, "--hand-stiffness", help="Virtual hand holding the end effector (N/m; 0: the operator's own hand)."),
    stop_stream_after_s: Optional[float] = typer.Option(None, "--stop-stream-after-s", help="Stop feeding the suit stream then (watchdog test)."),
    as_json: bool = typer.Option(False, "--json", help="Print the run's report as JSON on stdout."),
) -> None:
    """The libfranka client: the live pipeline feeds the 1 kHz null-space controller."""
    from dataclasses import replace

    import numpy as np

    from ..robot.controller import CobotConfig, CobotController
    from ..robot.feeds import FeedProcess
    from ..robot.approach import ApproachScript
    from ..robot.franka_client import run_client
    from ..robot.hand import Grip
    from ..robot.human_stream import HumanBuffer, HumanUdpReceiver
    from ..robot.panda import PandaModel
    from ..robot.registration import Registration

    feed = receiver = move_to = None
    try:
        cfg = CobotConfig.load(config) if config else CobotConfig(null_damping_Nms=0.5)
        cfg = replace(cfg, gravity=False)  # the robot compensates gravity in torque mode
        reg = Registration.load(registration) if registration else Registration()
        panda = PandaModel()
        buffer = HumanBuffer()
        ctl = CobotController(panda, reg, buffer, cfg,
                              on_event=lambda e: console.print(f"watchdog {e.kind}: {e.reason}", highlight=False))
        if source == "cobot-sim":
            from ..robot.sim import THESIS_Q0

            q = move_to = np.asarray(THESIS_Q0)  # the test's posture: the robot is brought there first
            p, R = panda.ee_pose(q)
            receiver = HumanUdpReceiver(0)
            feed = FeedProcess("approach", receiver.port, handle_RCS=reg.handle_position(p, R),
                               elbow_RCS=panda.segment_points(q)[1], stop_after_s=stop_stream_after_s,
                               script=ApproachScript(rest_s=MOVE_S + 1.0, reach_s=3.0),
                               registration={"q_RCS_VCS": reg.q_RCS_VCS, "handle_offset_m": reg.handle_offset_m,
                                             "guide": reg.guide})
        else:
            if suit is None or calibration is None:
                raise UsageError("--source other than cobot-sim needs --suit and --calibration")
            receiver = HumanUdpReceiver(0)
            feed = FeedProcess("live", receiver.port, suit=suit, calibration=calibration, source=source,
                               guide=reg.guide, worker=worker, stop_after_s=stop_stream_after_s)
        feed.start()
        grip = Grip(stiffness_N_m=hand_stiffness, damping_Ns_m=2 * np.sqrt(hand_stiffness * 2.0)) if hand_stiffness > 0 else None
        rep = run_client(ctl, robot, duration_s, grip=grip, receiver=receiver, move_to=move_to, move_s=MOVE_S)
    except ErgocapError as e:
        _fail(e)
    except Exception as e:  # libfranka's exceptions are not ours: one line, not a traceback
        console.print(f"[bold red]error:[/] robot {robot}: {type(e).__name__}: {e}", markup=True, highlight=False)
        raise typer.Exit(2)
    finally:
        if feed is not None:
            feed.stop()
        if receiver is not None:
            receiver.close()
    out = rep.to_dict()
    if as_json:
        typer.echo(json.dumps(out))
        return
    console.print(f"{rep.cycles} cycles over {rep.duration_s:.2f} s; period p50 {rep.period_ms.get('p50', 0):.3f} ms "
                  f"p99 {rep.period_ms.get('p99', 0):.3f} ms; missed {rep.missed_cycles}; compute p99 "
                  f"{rep.compute_us.get('p99', 0):.0f} µs; τ_null max {rep.tau_null_max_Nm:.3f} N·m; "
                  f"EE wrench from τ_null {rep.ee_wrench_from_tau_null}")
