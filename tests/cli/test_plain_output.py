"""The CLI's plain lines (``note``, ``warn``, ``fail``, ``emit_table`` when piped) are what rich would print.

``cli/_common.py`` writes a diagnostic line itself, without importing rich, when the
stream is not a terminal and rich would write the line unchanged. Oracle: rich itself —
the same messages printed by a ``rich.console.Console`` on a redirected stream, as the
CLI did before. Messages rich would change (tabs, newlines, control characters, emoji
codes) must go to rich, and a command run piped must not import it.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest
import typer

from ergocap.cli import _common

MESSAGES = ["plain", "a" * 300, "trailing   ", "  leading", "→ ° µ 日本語 😀 e\u0301", "[bold]x[/] [red]", "back\\slash",
            "x: y", "C:\\path\\to", "no stature given (--height-m or [subject] height_m in the suit): using 1.75 m", "",
            " ", "\u00a0nbsp", "ﬁ ligature", "50%", "<tag>", "[link=x]y[/link]", "\\[escaped]",
            # rich changes these: they must take its path
            "tab\there", "two\nlines", "bell\x07", "cr\rlf", "emoji :smile: code", "zero\u200bwidth", "esc\x1b[31m"]


def _rich(prefix: str | None, msg: str, **kw) -> str:
    from rich.console import Console
    from rich.markup import escape

    f = io.StringIO()
    Console(file=f, soft_wrap=True).print(msg if prefix is None else f"{prefix} {escape(msg)}", **kw)
    return f.getvalue()


@pytest.mark.parametrize("msg", MESSAGES)
def test_lines_are_what_rich_prints(msg, monkeypatch, capsys):
    for var in ("FORCE_COLOR", "TTY_COMPATIBLE", "TTY_INTERACTIVE"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(_common, "console", _common._Console(stderr=True, soft_wrap=True))
    _common.note(msg)
    assert capsys.readouterr().err == _rich(None, msg, markup=False, highlight=False)
    _common.warn(msg)
    assert capsys.readouterr().err == _rich("[yellow]warning:[/]", msg, highlight=False)
    with pytest.raises(typer.Exit):
        _common.fail(msg)
    assert capsys.readouterr().err == _rich("[bold red]error:[/]", msg, markup=True, highlight=False)


def test_what_rich_would_change_goes_to_rich():
    c = _common._Console(stderr=True, soft_wrap=True)
    for msg in ("tab\there", "two\nlines", "bell\x07", "emoji :smile: code"):
        assert c.plain_stream(msg) is None, msg


def test_a_terminal_or_forced_colour_goes_to_rich(monkeypatch):
    c = _common._Console(stderr=True, soft_wrap=True)

    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(sys, "stderr", Tty())
    assert c.plain_stream("x") is None
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    assert c.plain_stream("x") is not None
    monkeypatch.setenv("FORCE_COLOR", "1")
    assert c.plain_stream("x") is None


def test_a_piped_command_does_not_import_rich(tmp_path):
    probe = ("import atexit, json, sys, runpy\n"
             "atexit.register(lambda: print('MODULES', json.dumps(sorted(m for m in sys.modules if m.startswith('rich')))))\n"
             "sys.argv = ['ergocap', 'kinematics', 'no_trial', '--suit', 'no_suit.toml', '--calibration', 'c', '-o', 'x']\n"
             "runpy.run_module('ergocap', run_name='__main__')\n")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.startswith("error: "), r.stderr
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("MODULES ")][-1]
    assert json.loads(line[len("MODULES "):]) == []
