"""``main()`` builds only the invoked command (``cli.main.only_invoked``): same output, exit code and errors.

Oracle: the whole app, as the tests' ``CliRunner`` and any embedding program run it. Each
command line is run both ways in-process and must print the same thing with the same
exit code — help of commands and groups, missing and unknown options, a bad value, a
missing input file, an unknown command (typer's suggestion needs every name) and no
command at all.
"""

from __future__ import annotations

import pytest
import typer
from typer.testing import CliRunner

from ergocap.cli.main import app, only_invoked

LINES = [
    ["kinematics", "--help"],
    ["calibrate-body", "--help"],
    ["kinematics"],
    ["kinematics", "t", "--suit", "s.toml", "--calibration", "c.json", "-o", "x.csv", "--bogus"],
    ["kinematics", "no_trial", "--suit", "no_suit.toml", "--calibration", "c.json", "-o", "x.csv"],
    ["calibrate-body", "no_suit.toml", "--static", "npose=x", "--height-m", "tall", "-o", "c.json"],
    ["kinematic"],
    ["--help"],
    [],
    ["--bogus"],
]


def _groups() -> list[list[str]]:
    return [[g.name, "--help"] for g in app.registered_groups if g.name][:3]


@pytest.mark.parametrize("argv", LINES + _groups(), ids=lambda a: " ".join(a) or "(none)")
def test_same_as_the_whole_app(argv, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    runner = CliRunner()
    whole = runner.invoke(app, argv)
    n_commands = len(app.registered_commands)
    with only_invoked(argv):
        trimmed = runner.invoke(app, argv)
        built = typer.main.get_command(app)
        if argv and not argv[0].startswith("-") and argv[0] in typer.main.get_command(app).commands:
            assert len(built.commands) == 2, "only the invoked command (and one other) is built"
    assert len(app.registered_commands) == n_commands, "the app is whole again afterwards"
    assert (trimmed.exit_code, trimmed.output) == (whole.exit_code, whole.output)
