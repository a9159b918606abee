"""Reading small JSON and TOML files (artifacts, section lists, rules, suit files) with one error style.

Every caller gets an :class:`InputError` that names the file, what it was supposed to
be, and the line of a syntax error (or the byte offset of a byte that is not UTF-8),
instead of a bare ``FileNotFoundError``, ``JSONDecodeError`` or ``UnicodeDecodeError``.

Limits hold *before* parsing, so that no file can exhaust the parser: at most
:data:`MAX_CONFIG_BYTES` bytes and :data:`MAX_DEPTH` levels of nesting (JSON's and
TOML's parsers recurse once per level; ten thousand ``[`` were a RecursionError), and
the parsed document is checked again for depth and size (TOML's dotted keys nest
without brackets).
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .recording import InputError

__all__ = ["read_json_file", "read_toml_file", "read_mapping_file", "parse_json_text", "check_document",
           "MAX_CONFIG_BYTES", "MAX_DEPTH", "MAX_ITEMS"]

#: Largest configuration or artifact file read (a body calibration is a few kB).
MAX_CONFIG_BYTES = 16 * 1024 * 1024
#: Deepest nesting accepted (ergocap's own files nest at most 6 levels).
MAX_DEPTH = 64
#: Most values (list items, table entries) a document may hold in all.
MAX_ITEMS = 2_000_000

# Strings and comments do not nest: blank them out before counting brackets.
_JSON_STRINGS = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)
_TOML_STRINGS = re.compile(rb'"""(?:[^\\]|\\.)*?"""|\'\'\'.*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*', re.S)


def _bracket_depth(data: bytes, strings: re.Pattern[bytes]) -> tuple[int, int]:
    """Deepest ``[``/``{`` nesting outside strings, and the byte offset where it is reached."""
    blank = strings.sub(lambda m: b" " * len(m.group()), data)
    a = np.frombuffer(blank, dtype=np.uint8)
    step = np.zeros(a.size, dtype=np.int32)
    step[(a == 0x5B) | (a == 0x7B)] = 1
    step[(a == 0x5D) | (a == 0x7D)] = -1
    if not step.any():
        return 0, 0
    depth = np.cumsum(step)
    i = int(np.argmax(depth))
    return int(depth[i]), i


def check_document(doc: Any, where: str, max_depth: int = MAX_DEPTH, max_items: int = MAX_ITEMS) -> Any:
    """Refuse a parsed document that nests deeper than ``max_depth`` or holds more than
    ``max_items`` values (walked without recursion); returns it unchanged."""
    stack = [(doc, 1, "")]
    items = 0
    while stack:
        x, d, path = stack.pop()
        if isinstance(x, dict):
            children = [(v, f"{path}.{k}" if path else str(k)) for k, v in x.items()]
        elif isinstance(x, list):
            children = [(v, f"{path}[{i}]") for i, v in enumerate(x)]
        else:
            continue
        items += len(children)
        if d > max_depth:
            raise InputError(f"{where}: field {path[:80]!r} nests more than {max_depth} levels deep; expected a flat "
                             "configuration")
        if items > max_items:
            raise InputError(f"{where}: more than {max_items} values; refused")
        stack.extend((v, d + 1, p) for v, p in children if isinstance(v, (dict, list)))
    return doc


def _bytes(p: Path, what: str) -> bytes:
    try:
        size = p.stat().st_size
        if p.is_file() and size > MAX_CONFIG_BYTES:
            raise InputError(f"{what} {p}: {size} bytes; a {what} is at most {MAX_CONFIG_BYTES} bytes")
        with open(p, "rb") as f:
            data = f.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise InputError(f"{what} {p} does not exist") from None
    except OSError as e:  # a folder, no permission, …
        raise InputError(f"{what} {p}: cannot read: {e.strerror or e}") from None
    if len(data) > MAX_CONFIG_BYTES:
        raise InputError(f"{what} {p}: more than {MAX_CONFIG_BYTES} bytes; refused")
    return data


def _decode(data: bytes, p: Path, what: str) -> str:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise InputError(f"{what} {p}: line {line} (byte {e.start}): byte 0x{data[e.start]:02x} is not UTF-8 text; "
                         "expected a UTF-8 file") from None
    return text.removeprefix("\ufeff")


def parse_json_text(data: bytes | str, where: str) -> Any:
    """Parse JSON bytes under the depth and size limits; :class:`InputError` naming ``where`` on any problem."""
    raw = data.encode() if isinstance(data, str) else bytes(data)
    depth, at = _bracket_depth(raw, _JSON_STRINGS)
    if depth > MAX_DEPTH:
        raise InputError(f"{where}: byte {at}: nested {depth} levels deep; at most {MAX_DEPTH} are accepted")
    text = raw.decode("utf-8", errors="strict") if isinstance(data, (bytes, bytearray)) else data
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{where}: not valid JSON (line {e.lineno}): {e.msg}") from None
    except (ValueError, RecursionError, MemoryError) as e:  # e.g. an integer of more than 4300 digits
        raise InputError(f"{where}: not valid JSON: {str(e)[:120] or type(e).__name__}") from None
    return check_document(doc, where)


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
        The file is missing, larger than :data:`MAX_CONFIG_BYTES`, not UTF-8, nested
        deeper than :data:`MAX_DEPTH` or not valid JSON (with the line of the error).
    """
    p = Path(path)
    data = _bytes(p, what)
    text = _decode(data, p, what)
    return parse_json_text(text.encode(), f"{what} {p}")


def read_toml_file(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; errors as :func:`read_json_file` (tomllib reports line and column)."""
    p = Path(path)
    data = _bytes(p, what)
    text = _decode(data, p, what)
    depth, at = _bracket_depth(text.encode(), _TOML_STRINGS)
    if depth > MAX_DEPTH:
        line = text.encode().count(b"\n", 0, at) + 1
        raise InputError(f"{what} {p}: line {line}: nested {depth} levels deep; at most {MAX_DEPTH} are accepted")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{what} {p}: not valid TOML: {e}") from None
    except (ValueError, RecursionError, MemoryError) as e:
        raise InputError(f"{what} {p}: not valid TOML: {str(e)[:120] or type(e).__name__}") from None
    return check_document(doc, f"{what} {p}")


def read_mapping_file(path: str | Path, what: str) -> Any:
    """JSON when the name ends in ``.json``, TOML otherwise (files that accept both)."""
    p = Path(path)
    return read_json_file(p, what) if p.suffix.lower() == ".json" else read_toml_file(p, what)
