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

__all__ = ["read_json_file", "read_toml_file", "read_mapping_file"]


def _text(p: Path, what: str) -> str:
    try:
        return p.read_text()
    except FileNotFoundError:
        raise InputError(f"{what} {p} does not exist") from None
    except OSError as e:  # a folder, no permission, …
        raise InputError(f"{what} {p}: cannot read: {e.strerror}") from None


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
    text = _text(p, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{what} {p}: not valid JSON (line {e.lineno}): {e.msg}") from None


def read_toml_file(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; errors as :func:`read_json_file` (tomllib reports line and column)."""
    p = Path(path)
    text = _text(p, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{what} {p}: not valid TOML: {e}") from None


def read_mapping_file(path: str | Path, what: str) -> Any:
    """JSON when the name ends in ``.json``, TOML otherwise (files that accept both)."""
    p = Path(path)
    return read_json_file(p, what) if p.suffix.lower() == ".json" else read_toml_file(p, what)
