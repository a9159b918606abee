"""Load one take — a file or a folder of per-sensor files — whatever its format.

Formats are recognised from the content, not the file name (``.gz`` is transparent):

============  =====================================================================
format        recognised by
============  =====================================================================
movella_dot   ``sep=,`` first line, or a comma header with PacketCounter/SampleTimeFine
xsens_mt      ``//`` header lines and a tab-separated header (PacketCounter, Mat[1][1] …)
opensim_sto   an ``endheader`` line (``DataType=Quaternion`` for a Recording)
mvnx          an ``<mvnx`` root element
parquet       the ``PAR1`` magic bytes (a file written by ``write_recording_parquet``)
live          a folder with an ergocap live-recording ``manifest.json`` (``ergocap.io.live_recording``)
============  =====================================================================
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

from . import live_recording, movella_dot, mvnx, opensim_sto, parquet, xsens_mt
from ._streams import align
from ._text import head_text
from .recording import InputError, Recording

__all__ = ["read_trial", "detect_format", "FORMATS"]

#: Formats :func:`read_trial` reads, and whether a folder may hold one file per sensor.
FORMATS: dict[str, bool] = {"movella_dot": True, "xsens_mt": True, "opensim_sto": False, "mvnx": False, "parquet": False}

_PER_SENSOR: dict[str, tuple[Callable, str, dict]] = {
    "movella_dot": (movella_dot.read_stream, "ENU", {"mag_unit": "a.u."}),
    "xsens_mt": (xsens_mt.read_stream, "ENU", {"mag_unit": "a.u."}),
}
_SINGLE: dict[str, Callable[[str | Path], Recording]] = {
    "opensim_sto": opensim_sto.read_quaternion_sto,
    "mvnx": mvnx.read_mvnx,
    "parquet": parquet.read_recording_parquet,
}
#: File suffixes considered when a folder is given (other files, e.g. .c3d, are left alone).
_CANDIDATES = (".csv", ".txt", ".sto", ".mvnx", ".parquet")


def detect_format(path: str | Path) -> str | None:
    """Name of the recording format of a file, from its content; None if unknown.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    str or None
        One of :data:`FORMATS`, ``"c3d"`` for a C3D marker file, or None.
    """
    p = Path(path)
    with open(p, "rb") as f:
        magic = f.read(4)
    if magic == b"PAR1":
        return "parquet"
    if len(magic) >= 2 and magic[0] < 0x20 and magic[1] == 0x50:
        return "c3d"  # C3D: byte 2 is 0x50 (the 'P' of the parameter section key)
    head = head_text(p)
    if mvnx.looks_like_mvnx(head):
        return "mvnx"
    if opensim_sto.looks_like_opensim(head):
        return "opensim_sto"
    if movella_dot.looks_like_movella_dot(head):
        return "movella_dot"
    if xsens_mt.looks_like_xsens_mt(head):
        return "xsens_mt"
    return None


def _suffix(p: Path) -> str:
    name = p.name.lower()
    return Path(name[:-3] if name.endswith(".gz") else name).suffix


def read_trial(path: str | Path, format: str | None = None, *, until_s: float | None = None) -> Recording:
    """Read one take of IMU data.

    Parameters
    ----------
    path : str or Path
        A file (one sensor, or several as in ``.sto``, ``.mvnx``, ``.parquet``) or a
        folder holding one file per sensor of the same format (DOT CSVs or MT text
        exports; other files such as ``.c3d`` or README are ignored). ``.gz`` files
        are decompressed transparently.
    format : str, optional
        One of :data:`FORMATS`; detected from the content when omitted.
    until_s : float, optional
        Only the samples up to this time are needed (a calibration window's end): the
        reader may stop after them. The recording then holds at least every sample with
        ``time_s <= until_s`` — the same samples, times and gaps as the whole take's —
        and ``source["read_until_s"]`` says it was read so; rows past the cut are neither
        read nor checked. Xsens MT exports with an ``Update Rate`` header and a shared
        packet counter stop there; any other take, or one whose files start too far
        apart or that the cut would make fail, is read whole.

    Returns
    -------
    Recording
        Sensors of a folder sorted by file name. Files that differ in start or length
        are aligned on their common sample range — by the shared packet counter (Xsens
        Awinda) or by the synchronised time stamps (Movella DOT, whose packet counters
        restart per file) — and a sample missing from one file is a NaN gap there.
        ``time_s`` starts at 0 at the first aligned sample; ``source["files"]`` lists
        one file per sensor and ``source["alignment"]`` says how they were aligned.

    Raises
    ------
    InputError
        Unknown or mixed formats, files that do not overlap, and every malformed-input
        case of the format readers (naming file and line).
    """
    p = Path(path)
    if format is not None and format not in FORMATS:
        raise InputError(f"format = {format!r}: expected one of {list(FORMATS)}")
    if p.is_dir() and live_recording.is_live_recording(p):
        return live_recording.read_live_recording_trial(p)  # a folder written by ergocap.live.recorder (any suit format)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.is_file() and _suffix(f) in _CANDIDATES)
        detected = {f: detect_format(f) for f in files}
        found = {f: k for f, k in detected.items() if k in FORMATS and (format is None or k == format)}
        if format is not None and not found:
            found = {f: format for f in files}  # taken at the caller's word: the reader says what is wrong
        if not found:
            raise InputError(
                f"{p}: no recording files found; expected per-sensor Movella DOT .csv or Xsens MT .txt files "
                f"(saw {[f.name for f in p.iterdir()]})"
            )
        kinds = set(found.values())
        if len(kinds) > 1:
            raise InputError(f"{p}: mixed formats {sorted({(k, f.name) for f, k in found.items()})}; expected one format per folder")
        kind = kinds.pop()
        if not FORMATS[kind]:
            if len(found) > 1:
                raise InputError(f"{p}: several {kind} files {[f.name for f in found]}; expected one take per folder")
            return _SINGLE[kind](next(iter(found)))
        reader, ecs, extra = _PER_SENSOR[kind]
        ignored = [f.name for f in p.iterdir() if f.is_file() and f not in found]
        rec = _prefix(list(found), kind, until_s) if until_s is not None else None
        if rec is None:
            rec = align([reader(f) for f in found], kind, ecs=ecs, source=dict(extra))
        rec.source["ignored_files"] = ignored
        return rec
    if not p.is_file():
        raise InputError(f"{p}: no such file or folder")
    kind = format or detect_format(p)
    if kind == "c3d":
        raise InputError(f"{p}: a C3D marker file, not an IMU recording; use ergocap.io.read_c3d")
    if kind not in FORMATS:
        raise InputError(f"{p}: unknown recording format; expected one of {list(FORMATS)} (see ergocap.io.trial)")
    if kind in _PER_SENSOR:
        reader, ecs, extra = _PER_SENSOR[kind]
        rec = _prefix([p], kind, until_s) if until_s is not None else None
        return rec if rec is not None else align([reader(p)], kind, ecs=ecs, source=dict(extra))
    return _SINGLE[kind](p)


def _prefix(files: list[Path], kind: str, until_s: float) -> Recording | None:
    """The take read up to ``until_s`` (:func:`read_trial`), or None when only a whole read is sure to give its samples.

    Sure when every file states its rate and they share one packet counter: a sample's
    place on the take's grid is then its counter, the grid starts at the latest first
    counter whatever follows, and each file's first rows hold every counter up to its
    last one read. Files whose first counters lie half a counter range apart (a wrap
    between them, undone from the whole take's counters) and a cut that leaves the
    window incomplete, or makes the reading fail, are read whole — so every error is
    the whole take's.
    """
    if kind != "xsens_mt" or not math.isfinite(until_s):
        return None
    _, ecs, extra = _PER_SENSOR[kind]
    try:
        streams = [xsens_mt.read_stream(f, until_s=until_s) for f in files]
        if all(s.rate_hz is None for s in streams):
            return align(streams, kind, ecs=ecs, source=dict(extra))  # no rate, no cut: the whole take
        if any(s.rate_hz is None or s.counter is None for s in streams):
            return None
        firsts = [int(s.counter[0]) for s in streams]
        if max(firsts) - min(firsts) > 1 << 15:
            return None
        rec = align(streams, kind, ecs=ecs, source=dict(extra))
    except InputError:
        return None
    if rec.source.get("alignment") != "packet_counter" or not rec.time_s[-1] > until_s + 1e-9:
        return None
    rec.source["read_until_s"] = float(until_s)
    return rec
