"""Shared helpers of the text readers: transparent gzip, numeric cells with line-numbered errors."""

from __future__ import annotations

import gzip
import io
import itertools
import math
import zlib
from pathlib import Path
from typing import IO, Sequence

import numpy as np
from numpy.typing import NDArray

from .recording import UNIT_NORM_TOLERANCE, InputError, check_quaternions

GZIP_MAGIC = b"\x1f\x8b"

#: Largest text a reader takes in (after decompression): a full-day export of one
#: sensor is a few hundred MB; a larger input, or a gzip bomb, is refused before it is
#: held in memory.
MAX_TEXT_BYTES = 2 * 1024**3
#: A numeric cell longer than this is not a number (a float needs at most ~25 characters):
#: refused before it is copied into a fixed-width array of that width for every cell.
MAX_NUMBER_CHARS = 64

#: What reading a damaged (gzipped) file may raise besides OSError.
READ_ERRORS = (OSError, EOFError, zlib.error, gzip.BadGzipFile)


def is_float(x: str) -> bool:
    """True if ``x`` parses as a float (used to point at the first bad cell of a row)."""
    try:
        float(x)
        return True
    except ValueError:
        return False


def is_gzip(path: str | Path) -> bool:
    """True if the file starts with the gzip magic bytes (whatever its name)."""
    with open(path, "rb") as f:
        return f.read(2) == GZIP_MAGIC


def open_text(path: str | Path) -> IO[str]:
    """Open a text file for reading, decompressing it if it is gzip.

    Raises
    ------
    InputError
        If the file does not exist or is not UTF-8 / Latin-1 text.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    raw: IO[bytes] = gzip.open(path, "rb") if is_gzip(path) else open(path, "rb")
    # Movella exports carry a Latin-1 "©" in their header; errors="replace" keeps a
    # stray byte from hiding the real problem (which the numeric parser reports).
    return io.TextIOWrapper(raw, encoding="utf-8", errors="replace", newline=None)


def read_bytes(path: str | Path, limit: int | None = None) -> bytes:
    """The bytes of a (possibly gzipped) file, at most ``limit`` of them (default :data:`MAX_TEXT_BYTES`).

    Raises
    ------
    InputError
        Missing or unreadable file, a damaged gzip stream, or more than ``limit`` bytes.
    """
    path = Path(path)
    limit = MAX_TEXT_BYTES if limit is None else limit
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        with open(path, "rb") as f:
            gz = f.read(2) == GZIP_MAGIC
            f.seek(0)
            if not gz:
                size = path.stat().st_size
                if size > limit:
                    raise InputError(f"{path}: {size} bytes, more than the {limit} a reader takes in; refused")
                return f.read()
            parts, n = [], 0
            with gzip.GzipFile(fileobj=f) as g:
                while chunk := g.read(1 << 20):  # in chunks: a gzip bomb stops at the limit
                    n += len(chunk)
                    if n > limit:
                        raise InputError(f"{path}: more than {limit} bytes once decompressed; refused")
                    parts.append(chunk)
            return b"".join(parts)
    except READ_ERRORS as e:  # truncated or corrupt gzip stream, unreadable file
        raise InputError(f"{path}: cannot read: {e}") from None


def read_lines(path: str | Path) -> list[str]:
    """All lines of a (possibly gzipped) text file, without line endings.

    Bytes that are not UTF-8 become U+FFFD (Movella exports carry a Latin-1 "©" in their
    header): a stray byte in a number is then reported by the numeric parser, with its line.
    """
    return read_bytes(path).decode("utf-8", errors="replace").splitlines()


def head_text(path: str | Path, n_bytes: int = 4096) -> str:
    """The first ``n_bytes`` of a file as text (gzip transparent), for format sniffing."""
    try:
        with open_text(path) as f:
            return f.read(n_bytes)
    except (*READ_ERRORS, InputError):
        return ""


def stem(path: str | Path) -> str:
    """File name without ``.gz`` and the format suffix: ``a/b/x.csv.gz`` -> ``x``."""
    name = Path(path).name
    if name.lower().endswith(".gz"):
        name = name[:-3]
    return Path(name).stem


def parse_numbers(
    cells: Sequence[Sequence[str]],
    lines: Sequence[int],
    names: Sequence[str],
    where: str,
) -> NDArray[np.float64]:
    """Convert a block of text cells to floats.

    Empty cells and ``nan`` become NaN (a gap, never a number); anything else that is not
    a finite number raises.

    Parameters
    ----------
    cells : sequence of rows of str, shape (n, k)
    lines : sequence of int
        1-based file line of each row.
    names : sequence of str
        Column names (k), for error messages.
    where : str
        File name for error messages.

    Returns
    -------
    numpy.ndarray, shape (n, k)

    Raises
    ------
    InputError
        Naming the file, line and column of the first bad cell.
    """
    k = len(names)
    if len(cells) == 0:
        return np.empty((0, k))
    if max(map(len, itertools.chain.from_iterable(cells)), default=0) > MAX_NUMBER_CHARS:
        for i, row in enumerate(cells):
            for j, c in enumerate(row):
                if len(c) > MAX_NUMBER_CHARS:
                    raise InputError(f"{where}: line {lines[i]}: column {names[j]!r}: expected a number, got "
                                     f"{len(c)} characters ({str(c)[:40]!r}…)")
    nan = float("nan")
    try:
        # float() itself: twice as fast as numpy's string arrays (np.char.strip + astype) and
        # the same rules (surrounding blanks allowed; a blank cell is a gap).
        out = np.array([[float(c) if c.strip() else nan for c in row] for row in cells], dtype=float)
        if out.shape != (len(cells), k):
            raise ValueError
    except ValueError:
        out = None
    if out is None or not np.all(np.isfinite(out) | np.isnan(out)):
        # Point at the first bad cell (a blank cell is a gap, not an error).
        for i, row in enumerate(cells):
            if len(row) != k:
                raise InputError(f"{where}: line {lines[i]}: expected {k} columns ({', '.join(names)}), got {len(row)}")
            for j, c in enumerate(row):
                c = str(c).strip()
                if not c:
                    continue
                try:
                    v = float(c)
                except ValueError:
                    v = None
                if v is None or math.isinf(v):
                    raise InputError(
                        f"{where}: line {lines[i]}: column {names[j]!r}: expected a number, got {c!r}"
                    ) from None
    return out


def checked_quaternions(q: NDArray[np.float64], lines: Sequence[int], where: str) -> NDArray[np.float64]:
    """:func:`check_quaternions` with the file line of each row (rows need not be consecutive lines)."""
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.linalg.norm(q, axis=-1)
    bad = np.argwhere(np.all(np.isfinite(q), axis=-1) & ~(np.abs(n - 1.0) <= UNIT_NORM_TOLERANCE))
    if bad.size:
        i = int(bad[0][0])
        check_quaternions(q[i : i + 1], where, first_line=int(lines[i]))  # raises with that line
    return check_quaternions(q, where)


def split_rows(
    lines: list[str], start: int, sep: str, n_fields: int, where: str, allow_extra_empty: bool = False
) -> tuple[list[list[str]], list[int]]:
    """Split data lines ``lines[start:]`` into exactly ``n_fields`` cells each.

    Blank lines are skipped. ``allow_extra_empty`` accepts trailing empty cells beyond
    ``n_fields`` (a trailing separator).

    Returns
    -------
    rows : list of list of str
    line_numbers : list of int
        1-based line of each row.

    Raises
    ------
    InputError
        On a line with too few or too many cells (e.g. a truncated last line).
    """
    rows: list[list[str]] = []
    nums: list[int] = []
    for i in range(start, len(lines)):
        text = lines[i]
        if not text.strip():
            continue
        parts = text.split(sep)
        if len(parts) > n_fields and allow_extra_empty and all(not p.strip() for p in parts[n_fields:]):
            parts = parts[:n_fields]
        if len(parts) != n_fields:
            hint = " (truncated line?)" if len(parts) < n_fields else ""
            raise InputError(
                f"{where}: line {i + 1}: expected {n_fields} {sep!r}-separated fields as in the header, "
                f"got {len(parts)}{hint}"
            )
        rows.append(parts)
        nums.append(i + 1)
    return rows, nums


def numeric_columns(
    lines: list[str],
    start: int,
    sep: str,
    n_fields: int,
    columns: Sequence[int],
    allow_extra_empty: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.int64]] | None:
    """The fast path of :func:`split_rows` + :func:`parse_numbers` for a plain numeric block.

    Converts columns ``columns`` of the data lines ``lines[start:]`` in one
    ``numpy.loadtxt`` call (its C parser; the per-cell Python of the general path costs
    ~30 ms per 2,500-line sensor file, this ~8 ms). Gives exactly what the general path
    gives — empty cells and ``nan`` are NaN, numbers are read as ``float`` reads them —
    or None whenever the block is not plain: a blank line, a line with another number of
    fields (trailing empty fields aside when ``allow_extra_empty``), a cell longer than
    :data:`MAX_NUMBER_CHARS`, a cell ``loadtxt`` does not read (blanks, ``1_000``,
    non-ASCII digits, text) or an infinite value. The caller then takes the general path,
    which reads what is readable and names the file, line and column of what is not.

    Returns
    -------
    values : numpy.ndarray, shape (n, len(columns))
    line_numbers : numpy.ndarray of int64, shape (n,)
        1-based line of each row.
    """
    data = lines[start:]
    if not data or len(sep) != 1 or sep in "\n\r" or not columns:
        return None
    want = n_fields - 1
    counts = [ln.count(sep) for ln in data]
    if any(c != want for c in counts):
        if not allow_extra_empty:
            return None
        for ln, c in zip(data, counts):
            if c < want or (c > want and ln.split(sep, n_fields)[-1].replace(sep, "").strip()):
                return None
    if not all(ln.strip() for ln in data):
        return None  # blank lines are skipped by the general path: line numbers would shift
    text = "\n".join(data)
    # A cell longer than MAX_NUMBER_CHARS (in bytes: at least as long as in characters).
    raw = np.frombuffer(f"\n{text}\n".encode(), np.uint8)
    ends = np.flatnonzero((raw == ord(sep)) | (raw == 10))
    if np.diff(ends).max() > MAX_NUMBER_CHARS + 1:
        return None
    # Empty cells (a gap, never a number) are NaN. A column empty on the first line (a
    # column exported but unused, e.g. SampleTimeFine) is converted cell by cell in Python;
    # any other gap makes loadtxt fail, and the text is re-read with "nan" in every empty
    # cell (between two separators — twice: "a,,,b" overlaps —, at the start and at the end
    # of a line), which costs a copy of the text per substitution.
    first = data[0].split(sep)
    gaps = {c: _gap_or_float for c in columns if c < len(first) and not first[c].strip()}
    read = dict(delimiter=sep, usecols=list(columns), dtype=np.float64, comments=None, quotechar=None, ndmin=2)
    try:  # the lines as a list: loadtxt takes each as a line, ~10 % faster than the joined text
        values = np.loadtxt(data, converters=gaps or None, **read)
    except ValueError:
        text = f"\n{text}\n"
        empty = sep + sep
        text = (text.replace(empty, f"{sep}nan{sep}").replace(empty, f"{sep}nan{sep}")
                .replace(f"\n{sep}", f"\nnan{sep}").replace(f"{sep}\n", f"{sep}nan\n"))
        try:
            values = np.loadtxt(io.StringIO(text[1:]), **read)
        except ValueError:
            return None
    if values.shape != (len(data), len(columns)) or not np.all(np.isfinite(values) | np.isnan(values)):
        return None
    return values, np.arange(start + 1, start + 1 + len(data), dtype=np.int64)


def _gap_or_float(c: str) -> float:
    """One cell as :func:`parse_numbers` reads it: blank is NaN (a gap), else ``float``."""
    return float(c) if c.strip() else math.nan


def cell(lines: Sequence[str], line_number: int, sep: str, column: int) -> str:
    """The text of one cell (``line_number`` 1-based), for error messages."""
    parts = lines[line_number - 1].split(sep)
    return parts[column] if column < len(parts) else ""
