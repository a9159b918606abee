"""Parquet shift archives: a live recording's parts, partitioned by worker, UTC date and hour.

The live recorder (:class:`ergocap.live.recorder.Recorder` with ``archive="parquet"``)
still writes every record to the append-only ``part-NNNNNN.ecr`` files first — the
crash-safe journal of :mod:`ergocap.io.live_recording` — and converts each part once it
is closed (rotation, end of session, or the next start after a crash) into::

    archive/worker=<id>/date=<YYYY-MM-DD>/hour=<HH>/part-NNNNNN.parquet   packets, one row each
    archive/events/part-NNNNNN.parquet                                   warnings, calibrations, events

(Hive-style folders, worker ids URI-encoded, so pyarrow, DuckDB or Spark read the
archive with a partition filter.) The ``.ecr`` part is deleted only after every
Parquet file of it is written, fsynced and renamed into place, so at any instant a part
is whole in one of the two forms: **a part index that still has its ``.ecr`` file is
read from the ``.ecr`` file** and its Parquet files, if any, are ignored (a conversion
that was cut short). A SIGKILL therefore loses what it loses without the archive — the
last flush interval — and nothing else.

Date and hour are those of the packet's *arrival* on the UTC wall clock: the recorder
stamps each part with a clock record (``E`` event ``clock``: monotonic ``t`` and Unix
``wall``), and a packet's wall time is its monotonic arrival time plus that offset.

Packet rows: ``part`` (int32), ``seq`` (record index in the part, int64),
``arrival_time_s``, ``wall_time_s``, ``sample_time_s`` (float64), ``counter`` (int64,
null for none), ``segment_level`` (bool), ``sensors`` (list of str), ``quat``, ``acc``,
``gyr``, ``mag`` (list of float64, row-major S×4 / S×3; null when absent), ``raw``
(binary, null when absent). Values are those decoded from the ``.ecr`` part, in
float64: a packet read back from the archive equals the packet read from the journal.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
from pathlib import Path
from typing import Any, Iterable, Sequence
from urllib.parse import quote, unquote

import numpy as np

from .packets import SensorPacket
from .recording import InputError

__all__ = ["ARCHIVE_DIR", "EVENTS_DIR", "part_index", "partition_of", "write_archive_part", "archived_parts",
           "read_archive_packets", "read_archive_events", "archive_workers", "archive_partitions",
           "convert_journal_part", "read_archive_trial"]

ARCHIVE_DIR = "archive"
EVENTS_DIR = "events"
_PART = re.compile(r"^part-(\d+)\.(ecr|parquet)$")


def part_index(name: str) -> int | None:
    """Index of a part file name (``part-000012.ecr`` or ``.parquet``), None for any other name."""
    m = _PART.match(name)
    return int(m.group(1)) if m else None


def partition_of(wall_time_s: float) -> tuple[str, int]:
    """UTC date (``YYYY-MM-DD``) and hour of a Unix time."""
    d = _dt.datetime.fromtimestamp(float(wall_time_s), tz=_dt.timezone.utc)
    return d.date().isoformat(), d.hour


def _schema():
    import pyarrow as pa

    f64 = pa.list_(pa.float64())
    return pa.schema([("part", pa.int32()), ("seq", pa.int64()), ("arrival_time_s", pa.float64()),
                      ("wall_time_s", pa.float64()), ("sample_time_s", pa.float64()), ("counter", pa.int64()),
                      ("segment_level", pa.bool_()), ("sensors", pa.list_(pa.string())), ("quat", f64), ("acc", f64),
                      ("gyr", f64), ("mag", f64), ("raw", pa.binary())])


def _events_schema():
    import pyarrow as pa

    return pa.schema([("part", pa.int32()), ("seq", pa.int64()), ("kind", pa.string()), ("data", pa.string())])


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


def _write_atomic(table: Any, path: Path) -> None:
    """Write a table next to its final name, fsync it, rename it into place."""
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp, compression="zstd")
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _list_column(arrays: Sequence[np.ndarray | None]) -> Any:
    """A list<float64> column from per-row arrays (None: a null row), built from one buffer."""
    import pyarrow as pa

    flat = [None if a is None else np.asarray(a, dtype=np.float64).ravel() for a in arrays]
    sizes = np.array([0 if a is None else a.size for a in flat], dtype=np.int64)
    offsets = np.zeros(len(flat) + 1, dtype=np.int32)
    np.cumsum(sizes, out=offsets[1:])
    present = [a for a in flat if a is not None]
    v = np.ascontiguousarray(np.concatenate(present) if present else np.zeros(0))
    # Arrays from raw buffers: pa.array(ndarray) would import pandas (seconds, once per process).
    values = pa.Array.from_buffers(pa.float64(), v.size, [None, pa.py_buffer(v)])
    offs = pa.Array.from_buffers(pa.int32(), offsets.size, [None, pa.py_buffer(offsets)])
    mask = pa.array([a is None for a in flat], type=pa.bool_())
    return pa.ListArray.from_arrays(offs, values, mask=mask)


def write_archive_part(folder: str | Path, index: int, packets: Sequence[SensorPacket],
                       events: Iterable[tuple[str, dict[str, Any]]], wall_offset_s: float) -> list[Path]:
    """Write one part's packets and events as Parquet partitions (atomically, file by file).

    Parameters
    ----------
    folder : str or Path
        The recording folder (the archive goes in its ``archive/`` sub-folder).
    index : int
        The part's index (its ``.ecr`` name).
    packets : sequence of SensorPacket
        In recorded order.
    events : iterable of (kind, data)
        ``W``, ``C``, ``E`` records of the part, in order.
    wall_offset_s : float
        Unix time minus monotonic time: ``wall = arrival_time_s + wall_offset_s``.

    Returns
    -------
    list of Path
        The files written (one per worker-date-hour, and the events file if any).
    """
    import pyarrow as pa

    root = Path(folder) / ARCHIVE_DIR
    groups: dict[tuple[str, str, int], list[int]] = {}
    walls = [p.arrival_time_s + wall_offset_s for p in packets]
    for i, (p, w) in enumerate(zip(packets, walls)):
        date, hour = partition_of(w)
        groups.setdefault((str(p.worker), date, hour), []).append(i)
    written = []
    name = f"part-{index:06d}.parquet"
    schema = _schema()
    for (worker, date, hour), idx in sorted(groups.items()):
        ps = [packets[i] for i in idx]
        cols = {
            "part": [index] * len(ps), "seq": idx, "arrival_time_s": [p.arrival_time_s for p in ps],
            "wall_time_s": [walls[i] for i in idx], "sample_time_s": [p.sample_time_s for p in ps],
            "counter": [p.counter for p in ps], "segment_level": [bool(p.segment_level) for p in ps],
            "sensors": [list(p.sensors) for p in ps], "quat": _list_column([p.quat for p in ps]),
            "acc": _list_column([p.acc for p in ps]), "gyr": _list_column([p.gyr for p in ps]),
            "mag": _list_column([p.mag for p in ps]), "raw": [p.raw for p in ps],
        }
        path = root / f"worker={quote(worker, safe='')}" / f"date={date}" / f"hour={hour:02d}" / name
        _write_atomic(pa.table(cols, schema=schema), path)
        written.append(path)
    ev = list(events)
    if ev:
        cols = {"part": [index] * len(ev), "seq": list(range(len(ev))), "kind": [k for k, _ in ev],
                "data": [json.dumps(d, default=str, allow_nan=True) for _, d in ev]}
        path = root / EVENTS_DIR / name
        _write_atomic(pa.table(cols, schema=_events_schema()), path)
        written.append(path)
    return written


def _partition_files(folder: Path) -> list[tuple[str, str, int, int, Path]]:
    """(worker, date, hour, part index, file) of every packet file of the archive."""
    root = folder / ARCHIVE_DIR
    out = []
    if not root.is_dir():
        return out
    for wdir in root.glob("worker=*"):
        worker = unquote(wdir.name[len("worker="):])
        for ddir in wdir.glob("date=*"):
            for hdir in ddir.glob("hour=*"):
                try:
                    hour = int(hdir.name[len("hour="):])
                except ValueError:
                    continue
                for f in hdir.glob("part-*.parquet"):
                    k = part_index(f.name)
                    if k is not None:
                        out.append((worker, ddir.name[len("date="):], hour, k, f))
    return out


def _shadowed(folder: Path) -> set[int]:
    """Part indices whose ``.ecr`` file is still there: their Parquet files do not count."""
    return {k for f in folder.glob("part-*.ecr") if (k := part_index(f.name)) is not None}


def archived_parts(folder: str | Path) -> set[int]:
    """Indices of the parts held (only) in the Parquet archive."""
    p = Path(folder)
    shadow = _shadowed(p)
    ks = {k for *_, k, _ in _partition_files(p)}
    ev = p / ARCHIVE_DIR / EVENTS_DIR
    if ev.is_dir():
        ks |= {k for f in ev.glob("part-*.parquet") if (k := part_index(f.name)) is not None}
    return ks - shadow


def archive_partitions(folder: str | Path) -> list[dict[str, Any]]:
    """Every worker-date-hour partition of the archive with its files (parts shadowed by an ``.ecr`` file left out)."""
    p = Path(folder)
    shadow = _shadowed(p)
    parts: dict[tuple[str, str, int], list[Path]] = {}
    for worker, date, hour, k, f in _partition_files(p):
        if k not in shadow:
            parts.setdefault((worker, date, hour), []).append(f)
    return [{"worker": w, "date": d, "hour": h, "files": sorted(fs)} for (w, d, h), fs in sorted(parts.items())]


def _selected(worker: str | None, date: str | None, hours: Sequence[int] | None, w: str, d: str, h: int) -> bool:
    return (worker is None or w == worker) and (date is None or d == date) and (hours is None or h in hours)


def archive_workers(folder: str | Path, date: str | None = None, hours: Sequence[int] | None = None) -> list[str]:
    """Worker ids with packets in the archive (Parquet partitions and ``.ecr`` parts not yet converted).

    Raises
    ------
    InputError
        If the folder is not a live recording.
    """
    from .live_recording import is_live_recording

    p = Path(folder)
    if not is_live_recording(p):
        raise InputError(f"{p}: not a live recording folder (manifest.json, part-*.ecr, archive/)")
    found = {x["worker"] for x in archive_partitions(p) if _selected(None, date, hours, x["worker"], x["date"], x["hour"])}
    for _, _, pk in _journal_packets(p, None, date, hours):
        found.add(pk.worker)
    return sorted(found)


def _journal_packets(folder: Path, worker: str | None, date: str | None,
                     hours: Sequence[int] | None) -> list[tuple[int, int, SensorPacket]]:
    """``(part, seq, packet)`` of the ``.ecr`` parts not yet converted, filtered by worker and UTC date/hour."""
    from .live_recording import read_journal_part, wall_offset

    out: list[tuple[int, int, SensorPacket]] = []
    manifest = _manifest(folder)
    for f in sorted(folder.glob("part-*.ecr")):
        k = part_index(f.name)
        pk, ev, _ = read_journal_part(f)
        off = wall_offset(ev, manifest)
        for i, x in enumerate(pk):
            if worker is not None and x.worker != worker:
                continue
            if date is not None or hours is not None:
                d, h = partition_of(x.arrival_time_s + off)
                if not _selected(None, date, hours, x.worker, d, h):
                    continue
            out.append((-1 if k is None else k, i, x))
    return out


def read_archive_trial(folder: str | Path, worker: str, date: str | None = None, hours: Sequence[int] | None = None,
                       packets: Sequence[tuple[int, int, SensorPacket]] | None = None,
                       rate_hz: float | None = None) -> Any:
    """One worker's take from an archive (Parquet partitions and journal parts), optionally one date or some hours.

    Parameters
    ----------
    folder : str or Path
    worker : str
    date, hours : optional
        UTC date ``YYYY-MM-DD`` and hours to keep.
    packets : sequence of (part, seq, packet), optional
        The worker's Parquet packets already read (partition tasks); default read here.
    rate_hz : float, optional

    Returns
    -------
    Recording
        Assembled as :func:`~ergocap.io.live_recording.read_live_recording_trial` does
        (the same function); ``source`` adds the ``date`` and ``hours`` kept.

    Raises
    ------
    InputError
        No packets of that worker (in that date/hours).
    """
    from .live_recording import RecordedEvent, recording_from_packets

    p = Path(folder)
    arch = list(packets) if packets is not None else read_archive_packets(p, worker, date, hours)
    rows = sorted(arch + _journal_packets(p, worker, date, hours), key=lambda x: (x[0], x[1]))
    if not rows:
        raise InputError(f"{p}: no packets of worker {worker!r}" + (" in the date/hours given" if date or hours else ""))
    events = [RecordedEvent(kind, d, f"part-{k:06d}.parquet") for k, _, kind, d in read_archive_events(p)]
    workers = sorted({x["worker"] for x in archive_partitions(p)} | {worker})
    rec = recording_from_packets([x for _, _, x in rows], p, worker, workers, _manifest(p), events, {}, rate_hz)
    rec.source.update(date=date, hours=list(hours) if hours is not None else None)
    return rec


def _manifest(folder: Path) -> dict[str, Any]:
    try:
        return json.loads((folder / "manifest.json").read_text())
    except (OSError, ValueError):
        return {}


def _rows_to_packets(table: Any, worker: str) -> list[tuple[int, int, SensorPacket]]:
    cols = {k: table.column(k).combine_chunks() for k in ("quat", "acc", "gyr", "mag")}
    flat = {k: (np.asarray(c.values.to_numpy(zero_copy_only=False), dtype=np.float64),
                np.asarray(c.offsets.to_numpy(), dtype=np.int64), c.is_null().to_numpy(zero_copy_only=False))
            for k, c in cols.items()}
    sensors = table.column("sensors").to_pylist()
    d = {k: table.column(k).to_pylist() for k in ("part", "seq", "arrival_time_s", "sample_time_s", "counter",
                                                   "segment_level", "raw")}
    out = []
    for i in range(table.num_rows):
        names = tuple(sensors[i])

        def arr(key: str, width: int) -> np.ndarray | None:
            values, off, null = flat[key]
            return None if null[i] else values[off[i]:off[i + 1]].reshape(len(names), width)

        pkt = SensorPacket(worker=worker, sample_time_s=d["sample_time_s"][i], arrival_time_s=d["arrival_time_s"][i],
                           sensors=names, quat=arr("quat", 4), counter=d["counter"][i], acc=arr("acc", 3),
                           gyr=arr("gyr", 3), segment_level=bool(d["segment_level"][i]), raw=d["raw"][i],
                           mag=arr("mag", 3))
        out.append((d["part"][i], d["seq"][i], pkt))
    return out


def read_archive_packets(folder: str | Path, worker: str | None = None, date: str | None = None,
                         hours: Sequence[int] | None = None, parts: Iterable[int] | None = None,
                         files: Sequence[Path] | None = None) -> list[tuple[int, int, SensorPacket]]:
    """Packets of the Parquet archive as ``(part, seq, packet)``, in recorded order.

    Parameters
    ----------
    folder : str or Path
    worker, date, hours : optional
        Partition filters (worker id, UTC ``YYYY-MM-DD``, UTC hours).
    parts : iterable of int, optional
        Only these part indices.
    files : sequence of Path, optional
        Read exactly these partition files (one partition task's share), filters aside.

    Returns
    -------
    list of (int, int, SensorPacket)
        Parts whose ``.ecr`` file is still there are left out (the journal holds them).
    """
    import pyarrow.parquet as pq

    p = Path(folder)
    shadow = _shadowed(p)
    keep = None if parts is None else set(parts)
    chosen = set(files) if files is not None else None
    out: list[tuple[int, int, SensorPacket]] = []
    for w, d, h, k, f in _partition_files(p):
        if k in shadow or (keep is not None and k not in keep):
            continue
        if chosen is not None:
            if f not in chosen:
                continue
        elif not _selected(worker, date, hours, w, d, h):
            continue
        out.extend(_rows_to_packets(pq.read_table(f), w))
    out.sort(key=lambda x: (x[0], x[1]))
    return out


def read_archive_events(folder: str | Path, parts: Iterable[int] | None = None) -> list[tuple[int, int, str, dict[str, Any]]]:
    """Events of the Parquet archive as ``(part, seq, kind, data)``, in recorded order."""
    import pyarrow.parquet as pq

    p = Path(folder)
    ev = p / ARCHIVE_DIR / EVENTS_DIR
    if not ev.is_dir():
        return []
    shadow = _shadowed(p)
    keep = None if parts is None else set(parts)
    out = []
    for f in sorted(ev.glob("part-*.parquet")):
        k = part_index(f.name)
        if k is None or k in shadow or (keep is not None and k not in keep):
            continue
        d = pq.read_table(f).to_pydict()
        out.extend((d["part"][i], d["seq"][i], d["kind"][i], json.loads(d["data"][i])) for i in range(len(d["part"])))
    out.sort(key=lambda x: (x[0], x[1]))
    return out


def convert_journal_part(folder: str | Path, part: str | Path) -> list[Path]:
    """Convert one closed ``.ecr`` part to the Parquet archive, then delete it.

    The ``.ecr`` file goes only once every Parquet file of the part is durable (see the
    module docstring), so a crash at any point leaves the part readable in one form.
    Bytes the journal reader skipped (a torn tail) are noted as an ``E`` event
    ``journal_skipped_bytes``.

    Returns
    -------
    list of Path
        The Parquet files written.
    """
    from .live_recording import read_journal_part, wall_offset

    p, f = Path(folder), Path(part)
    k = part_index(f.name)
    if k is None:
        raise InputError(f"{f}: not a part file name (part-NNNNNN.ecr)")
    # Files of this part from a conversion cut short: shadowed by the .ecr part until now, and
    # perhaps in other partitions than this run writes; they go first.
    stale = [x for *_, kk, x in _partition_files(p) if kk == k] + list((p / ARCHIVE_DIR / EVENTS_DIR).glob(f"part-{k:06d}.parquet"))
    for x in stale:
        x.unlink()
    packets, events, skipped = read_journal_part(f)
    ev = [(e.kind, e.data) for e in events]
    if skipped:
        ev.append(("E", {"event": "journal_skipped_bytes", "bytes": dict(skipped)}))
    written = write_archive_part(p, k, packets, ev, wall_offset(events, _manifest(p)))
    os.unlink(f)
    _fsync_dir(p)
    return written
