"""Reading small JSON and TOML files (artifacts, section lists, rules, suit files) with one error style.

Every caller gets an :class:`InputError` that names the file, what it was supposed to
be, and the line of a syntax error, instead of a bare ``FileNotFoundError`` or
``JSONDecodeError``.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from .recording import InputError

__all__ = ["read_json_file", "read_toml_file"]


def read_json_file(path: str | Path, what: str) -> Any:
    """Parse a JSON file.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is (``"calibration file"``), used in error messages.

    Returns
    -------
    Any
        The parsed document.

    Raises
    ------
    InputError
        The file is missing or not valid JSON (with the line of the error).
    """
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise InputError(f"{what} {p} does not exist") from None
    except json.JSONDecodeError as e:
        raise InputError(f"{what} {p}: not valid JSON (line {e.lineno}): {e.msg}") from None


def read_toml_file(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; errors as :func:`read_json_file` (tomllib reports line and column)."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise InputError(f"{what} {p} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{what} {p}: not valid TOML: {e}") from None
