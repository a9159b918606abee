"""The ``ergocap`` command: a thin shell over :class:`ergocap.pipeline.Pipeline` (no computation lives here).

Each stage adds its commands in a module of its own, ``ergocap/cli/cmd_<stage>.py``
(``from .main import app`` then ``@app.command(...)`` or ``app.add_typer(...)``); this
module imports every one of them. Options, errors and outputs shared by the commands are
in :mod:`ergocap.cli._common`.
"""

from __future__ import annotations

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


def main() -> None:  # pragma: no cover - entry point
    """The console script: the app, with any expected error that escaped a command made one line."""
    from ._common import errors

    with errors():
        app()
