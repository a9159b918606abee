"""C3D optical marker trajectories, read by a bounds-checked parser of its own.

The C3D format (c3d.org, "The C3D File Format User Guide"): 512-byte blocks; block 1 is
the header, the parameter section starts at the block named by byte 0 (its byte 3 names
the processor: 84 Intel, 85 DEC, 86 MIPS — the byte order and float format of every
number in the file), and the 3-D point data start at ``POINT:DATA_START``. Each frame
holds, per point, ``x y z`` and a word whose low byte is the residual (in units of
``|POINT:SCALE|``) and whose sign marks a point not seen; then the frame's analog
samples. ``POINT:SCALE < 0`` means float32 data, else int16 scaled by ``POINT:SCALE``.

Why not ezc3d: ezc3d (a C++ library) trusts the counts and offsets of the file it is
given; a flipped bit or a truncation made it crash the process (SIGSEGV) or loop for
ever (issue 11: 23 crashes and 9 hangs in 25,000 mutated files). This reader checks
every count and offset against the file before it reads anything, so a damaged file
ends in one :class:`~ergocap.errors.InputError` naming the byte offset, and a
truncated one in a message with the number of frames it holds
(``allow_truncated=True`` reads them and says so in ``source``). ezc3d stays the
oracle of the tests (``tests/io/test_c3d.py``: the same positions on every real file).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._text import read_bytes
from .recording import InputError, MarkerRecording, check_rate

__all__ = ["read_c3d", "C3D_MAX_BYTES", "MARKER_RANGE_M"]

FORMAT = "c3d"
_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "dm": 0.1, "in": 0.0254}
_BLOCK = 512
_KEY = 0x50
_PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}

#: Largest C3D file read (decompressed): a 2-hour capture of 200 markers at 200 Hz in
#: float32 is 2.3 GB; anything larger is refused before it is read.
C3D_MAX_BYTES = 4 * 1024**3
#: Marker coordinates further than this from the lab origin are a corrupt sample (a
#: motion-capture volume is tens of metres across), not a position.
MARKER_RANGE_M = 1000.0
#: Parameters read at most (a real file has a few hundred).
_MAX_PARAMETERS = 20_000


@dataclass
class _Param:
    type: int  # -1 char, 1 byte, 2 int16, 4 float32
    dims: tuple[int, ...]
    data: bytes
    offset: int  # byte offset of the parameter record, for messages


class _Reader:
    """Numbers of one C3D file in its processor's format, every read bounds-checked."""

    def __init__(self, buf: bytes, where: str) -> None:
        self.buf = buf
        self.where = where
        self.n = len(buf)
        if self.n < _BLOCK:
            raise InputError(f"{where}: {self.n} bytes, shorter than the {_BLOCK}-byte C3D header; not a C3D file")
        if buf[1] != _KEY:
            raise InputError(f"{where}: byte 1 is 0x{buf[1]:02x}, expected 0x50 (the C3D key); not a C3D file")
        block = buf[0]
        if block < 2:
            raise InputError(f"{where}: byte 0: parameter section at block {block}; expected block 2 or later")
        self.param_start = (block - 1) * _BLOCK
        if self.param_start + 4 > self.n:
            raise InputError(f"{where}: byte 0: parameter section at byte {self.param_start}, past the end of the "
                             f"file ({self.n} bytes); truncated")
        proc = buf[self.param_start + 3]
        if proc not in _PROCESSORS:
            raise InputError(f"{where}: byte {self.param_start + 3}: processor type {proc}; expected 84 (Intel), "
                             "85 (DEC) or 86 (MIPS)")
        self.processor = _PROCESSORS[proc]
        e = ">" if self.processor == "mips" else "<"
        self.i16, self.u16, self.f32 = np.dtype(e + "i2"), np.dtype(e + "u2"), np.dtype(e + "f4")
        n_blocks = buf[self.param_start + 2]
        self.param_end = min(self.param_start + max(n_blocks, 1) * _BLOCK, self.n)

    def need(self, pos: int, size: int, what: str) -> None:
        if pos < 0 or size < 0 or pos + size > self.n:
            raise InputError(f"{self.where}: byte {pos}: {what} needs {size} bytes, the file has {max(self.n - pos, 0)} "
                             "from there; truncated or corrupt")

    def word(self, index: int) -> int:
        """Header word ``index`` (1-based, as in the C3D guide), unsigned."""
        return int(np.frombuffer(self.buf, self.u16, 1, 2 * (index - 1))[0])

    def header_float(self, index: int) -> float:
        return float(self.floats(self.buf[2 * (index - 1):2 * (index - 1) + 4])[0])

    def floats(self, raw: bytes | NDArray[np.uint8]) -> NDArray[np.float32]:
        """float32 values in the file's format (DEC's F-float converted)."""
        if self.processor != "dec":
            return np.frombuffer(raw, self.f32)
        # DEC F-float: 16-bit words in the other order, exponent bias 128 and hidden bit
        # 0.1f: swap the words, read as IEEE and divide by 4 (exact for normal numbers).
        w = np.frombuffer(raw, "<u2").reshape(-1, 2)[:, ::-1].copy()
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            return w.view("<f4").reshape(-1) / np.float32(4.0)


def _s8(b: int) -> int:
    return b - 256 if b > 127 else b


def _parameters(r: _Reader) -> dict[str, dict[str, _Param]]:
    """The parameter section: ``{GROUP: {NAME: _Param}}``; every record checked against its bounds."""
    groups: dict[int, str] = {}
    params: list[tuple[int, str, _Param]] = []
    pos = r.param_start + 4
    end = r.param_end
    buf = r.buf
    for _ in range(_MAX_PARAMETERS):
        if pos + 2 > end:
            break
        nchar = abs(_s8(buf[pos]))
        gid = _s8(buf[pos + 1])
        if nchar == 0 or gid == 0:
            break  # the end of the section (a zero name length, or padding)
        r.need(pos + 2, nchar + 2, "a parameter name and its offset")
        name = bytes(buf[pos + 2:pos + 2 + nchar]).decode("latin-1").strip().upper()
        link = pos + 2 + nchar
        (offset,) = np.frombuffer(buf, r.i16, 1, link)
        offset = int(offset)
        nxt = link + offset if offset > 0 else end
        if offset < 0 or (offset > 0 and nxt > end + _BLOCK):
            raise InputError(f"{r.where}: byte {link}: parameter {name!r}: offset {offset} to the next record points "
                             f"outside the parameter section (bytes {r.param_start}-{end})")
        if gid > 0:
            r.need(link + 2, 2, f"parameter {name!r}: type and dimensions")
            ptype = _s8(buf[link + 2])
            ndim = buf[link + 3]
            if ptype not in (-1, 1, 2, 4):
                raise InputError(f"{r.where}: byte {link + 2}: parameter {name!r}: data type {ptype}; "
                                 "expected -1 (char), 1 (byte), 2 (int16) or 4 (float)")
            if ndim > 7:
                raise InputError(f"{r.where}: byte {link + 3}: parameter {name!r}: {ndim} dimensions; at most 7")
            r.need(link + 4, ndim, f"parameter {name!r}: dimensions")
            dims = tuple(int(x) for x in buf[link + 4:link + 4 + ndim])
            count = int(np.prod(dims)) if ndim else 1
            start = link + 4 + ndim
            size = count * abs(ptype)
            if start + size > end:
                raise InputError(f"{r.where}: byte {start}: parameter {name!r}: {size} bytes of data run past the "
                                 f"parameter section (ends at byte {end}); truncated or corrupt")
            params.append((gid, name, _Param(ptype, dims, bytes(buf[start:start + size]), pos)))
        else:
            groups[-gid] = name
        if offset == 0:
            break
        if nxt <= pos:
            raise InputError(f"{r.where}: byte {link}: parameter {name!r}: offset {offset} does not move forward")
        pos = nxt
    else:
        raise InputError(f"{r.where}: more than {_MAX_PARAMETERS} parameters; not a C3D parameter section")
    out: dict[str, dict[str, _Param]] = {}
    for gid, name, p in params:
        out.setdefault(groups.get(gid, f"GROUP{gid}"), {})[name] = p
    return out


def _strings(r: _Reader, p: _Param, what: str) -> list[str]:
    if p.type != -1:
        raise InputError(f"{r.where}: byte {p.offset}: {what}: data type {p.type}, expected characters (-1)")
    if not p.dims:
        return [p.data.decode("latin-1").strip()]
    width = p.dims[0]
    n = int(np.prod(p.dims[1:])) if len(p.dims) > 1 else 1
    return [p.data[i * width:(i + 1) * width].decode("latin-1").strip() for i in range(n)] if width else [""] * n


def _numbers(r: _Reader, p: _Param) -> NDArray[np.float64]:
    if p.type == 4:
        return r.floats(p.data).astype(np.float64)
    if p.type == 2:
        return np.frombuffer(p.data, r.i16).astype(np.float64)
    if p.type == 1:
        return np.frombuffer(p.data, np.uint8).astype(np.float64)
    raise InputError(f"{r.where}: byte {p.offset}: expected a number parameter, got characters")


def _number(r: _Reader, params: dict, group: str, name: str, default: float | None = None) -> float | None:
    p = params.get(group, {}).get(name)
    if p is None:
        return default
    v = _numbers(r, p)
    if v.size == 0:
        return default
    return float(v[0])


def _u16_count(v: float | None) -> int | None:
    """Counts stored in int16 parameters wrap above 32767 (``POINT:USED``, ``POINT:FRAMES``)."""
    if v is None:
        return None
    return int(v) + 65536 if v < 0 else int(v)


def _bytes_of(path: Path, where: str) -> bytes:
    try:
        return read_bytes(path, C3D_MAX_BYTES)
    except InputError as e:
        raise InputError(str(e).replace(str(path), where, 1)) from None


def read_c3d(path: str | Path, allow_truncated: bool = False) -> MarkerRecording:
    """Read the 3-D points (markers) of a C3D file.

    Parameters
    ----------
    path : str or Path
        ``.c3d``, or a gzipped one.
    allow_truncated : bool
        Read the complete frames of a file shorter than its header says (and record
        ``source["truncated"] = {"frames_declared", "frames_found"}``) instead of refusing it.

    Returns
    -------
    MarkerRecording
        Positions in metres (scaled from ``POINT:UNITS``), labels from ``POINT:LABELS``
        (and ``LABELS2``… for more than 255 points), ``rate_hz`` from ``POINT:RATE``,
        ``time_s`` from 0 at the first frame (``source["first_frame"]`` is its 0-based
        number in the capture, as ezc3d gives it). A marker sample with a negative residual word (the C3D flag for
        "not seen"), exactly ``(0, 0, 0)`` or not finite is NaN.

    Raises
    ------
    InputError
        Missing file; not a C3D file; a count or offset that does not fit the file (with
        its byte offset); a truncated file (with the frames it holds) unless
        ``allow_truncated``; missing POINT parameters; a frame rate outside
        :data:`~ergocap.io.recording.RATE_RANGE_HZ`; a marker further than
        :data:`MARKER_RANGE_M` from the origin.
    """
    where = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{where}: no such file")
    buf = _bytes_of(p, where)
    r = _Reader(buf, where)
    params = _parameters(r)
    point = params.get("POINT")
    if point is None:
        raise InputError(f"{where}: no POINT parameter group; expected it in every C3D file")

    m = r.word(2)
    used = _u16_count(_number(r, params, "POINT", "USED"))
    if used is not None and used != m:
        raise InputError(f"{where}: POINT:USED = {used} but the header (word 2) says {m} points")
    scale = _number(r, params, "POINT", "SCALE")
    scale = r.header_float(7) if scale is None else scale
    if not np.isfinite(scale) or scale == 0:
        raise InputError(f"{where}: POINT:SCALE = {scale}: expected a finite non-zero scale (negative: float data)")
    is_float = scale < 0
    ds = _u16_count(_number(r, params, "POINT", "DATA_START"))
    ds = r.word(9) if ds is None or ds == 0 else ds
    data_at = (ds - 1) * _BLOCK
    if ds < 2 or data_at < r.param_start + 4:
        raise InputError(f"{where}: POINT:DATA_START = block {ds}: expected a block after the parameter section "
                         f"(which starts at block {r.param_start // _BLOCK + 1})")
    first, last = r.word(4), r.word(5)
    frames = last - first + 1 if last >= first else 0
    pf = _u16_count(_number(r, params, "POINT", "FRAMES"))
    if pf is not None and pf > frames:
        frames = pf  # more than 65535 frames: the header's word cannot hold the count
    analog = r.word(3)
    word = 4 if is_float else 2
    frame_bytes = (4 * m + analog) * word

    labels: list[str] = []
    if "LABELS" in point:
        labels = _strings(r, point["LABELS"], "POINT:LABELS")
    elif m:
        raise InputError(f"{where}: parameter POINT:LABELS missing; expected it in every C3D file")
    k = 2
    while f"LABELS{k}" in point:
        labels += _strings(r, point[f"LABELS{k}"], f"POINT:LABELS{k}")
        k += 1
    labels = labels[:m]
    if len(labels) < m:
        raise InputError(f"{where}: POINT:LABELS has {len(labels)} names for {m} points")
    if len(set(labels)) != len(labels):
        dup = sorted({s for s in labels if labels.count(s) > 1})
        raise InputError(f"{where}: POINT:LABELS repeats {dup}; expected unique marker names")
    units = "m"
    if m:
        if "UNITS" not in point:
            raise InputError(f"{where}: parameter POINT:UNITS missing; expected it in every C3D file")
        got = _strings(r, point["UNITS"], "POINT:UNITS")
        units = (got[0] if got else "").strip().lower()
        if units not in _TO_M:
            raise InputError(f"{where}: POINT:UNITS = {units!r}: expected one of {list(_TO_M)}")
    rate = _number(r, params, "POINT", "RATE")
    rate = r.header_float(11) if rate is None else rate
    check_rate(rate, f"{where}: POINT:RATE")

    source: dict[str, Any] = {"format": FORMAT, "files": [where], "units_in_file": units, "first_frame": max(first - 1, 0),
                              "processor": r.processor}
    available = max(r.n - data_at, 0)
    found = available // frame_bytes if frame_bytes else frames
    if found < frames:
        msg = (f"{where}: truncated: the header declares {frames} frames of {frame_bytes} bytes from byte {data_at}, "
               f"the file ({r.n} bytes) holds {found} complete frames")
        if not allow_truncated:
            raise InputError(msg + " (read them with allow_truncated=True)")
        source["truncated"] = {"frames_declared": frames, "frames_found": int(found)}
        frames = int(found)

    n = frames
    if m and n:
        block = np.frombuffer(buf, np.uint8, n * frame_bytes, data_at).reshape(n, frame_bytes)[:, :4 * m * word]
        raw = block.reshape(-1)
        if is_float:
            vals = r.floats(raw.tobytes()).astype(np.float64).reshape(n, m, 4)
            xyz = vals[..., :3]
            with np.errstate(invalid="ignore"):
                w4 = np.where(np.isfinite(vals[..., 3]), np.clip(vals[..., 3], -32768, 32767), -1).astype(np.int64)
        else:
            vals = np.frombuffer(raw.tobytes(), r.i16).astype(np.int64).reshape(n, m, 4)
            xyz = vals[..., :3] * scale
            w4 = vals[..., 3]
        xyz = xyz * _TO_M[units]
        res = np.where(w4 < 0, -1.0, (w4 & 0xFF) * abs(scale))
    else:
        xyz = np.zeros((n, m, 3))
        res = np.zeros((n, m))
    lost = (res < 0) | np.all(xyz == 0, axis=-1) | ~np.all(np.isfinite(xyz), axis=-1)
    xyz[lost] = np.nan
    far = np.abs(xyz) > MARKER_RANGE_M
    if far.any():
        i, j, _ = (int(x) for x in np.argwhere(far)[0])
        raise InputError(f"{where}: frame {first + i}: marker {labels[j]!r} at {xyz[i, j].tolist()} m, further than "
                         f"{MARKER_RANGE_M:g} m from the lab origin; a corrupt sample (check POINT:SCALE and UNITS)")
    source["residuals"] = res  # (N, M); -1 where not seen
    return MarkerRecording(time_s=np.arange(n) / rate, labels=tuple(labels), positions_m=xyz, rate_hz=float(rate),
                           source=source)
