"""The ``ergocap`` command: a thin shell over :class:`ergocap.pipeline.Pipeline` (no computation lives here).

Each stage adds its commands in a module of its own, ``ergocap/cli/cmd_<stage>.py``
(``from .main import app`` then ``@app.command(...)`` or ``app.add_typer(...)``); this
module imports every one of them. Options, errors and outputs shared by the commands are
in :mod:`ergocap.cli._common`.
"""

from __future__ import annotations

import contextlib
from typing import Iterator, MutableMapping

import typer

from ._coercion import install as _plain_option_coercion

_plain_option_coercion()  # plain option values without pydantic (0.15-0.25 s per command; see _coercion)

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="ergocap: wearable-IMU ergonomics.")


def _register_stage_commands() -> None:
    """Import every ``ergocap/cli/cmd_*.py``: each registers its commands on :data:`app`."""
    import importlib
    import pkgutil

    from .. import cli

    for m in sorted(pkgutil.iter_modules(cli.__path__), key=lambda m: m.name):
        if m.name.startswith("cmd_"):
            importlib.import_module(f"ergocap.cli.{m.name}")


_register_stage_commands()


@contextlib.contextmanager
def only_invoked(argv: list[str]) -> Iterator[None]:
    """While inside, :data:`app` holds only the command ``argv`` names (plus one other).

    typer builds the click command of every registered command on each run (their
    signatures, type hints and options: ~0.03 CPU s for the 30-odd commands), though one
    runs. When ``argv`` starts with a known command or group, the others are left out for
    the run; a second one stays so that typer still builds a group (usage lines, errors
    and exit codes are the group's: ``ergocap <command> ...``). Anything else — no
    command, an option first, an unknown name (typer's "No such command" and its
    suggestions) — runs the whole app.
    """
    name = argv[0] if argv else ""
    named = [c for c in app.registered_commands
             if (c.name or (typer.main.get_command_name(c.callback.__name__) if c.callback else None)) == name]
    groups = [g for g in app.registered_groups if g.name == name]
    if name.startswith("-") or len(named) + len(groups) != 1:
        yield
        return
    saved = app.registered_commands, app.registered_groups
    other = next(c for c in app.registered_commands if c not in named)
    app.registered_commands, app.registered_groups = named + [other], groups
    try:
        yield
    finally:
        app.registered_commands, app.registered_groups = saved


#: The environment variables OpenBLAS (numpy's and scipy's BLAS) takes its thread count from, in its order.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def one_blas_thread(environ: MutableMapping[str, str]) -> None:
    """Run numpy's BLAS on one thread in this process (and its children) unless the user chose a count.

    OpenBLAS starts one worker thread per further core when numpy is imported, and the
    workers spin before they sleep: 0.04-0.09 CPU s per command on this project's 2-core
    machine (``docs/performance.md``), for nothing — ergocap's products are 3×3 and 4×4
    per frame, which OpenBLAS runs on the calling thread anyway. A count the user set
    (any of :data:`BLAS_THREAD_VARIABLES`) is left as it is; worker processes (``fleet``)
    inherit the choice, as Ray's workers get ``OMP_NUM_THREADS=1`` from Ray.
    """
    if not any(k in environ for k in BLAS_THREAD_VARIABLES):
        environ["OPENBLAS_NUM_THREADS"] = "1"


def main() -> None:  # pragma: no cover - entry point
    """The console script: the app, with any expected error that escaped a command made one line."""
    import os
    import sys

    from ._common import errors

    one_blas_thread(os.environ)  # before the command imports numpy
    with errors(), only_invoked(sys.argv[1:]):
        app()
