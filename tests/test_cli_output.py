"""CLI output like the tools people pipe: --json on every command, results on stdout in
full (tab-separated) when not on a terminal, diagnostics on stderr."""

import json
import subprocess
import sys
from pathlib import Path

import typer
from typer.testing import CliRunner

from ergocap.cli.main import app

ROOT = Path(__file__).resolve().parents[1]


def _commands(cmd, prefix: str = ""):
    if hasattr(cmd, "commands"):  # a group (typer's own class, not always click.Group)
        for name, sub in cmd.commands.items():
            yield from _commands(sub, f"{prefix} {name}".strip())
    else:
        yield prefix, cmd


def test_every_command_has_json():
    missing = [name for name, cmd in _commands(typer.main.get_command(app))
               if not any("--json" in p.opts for p in cmd.params)]
    assert missing == [], missing


def test_ocra_piped_prints_whole_numbers_on_stdout():
    r = subprocess.run([sys.executable, "-m", "ergocap", "ocra", str(ROOT / "examples" / "tasks" / "assembly_ocra.toml")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    head, row = r.stdout.splitlines()[:2]
    assert head.split("\t")[:3] == ["limb", "OCRA", "band"]
    assert "…" not in r.stdout and row.split("\t")[1] == "6.98"
    d = json.loads(CliRunner().invoke(app, ["ocra", str(ROOT / "examples" / "tasks" / "assembly_ocra.toml"),
                                            "--json"]).stdout)
    assert abs(d["right"]["ocra_index"] - 6.977) < 1e-3


def test_an_error_message_prints_its_brackets(tmp_path):
    """Messages are text, not rich markup: ``[heading]`` in a ConfigError stays in the line."""
    from pathlib import Path

    from typer.testing import CliRunner

    ex = Path(__file__).resolve().parents[1] / "examples" / "upperlimb_imu_optical"
    suit = tmp_path / "suit.toml"
    text = (ex / "suit.toml").read_text()
    assert "\ngate = 0.2\n" in text
    suit.write_text(text.replace("\ngate = 0.2\n", "\ngate = nan\n"))
    r = CliRunner().invoke(app, ["calibrate-body", str(suit), "--static", f"npose={ex / 'trials' / '01_N_cali'}:0-1",
                                 "-o", str(tmp_path / "cal.json")])
    assert r.exit_code == 3, r.output
    assert f"suit {suit}: [heading]: gate = nan: expected a positive number" in r.output
