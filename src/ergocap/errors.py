"""The errors ergocap raises on purpose, under one base class.

Every failure a user can cause ends in one of these, with a message that names the
file (and line, field or byte offset) or the option, and what was expected. The CLI
maps each class to a one-line message and an exit code (``docs/cli.md``); anything
else reaching the CLI is a bug.

=====================  ====  ==========================================================
class                  exit  meaning
=====================  ====  ==========================================================
:class:`InputError`      2   a file or data stream is unreadable, malformed or implausible
:class:`ConfigError`     3   a suit, task, rules or pipeline configuration is invalid
:class:`CalibrationError` 4  a calibration cannot be made, or does not apply to this data
:class:`UsageError`      2   the API or a command was called wrongly (a bad option value or
                             combination; 2 is also what the command-line parser returns)
=====================  ====  ==========================================================

All subclass :class:`ValueError` as well, so existing ``except ValueError`` keeps working.
"""

from __future__ import annotations

__all__ = ["ErgocapError", "InputError", "ConfigError", "CalibrationError", "UsageError"]


class ErgocapError(ValueError):
    """Base of every error ergocap raises on purpose; ``exit_code`` is the CLI's status."""

    exit_code: int = 1


class InputError(ErgocapError):
    """Bad input data: the message names the file, line or field and what was expected."""

    exit_code = 2


class ConfigError(ErgocapError):
    """An invalid configuration (suit, task, rules, pipeline options): names the field."""

    exit_code = 3


class CalibrationError(ErgocapError):
    """A calibration that cannot be made (degenerate data) or does not apply to this data."""

    exit_code = 4


class UsageError(ErgocapError):
    """A wrong call: an option value or arguments that do not go together."""

    exit_code = 2
