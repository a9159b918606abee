"""``ergocap subject-axes``: the subject's functional elbow and wrist axes (thesis 3.5) from IMU functional trials."""

from __future__ import annotations

from pathlib import Path

import typer

from ..calibration.domain import HeadingSpec
from ..errors import UsageError
from ._common import console, errors, parse_trial_spec, pipeline
from .main import app

_MOVES = ("elbow_flexion", "elbow_pronation", "wrist_flexion", "wrist_deviation")


@app.command("subject-axes")
def subject_axes_cmd(
    suit_path: Path = typer.Argument(..., metavar="SUIT.toml", help="Suit file."),
    calibration: Path = typer.Option(..., "--calibration", help="Body calibration JSON."),
    functional: list[str] = typer.Option(..., "--functional", help="MOVEMENT=TRIAL for elbow_flexion, elbow_pronation, "
                                         "wrist_flexion and wrist_deviation."),
    output: Path = typer.Option(..., "-o", "--output", help="ARM.json (for ergocap loads --subject-axes)."),
) -> None:
    """Non-orthogonal elbow and wrist axes of the subject, as a reduced-arm artifact (ergocap.kinematics.reduced_arm)."""
    import numpy as np

    from ..kinematics.reduced_arm import ReducedArm, functional_axes

    pairs = {"elbow_flexion": ("upper_arm", "forearm"), "elbow_pronation": ("upper_arm", "forearm"),
             "wrist_flexion": ("forearm", "hand"), "wrist_deviation": ("forearm", "hand")}
    with errors():
        pl = pipeline(suit_path, calibration)
        # The functional takes get the calibration's heading treatment as in the calibration
        # itself: a sensor the heading stage cannot resolve in a single-joint movement keeps
        # its own frame (the axis comes from the motion relative to the proximal segment).
        spec0 = pl.calibration.domain.heading
        if "config" in spec0.params:
            cfg = dict(spec0.params["config"], unresolved="raw")
            pl.calibration.domain.heading = HeadingSpec(spec0.method, dict(spec0.params, config=cfg))
        trials = {}
        for spec in functional:
            name, path, _ = parse_trial_spec(spec, _MOVES, "--functional")
            kin = pl.kinematics(path)
            seg = list(kin.segments)
            p, c = (f"right_{k}" for k in pairs[name])
            if p not in seg or c not in seg:
                raise UsageError(f"--functional {spec}: the suit has no {p} and {c} IMUs")
            trials[name] = (kin.q_VCS_BCS[:, seg.index(p)], kin.q_VCS_BCS[:, seg.index(c)])
        axes, quality = functional_axes(trials)
    # Axes only: segment lengths and markers come with a marker static trial (Python API, build_reduced_arm).
    arm = ReducedArm(axes, {"upper_arm": np.zeros(3), "forearm": np.zeros(3)}, {},
                     source={"calibration": str(calibration), "functional": {k: v for k, v in
                             (s.split("=", 1) for s in functional)}, "axes_quality": quality})
    output.parent.mkdir(parents=True, exist_ok=True)
    arm.save(output)
    for k, q in quality.items():
        console.print(f"  {k}: {q}")
    console.print(f"subject axes → {output}")
