"""What every command shares: consoles, the one error path, the pipeline from options, outputs.

Errors: every :class:`~ergocap.errors.ErgocapError` (and an unreadable or unwritable
path, ``OSError``) ends as one line on stderr with the class's exit code
(``docs/cli.md``); :func:`errors` is the context every command body runs in. Any other
exception reaching the user is a bug.

Streams: results (tables, JSON) go to stdout (:data:`out`), diagnostics — progress,
notes, warnings, errors — to stderr (:data:`console`), so ``ergocap … > file`` and
``ergocap … | jq`` keep the result and nothing else. Neither console truncates when the
output is not a terminal.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
from pathlib import Path
from typing import Any, Callable, Iterator, NoReturn, Optional

import typer

from ..errors import ErgocapError, UsageError

__all__ = ["console", "out", "fail", "errors", "note", "warn", "pipeline", "parse_trial_spec", "write_angles",
           "emit_table", "emit_json", "JSON_HELP", "EXIT_CODES"]

#: Help of the ``--json`` flag every command has.
JSON_HELP = "Print the result as JSON on stdout (diagnostics stay on stderr)."


class _Console:
    """A ``rich.console.Console``, made on first use (rich.console costs ~0.03 CPU s to import).

    Every attribute is the real console's. :func:`note`, :func:`warn`, :func:`fail` and
    :func:`emit_table` write a plain line themselves when rich would write exactly that
    line (:meth:`plain_stream`), so a batch command whose output is piped or redirected
    never imports rich.
    """

    def __init__(self, **options: Any) -> None:
        object.__setattr__(self, "_options", options)
        object.__setattr__(self, "_real", None)

    def _console(self) -> Any:
        if self._real is None:
            from rich.console import Console

            object.__setattr__(self, "_real", Console(**self._options))
        return self._real

    def __getattr__(self, name: str) -> Any:
        return getattr(self._console(), name)

    def rich(self) -> Any:
        """The real ``rich.console.Console``, for what takes one (``rich.progress.Progress``
        enters it as a context manager, which this stand-in is not)."""
        return self._console()

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._console(), name, value)

    def plain_stream(self, text: str) -> Any:
        """The stream to write ``text`` to as it is, or None when rich must write it.

        Rich writes a piped or redirected line unchanged when it is printable text (no
        tab, newline or control character: rich expands or strips those) without a
        ``:name:`` emoji code, and no environment variable makes it treat the stream as a
        terminal (``FORCE_COLOR``, ``TTY_COMPATIBLE``, ``TTY_INTERACTIVE``) — the cases
        ``tests/cli/test_plain_output.py`` compares with rich.
        """
        if self._real is not None or not text.isprintable() or _EMOJI.search(text):
            return None
        if any(k in os.environ for k in ("FORCE_COLOR", "TTY_COMPATIBLE", "TTY_INTERACTIVE")):
            return None
        stream = sys.stderr if self._options.get("stderr") else sys.stdout
        isatty = getattr(stream, "isatty", None)
        if isatty is None or isatty() or "ipykernel" in sys.modules:
            return None
        return stream


#: What rich reads as an emoji code (``:smile:``); a line with one is left to rich.
_EMOJI = re.compile(r":\S*:")

# soft_wrap: an error message is one line whatever the terminal width (paths stay greppable).
console: Any = _Console(stderr=True, soft_wrap=True)
out: Any = _Console(soft_wrap=True)


def _print(con: Any, plain: str, text: Callable[[], str], **rich_print: Any) -> None:
    """``text()`` printed by rich on ``con``; or ``plain`` written by hand, when it is what rich would write."""
    stream = con.plain_stream(plain)
    if stream is None:
        con.print(text(), **rich_print)
    else:
        stream.write(plain + "\n")
        stream.flush()

#: Exit status of each error class (documented in docs/cli.md).
EXIT_CODES = {"InputError": 2, "ConfigError": 3, "CalibrationError": 4, "UsageError": 2, "OSError": 2}

_SPEC = re.compile(r"^(?P<name>[a-z_]+)=(?P<path>.+?)(?::(?P<t0>[0-9.]+)-(?P<t1>[0-9.]+))?$")


def fail(msg: str, code: int = 2) -> NoReturn:
    """Print a one-line error and exit with ``code`` (the message is text: ``[heading]`` prints as written)."""
    _print(console, f"error: {msg}", lambda: f"[bold red]error:[/] {_escape(msg)}", markup=True, highlight=False)
    raise typer.Exit(code)


@contextlib.contextmanager
def errors() -> Iterator[None]:
    """Turn every expected failure into one line and its exit code (see the module docstring)."""
    try:
        yield
    except ErgocapError as e:
        fail(str(e), e.exit_code)
    except OSError as e:  # an unreadable input or an unwritable output: name the path
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        fail(f"{where}{e.strerror or e}", EXIT_CODES["OSError"])


def note(msg: str) -> None:
    """A diagnostic line on stderr (markup off: paths and brackets print as they are)."""
    _print(console, msg, lambda: msg, markup=False, highlight=False)


def warn(msg: str) -> None:
    """A warning line on stderr."""
    _print(console, f"warning: {msg}", lambda: f"[yellow]warning:[/] {_escape(msg)}", highlight=False)


def _escape(s: str) -> str:
    from rich.markup import escape

    return escape(s)


def pipeline(suit: Path, calibration: Optional[Path] = None, **kw: Any) -> Any:
    """The :class:`~ergocap.pipeline.Pipeline` of a command's options; its defaults are printed as warnings."""
    from ..pipeline import Pipeline

    p = Pipeline.from_files(suit, calibration, **{k: v for k, v in kw.items() if v is not None})
    for n in p.notes:
        warn(n)
    return p


def parse_trial_spec(spec: str, allowed: tuple[str, ...], option: str) -> tuple[str, Path, Optional[tuple[float, float]]]:
    """``NAME=TRIAL`` or ``NAME=TRIAL:T0-T1`` (seconds) → (name, path, window or None)."""
    m = _SPEC.match(spec)
    if not m:
        raise UsageError(f"{option} {spec!r}: expected NAME=TRIAL or NAME=TRIAL:T0-T1 (seconds)")
    name = m["name"]
    if name not in allowed:
        raise UsageError(f"{option} {spec!r}: {name!r} is not one of {', '.join(allowed)}")
    win = (float(m["t0"]), float(m["t1"])) if m["t0"] is not None else None
    if win is not None and not win[1] > win[0]:
        raise UsageError(f"{option} {spec!r}: the window end must be after its start")
    return name, Path(m["path"]), win


def write_angles(kin: Any, body: Any, output: Path, positions: Optional[Path] = None, bvh: Optional[Path] = None,
                 mot: Optional[Path] = None, plot: Optional[Path] = None, title: str = "") -> None:
    """Write a kinematics result as the ``kinematics`` command does (CSV/Parquet angles and extras)."""
    from ..io.table import write_table_csv  # each writer imported when its output is asked for

    table = kin.angles_table_deg()
    output.parent.mkdir(parents=True, exist_ok=True)
    if output.suffix == ".parquet":
        from ..io.parquet import write_table_parquet

        write_table_parquet(output, table)
    else:
        write_table_csv(output, table)
    if positions is not None:
        write_table_csv(positions, kin.positions_table())
    if mot is not None:
        from ..io.opensim_sto import write_mot

        write_mot(mot, kin.time_s, {k[:-4]: v for k, v in table.items() if k != "time_s"})
    if bvh is not None:
        from ..export.skeleton import write_skeleton_bvh  # the one BVH writer (ergocap export --bvh too)

        write_skeleton_bvh(bvh, body, kin.segments, kin.time_s, kin.q_VCS_BCS)
    if plot is not None:
        from .plots import plot_angles

        plot_angles(plot, kin, title=title)


def emit_table(title: str, columns: list[str], rows: list[list[str]]) -> None:
    """A result table on stdout: drawn on a terminal, tab-separated (header first, every cell
    in full) when piped or redirected, so that ``| cut`` and ``> file`` get whole numbers."""
    if out.plain_stream("") is None and out.is_terminal:
        from rich.table import Table

        t = Table(title=title)
        for c in columns:
            t.add_column(c)
        for r in rows:
            t.add_row(*r)
        out.print(t)
        return
    typer.echo("\t".join(columns))
    for r in rows:
        typer.echo("\t".join(r))


def emit_json(obj: Any) -> None:
    """A result as JSON on stdout (NaN as null, numpy as lists: :func:`ergocap.io.jsonable.jsonable`)."""
    import json

    from ..io.jsonable import jsonable

    typer.echo(json.dumps(jsonable(obj), indent=2))
