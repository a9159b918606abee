"""ergocap's plain option coercion (``cli/_coercion.py``) gives what typer's own pydantic path gives.

The oracle is typer itself: the same small app is run with typer's ``build_runtime_param``
and with ergocap's, on the same command lines, and the values the command receives (or
the error typer prints) must be the same. A command that runs must not import pydantic.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Optional

import pytest
import typer
import typer.core
from typer.testing import CliRunner

import ergocap.cli.main  # noqa: F401  (installs the coercion)
from ergocap.cli import _coercion


def _app() -> typer.Typer:
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)

    @app.command()
    def cmd(
        target: Path = typer.Argument(...),
        out: Optional[Path] = typer.Option(None, "--out"),
        must: Optional[Path] = typer.Option(None, "--must", exists=True, dir_okay=False),
        x: float = typer.Option(1.0, "--x"),
        h: Optional[float] = typer.Option(None, "--h"),
        n: int = typer.Option(3, "--n"),
        k: Optional[int] = typer.Option(None, "--k", min=1),
        name: str = typer.Option("a", "--name"),
        tags: list[str] = typer.Option([], "--tag"),
        files: list[Path] = typer.Option([], "--file"),
        flag: bool = typer.Option(False, "--flag"),
    ) -> None:
        vals = dict(target=target, out=out, must=must, x=x, h=h, n=n, k=k, name=name, tags=tags, files=files, flag=flag)
        print(json.dumps({key: [type(v).__name__, repr(v)] for key, v in vals.items()}))

    return app


NUMBERS = ["1.75", "-2", "+3.5", ".5", "5.", "1e3", "1E-3", "007", "1_000", " 2", "2 ", "abc", "", "nan", "inf",
           "-inf", "1e400", "0x10", "1,5", "١٢", "12345678901234567890", "-0", "1.5e", "e5"]


def _lines(tmp: Path) -> list[list[str]]:
    f = tmp / "f.txt"
    f.write_text("x")
    lines = [["t"], ["t", "--out", "o.csv", "--name", "zz", "--tag", "a", "--tag", "b=c:0-1", "--file", "p", "--file", "q/r"],
             ["t", "--must", str(f)], ["t", "--must", str(tmp)], ["t", "--must", str(tmp / "missing")],
             ["t", "--flag"], ["t", "--k", "0"], ["t", "--k", "2"], ["t", "--name", ""], ["t", "--out", ""], [""],
             ["t", "--tag", ""]]
    for v in NUMBERS:
        lines += [["t", "--x", v], ["t", "--h", v], ["t", "--n", v]]
    return lines


def _run(app: typer.Typer, argv: list[str]) -> tuple[int, str]:
    r = CliRunner().invoke(app, argv)
    return r.exit_code, r.output


def test_same_values_and_errors_as_typer(tmp_path, monkeypatch):
    from typer import _coercion as typer_coercion

    ours = typer.core.build_runtime_param
    assert ours is not typer_coercion.build_runtime_param, "ergocap's coercion is installed"
    app = _app()
    for argv in _lines(tmp_path):
        monkeypatch.setattr(typer.core, "build_runtime_param", typer_coercion.build_runtime_param)
        expected = _run(app, argv)
        monkeypatch.setattr(typer.core, "build_runtime_param", ours)
        got = _run(app, argv)
        assert got == expected, argv


def test_plain_options_skip_typers_path():
    # The direct conversion is what the plain options get (else the test above compares
    # typer with itself); constrained ones (--k, min=1; --must, exists=True stays direct:
    # typer's own path check runs on the Path) keep typer's.
    cmd = typer.main.get_command(_app())
    kinds = {p.name: type(p.get_runtime_param()).__name__ for p in cmd.params}
    assert kinds.pop("k") == "AdapterRuntimeParam"
    assert set(kinds.values()) == {"PlainRuntimeParam"}, kinds


@pytest.mark.parametrize("argv", [["kinematics", "no_such_trial", "--suit", "no_suit.toml", "--calibration", "c.json",
                                   "-o", "x.csv"],
                                  ["calibrate-body", "no_suit.toml", "--static", "npose=x", "--height-m", "1.8", "-o", "c.json"]])
def test_a_command_runs_without_pydantic(argv, tmp_path):
    probe = ("import atexit, sys, runpy\n"
             "atexit.register(lambda: print('PYDANTIC', 'pydantic' in sys.modules, 'typer._adapters' in sys.modules))\n"
             f"sys.argv = ['ergocap'] + {argv!r}\n"
             "runpy.run_module('ergocap', run_name='__main__')\n")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2, r.stderr  # the missing file, reported after the options were converted
    assert "no such file" in r.stderr.lower() or "not found" in r.stderr.lower() or "does not exist" in r.stderr.lower(), r.stderr
    assert "PYDANTIC False False" in r.stdout, r.stdout
