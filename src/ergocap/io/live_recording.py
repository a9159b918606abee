"""Live recordings: the append-only files written by :class:`ergocap.live.recorder.Recorder`.

A recording is a folder::

    manifest.json            format name, version, start times (written once, atomically)
    part-000000.ecr          records, append-only; a new part every N minutes
    part-000001.ecr
    ...

Each part starts with the 8-byte magic ``ECREC001`` followed by records::

    b"\\xe7\\xc4"  u32 length  u32 crc32(payload)  payload            (little-endian)

The two sync bytes and the CRC let a reader skip a torn or corrupt record (the tail a
SIGKILL leaves, a disk error) and resynchronise on the next one, so a damaged file
loses only the damaged records. Payload kinds (first byte):

``S`` stream schema (JSON): ``{"id", "worker", "sensors", "segment_level"}``; written in
    every part before its first packet, so each part is readable alone.
``P`` packet: ``<B I d d q H B`` = kind, stream id, arrival time (s, monotonic), sample
    time (s), counter (``INT64_MIN`` for none), number of rows S, flags (1 acc, 2 gyr,
    4 raw bytes, 8 float64 — else float32, used when the values are exactly float32 as
    on every wire format, 16 mag); then quat S×4, acc S×3, gyr S×3, mag S×3, ``u32 n`` +
    raw bytes. Files without flag 16 (written before it existed) read as before.
``W`` warning, ``C`` calibration event, ``E`` other event: JSON objects with ``t``
    (monotonic seconds) and ``wall`` (Unix time) added by the recorder.

:func:`read_live_recording` returns every packet and event; :func:`read_live_recording_trial`
turns one worker's packets into a :class:`Recording` so the batch CLI opens recordings
(``read_trial`` recognises the folder by its manifest). A recording made with
``archive="parquet"`` has its closed parts converted to a Parquet archive
(:mod:`ergocap.io.live_archive`); both readers read the journal parts and the archived
ones alike, in part order.
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .counters import CounterEpochs
from .files import parse_json_text, read_json_file
from .packets import SensorPacket
from .recording import RATE_RANGE_HZ, UNIT_NORM_TOLERANCE, InputError, Recording, check_rate

__all__ = [
    "FORMAT_NAME", "MAGIC", "SYNC", "MANIFEST", "LiveRecordingData", "RecordedEvent",
    "encode_packet", "encode_json", "frame_record", "iter_part", "read_live_recording",
    "read_live_recording_trial", "is_live_recording", "part_name", "read_journal_part", "wall_offset",
    "recording_from_packets",
]

FORMAT_NAME = "ergocap-live-recording"
VERSION = 1
MAGIC = b"ECREC001"
SYNC = b"\xe7\xc4"
MANIFEST = "manifest.json"
_FRAME = struct.Struct("<2sII")
_PKT = struct.Struct("<BIddqHB")
_NO_COUNTER = -(2**63)
#: A record longer than this is taken as corruption of the length field, not data.
MAX_RECORD_BYTES = 16 * 1024 * 1024
F_ACC, F_GYR, F_RAW, F_F64, F_MAG = 1, 2, 4, 8, 16


def part_name(index: int) -> str:
    """File name of part ``index``."""
    return f"part-{index:06d}.ecr"


def frame_record(payload: bytes) -> bytes:
    """Sync bytes, length and CRC in front of a payload."""
    return _FRAME.pack(SYNC, len(payload), zlib.crc32(payload)) + payload


def _exact_f32(*arrays: np.ndarray | None) -> bool:
    with np.errstate(over="ignore"):  # 1e300 does not fit float32: stored as float64, as received
        for a in arrays:
            if a is not None and not np.array_equal(a.astype(np.float32).astype(np.float64), a, equal_nan=True):
                return False
    return True


def encode_packet(stream_id: int, arrival_s: float, sample_time_s: float, counter: int | None,
                  quat: np.ndarray, acc: np.ndarray | None, gyr: np.ndarray | None, raw: bytes | None,
                  mag: np.ndarray | None = None) -> bytes:
    """Payload of a ``P`` record (see the module docstring).

    Parameters
    ----------
    stream_id : int
        Id of a schema record written before.
    arrival_s, sample_time_s : float
    counter : int or None
    quat : numpy.ndarray, shape (S, 4)
    acc, gyr : numpy.ndarray, shape (S, 3), optional
        Written only when their row count is S (anything else is not a sample).
    raw : bytes, optional
    mag : numpy.ndarray, shape (S, 3), optional
        Like ``acc``.

    Returns
    -------
    bytes
    """
    q = np.asarray(quat, dtype=np.float64).reshape(-1, 4)
    s = q.shape[0]
    a = None if acc is None else np.asarray(acc, dtype=np.float64)
    g = None if gyr is None else np.asarray(gyr, dtype=np.float64)
    a = a if a is not None and a.shape == (s, 3) else None
    g = g if g is not None and g.shape == (s, 3) else None
    m = None if mag is None else np.asarray(mag, dtype=np.float64)
    m = m if m is not None and m.shape == (s, 3) else None
    flags = (F_ACC if a is not None else 0) | (F_GYR if g is not None else 0) | (F_RAW if raw is not None else 0)
    flags |= F_MAG if m is not None else 0
    dt = np.float32 if _exact_f32(q, a, g, m) else np.float64
    if dt is np.float64:
        flags |= F_F64
    c = _NO_COUNTER if counter is None else int(counter)
    if not (-(2**63) < c < 2**63):
        c = _NO_COUNTER
    parts = [_PKT.pack(ord("P"), stream_id, float(arrival_s), float(sample_time_s), c, s, flags), q.astype("<" + np.dtype(dt).str[1:]).tobytes()]
    for x in (a, g, m):
        if x is not None:
            parts.append(x.astype("<" + np.dtype(dt).str[1:]).tobytes())
    if raw is not None:
        parts.append(struct.pack("<I", len(raw)))
        parts.append(bytes(raw))
    return b"".join(parts)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, (bytes, bytearray)):
        return o.hex()
    if isinstance(o, (set, frozenset, tuple)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    if hasattr(o, "__dict__"):
        return {k: v for k, v in vars(o).items() if not k.startswith("_")}
    return repr(o)


def encode_json(kind: str, obj: dict[str, Any]) -> bytes:
    """Payload of a JSON record of kind ``S``, ``W``, ``C`` or ``E``; never fails on odd values."""
    return kind.encode()[:1] + json.dumps(obj, default=_json_default, allow_nan=True).encode()


@dataclass
class RecordedEvent:
    """A warning (``W``), calibration event (``C``) or other event (``E``) of a recording."""

    kind: str
    data: dict[str, Any]
    part: str


@dataclass
class LiveRecordingData:
    """Everything read back from a live recording folder.

    Attributes
    ----------
    path : Path
    manifest : dict
    packets : list of SensorPacket
        In recorded (arrival) order.
    events : list of RecordedEvent
    parts : list of str
    skipped_bytes : dict of str to int
        Per part, bytes that were not a valid record (a torn tail after a crash).
    """

    path: Path
    manifest: dict[str, Any]
    packets: list = field(default_factory=list)
    events: list[RecordedEvent] = field(default_factory=list)
    parts: list[str] = field(default_factory=list)
    skipped_bytes: dict[str, int] = field(default_factory=dict)

    @property
    def workers(self) -> list[str]:
        """Worker ids in order of first appearance."""
        return list(dict.fromkeys(p.worker for p in self.packets))

    @property
    def warnings(self) -> list[dict[str, Any]]:
        return [e.data for e in self.events if e.kind == "W"]

    @property
    def calibrations(self) -> list[dict[str, Any]]:
        return [e.data for e in self.events if e.kind == "C"]


def _manifest(path: Path) -> dict[str, Any]:
    """The manifest document (an object), through the JSON limits of :mod:`ergocap.io.files`."""
    doc = read_json_file(path, "live recording manifest")
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a JSON object (the live recording manifest), got {type(doc).__name__}")
    return doc


def is_live_recording(path: str | Path) -> bool:
    """True if ``path`` is a folder with a live-recording manifest (or, after a crash, parts)."""
    p = Path(path)
    if not p.is_dir():
        return False
    m = p / MANIFEST
    if m.is_file():
        try:
            return _manifest(m).get("format") == FORMAT_NAME
        except InputError:
            return False
    return any(p.glob("part-*.ecr")) or (p / "archive").is_dir()


def iter_part(path: Path, skipped: dict[str, int] | None = None) -> Iterator[bytes]:
    """Payloads of the valid records of one part, skipping damaged bytes.

    Parameters
    ----------
    path : Path
    skipped : dict, optional
        Receives ``{part name: bytes skipped}``.
    """
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}") from None
    bad = 0
    if not data.startswith(MAGIC):
        # A part created but killed before its magic reached the disk, or not ours at all:
        # look for records anyway rather than discard what may be there.
        pos = 0
    else:
        pos = len(MAGIC)
    n = len(data)
    while pos < n:
        if data[pos:pos + 2] == SYNC and pos + _FRAME.size <= n:
            _, length, crc = _FRAME.unpack_from(data, pos)
            end = pos + _FRAME.size + length
            if 0 < length <= MAX_RECORD_BYTES and end <= n:
                payload = data[pos + _FRAME.size:end]
                if zlib.crc32(payload) == crc:
                    yield payload
                    pos = end
                    continue
        nxt = data.find(SYNC, pos + 1)
        nxt = n if nxt < 0 else nxt
        bad += nxt - pos
        pos = nxt
    if skipped is not None and bad:
        skipped[path.name] = skipped.get(path.name, 0) + bad


#: Limits of a schema record (a worker name is a dictionary key; a suit has tens of sensors).
_MAX_NAME = 256
_MAX_SENSORS = 4096


def _schema(payload: bytes, where: str) -> dict[str, Any]:
    sch = parse_json_text(payload[1:], where)
    if not isinstance(sch, dict):
        raise InputError(f"{where}: schema record is not an object")
    sid, worker, sensors = sch.get("id"), sch.get("worker"), sch.get("sensors")
    if isinstance(sid, bool) or not isinstance(sid, int) or not 0 <= sid < 2**32:
        raise InputError(f"{where}: schema record: id {sid!r} is not a stream number")
    if not isinstance(worker, str) or not 0 < len(worker) <= _MAX_NAME:
        raise InputError(f"{where}: schema record {sid}: worker {str(worker)[:40]!r} is not a worker name")
    if not isinstance(sensors, list) or len(sensors) > _MAX_SENSORS or \
            not all(isinstance(x, str) and len(x) <= _MAX_NAME for x in sensors):
        raise InputError(f"{where}: schema record {sid}: sensors must be a list of names")
    if not isinstance(sch.get("segment_level", False), bool):
        raise InputError(f"{where}: schema record {sid}: segment_level must be true or false")
    return sch


def _decode_packet(payload: bytes, schemas: dict[int, dict[str, Any]], where: str):
    _, sid, arr, st, c, s, flags = _PKT.unpack_from(payload, 0)
    sch = schemas.get(sid)
    if sch is None:
        raise InputError(f"{where}: packet of stream {sid} before its schema record")
    dt = np.dtype("<f8") if flags & F_F64 else np.dtype("<f4")
    pos = _PKT.size

    def take(rows: int, cols: int) -> np.ndarray:
        nonlocal pos
        nb = rows * cols * dt.itemsize
        if pos + nb > len(payload):
            raise InputError(f"{where}: packet record shorter than its {rows}x{cols} array")
        a = np.frombuffer(payload, dtype=dt, count=rows * cols, offset=pos).astype(np.float64).reshape(rows, cols)
        pos += nb
        return a

    q = take(s, 4)
    a = take(s, 3) if flags & F_ACC else None
    g = take(s, 3) if flags & F_GYR else None
    m = take(s, 3) if flags & F_MAG else None
    raw = None
    if flags & F_RAW:
        (nr,) = struct.unpack_from("<I", payload, pos)
        raw = payload[pos + 4:pos + 4 + nr]
    sensors = tuple(sch["sensors"])
    if len(sensors) != s:  # the packet had more or fewer rows than names: keep every row
        sensors = tuple(sensors[:s]) + tuple(f"row{i}" for i in range(len(sensors), s))
    return SensorPacket(
        worker=sch["worker"], sample_time_s=st, arrival_time_s=arr, sensors=sensors, quat=q,
        counter=None if c == _NO_COUNTER else c, acc=a, gyr=g,
        segment_level=bool(sch.get("segment_level", False)), raw=raw, mag=m,
    )


#: What one unusable record may raise (it is skipped and its bytes counted).
_RECORD_ERRORS = (InputError, ValueError, KeyError, TypeError, struct.error, OverflowError, MemoryError)


def read_live_recording(path: str | Path) -> LiveRecordingData:
    """Read every record of a live recording folder.

    Parameters
    ----------
    path : str or Path
        The folder given to the recorder.

    Returns
    -------
    LiveRecordingData
        A record whose CRC is right but whose content is unusable (a schema that is not
        one, a packet shorter than its arrays) is skipped and its bytes counted in
        ``skipped_bytes``, like a torn one.

    Raises
    ------
    InputError
        If the folder is not a live recording, or its manifest is unreadable.
    """
    p = Path(path)
    if not p.is_dir():
        raise InputError(f"{p}: not a folder; expected a live recording folder (manifest.json, part-*.ecr)")
    manifest: dict[str, Any] = {}
    if (p / MANIFEST).is_file():
        manifest = _manifest(p / MANIFEST)
        if manifest.get("format") != FORMAT_NAME:
            raise InputError(f"{p / MANIFEST}: format {str(manifest.get('format'))[:60]!r}, expected {FORMAT_NAME!r}")
    from .live_archive import archived_parts, part_index, read_archive_events, read_archive_packets

    parts = sorted(p.glob("part-*.ecr"))
    archived = sorted(archived_parts(p))  # parts converted to the Parquet archive (ergocap.io.live_archive)
    if not manifest and not parts and not archived:
        raise InputError(f"{p}: no manifest.json and no part-*.ecr files; not a live recording")
    out = LiveRecordingData(path=p, manifest=manifest, parts=[f.name for f in parts])
    # Every part in index order, from its journal file if it still has one, else from the archive.
    order = [(part_index(f.name) if part_index(f.name) is not None else -1, f) for f in parts]
    order += [(k, None) for k in archived]
    pk_arch: dict[int, list[SensorPacket]] = {}
    for part, _, x in read_archive_packets(p) if archived else []:
        pk_arch.setdefault(part, []).append(x)
    ev_arch: dict[int, list[RecordedEvent]] = {}
    for part, _, kind, d in read_archive_events(p) if archived else []:
        ev_arch.setdefault(part, []).append(RecordedEvent(kind, d, f"part-{part:06d}.parquet"))
    for k, f in sorted(order, key=lambda x: x[0]):
        if f is None:
            out.packets.extend(pk_arch.get(k, []))
            out.events.extend(ev_arch.get(k, []))
            out.parts.append(f"part-{k:06d}.parquet")
            continue
        pk, ev, skipped = read_journal_part(f)
        out.packets.extend(pk)
        out.events.extend(ev)
        for name, n in skipped.items():
            out.skipped_bytes[name] = out.skipped_bytes.get(name, 0) + n
    return out


def read_journal_part(f: Path) -> tuple[list[SensorPacket], list[RecordedEvent], dict[str, int]]:
    """The packets, events and skipped bytes of one ``.ecr`` part (readable alone: it declares its streams)."""
    packets: list[SensorPacket] = []
    events: list[RecordedEvent] = []
    skipped: dict[str, int] = {}
    schemas: dict[int, dict[str, Any]] = {}  # per part: every part declares its streams
    where = f"{f}"
    for payload in iter_part(f, skipped):
        kind = chr(payload[0])
        try:
            if kind == "P":
                packets.append(_decode_packet(payload, schemas, where))
            elif kind == "S":
                sch = _schema(payload, where)
                schemas[sch["id"]] = sch
            elif kind in "WCE":
                ev = parse_json_text(payload[1:], where)
                if not isinstance(ev, dict):
                    raise InputError(f"{where}: event record is not an object")
                events.append(RecordedEvent(kind, ev, f.name))
            else:
                skipped[f.name] = skipped.get(f.name, 0) + len(payload)
        except _RECORD_ERRORS:
            # A record with a valid CRC but unusable content (a writer bug, a newer version): skip it.
            skipped[f.name] = skipped.get(f.name, 0) + len(payload)
    return packets, events, skipped


def wall_offset(events: list[RecordedEvent], manifest: dict[str, Any]) -> float:
    """Unix time minus monotonic time for a part: from its first event (the recorder's
    ``clock`` record, or any warning or event: each carries ``t`` and ``wall``), else from
    the manifest's start times, else from this process's clocks."""
    import time

    for e in events:
        t, w = e.data.get("t"), e.data.get("wall")
        if isinstance(t, (int, float)) and isinstance(w, (int, float)):
            return float(w) - float(t)
    t, w = manifest.get("started_monotonic_s"), manifest.get("started_unix_s")
    if isinstance(t, (int, float)) and isinstance(w, (int, float)):
        return float(w) - float(t)
    return time.time() - time.monotonic()


def _rate_guess(pk: list[SensorPacket]) -> float | None:
    """The sender's rate from the first packets' counters and sample times (None if they do not say)."""
    c = np.array([x.counter for x in pk[:400]], dtype=float)
    t = np.array([x.sample_time_s for x in pk[:400]], dtype=float)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        dc, dt = np.diff(c), np.diff(t)
        ok = (dc > 0) & (dc < 100) & np.isfinite(dt) & (dt > 0)
        if ok.sum() < 3:
            return None
        r = float(np.median(dc[ok] / dt[ok]))
    return r if RATE_RANGE_HZ[0] <= r <= RATE_RANGE_HZ[1] else None


def read_live_recording_trial(path: str | Path, worker: str | None = None, rate_hz: float | None = None) -> Recording:
    """One worker's samples of a live recording as a :class:`Recording` (for the batch path).

    Samples are placed by the sender's counter when every packet has one (else by the
    sample time on the nominal rate), through the live engine's own counter rules
    (:class:`~ergocap.io.counters.CounterEpochs`): a wrapped counter continues, a sender
    restart is a new epoch that continues the record, and a lone counter far from the
    stream (a garbage datagram) is dropped (``source["counter_rejected"]``). A counter
    that was never received is a NaN gap row, a duplicate is dropped (the first arrival
    wins), and a quaternion that is NaN or not of unit norm (±
    :data:`~ergocap.io.recording.UNIT_NORM_TOLERANCE`, including one whose norm
    overflows) is a gap — recorded as received, but never a number in the batch results.

    Parameters
    ----------
    path : str or Path
    worker : str, optional
        Needed when the recording holds several workers.
    rate_hz : float, optional
        Nominal rate; estimated from the sample times when omitted.

    Returns
    -------
    Recording
        ``source`` holds ``format="live_recording"``, ``worker``, ``segment_level``,
        per-sample ``arrival_time_s`` and ``sample_time_s`` (NaN in gaps),
        ``duplicates``, ``counter_rejected``, ``epochs`` (sender restarts),
        ``rejected_quaternions`` and the recorded ``events``.

    Raises
    ------
    InputError
        No packets, unknown worker, several workers and none chosen, no usable rate.
    """
    data = read_live_recording(path)
    workers = data.workers
    if not workers:
        raise InputError(f"{path}: the live recording holds no samples")
    if worker is None:
        if len(workers) > 1:
            raise InputError(
                f"{path}: the live recording holds workers {workers}; choose one "
                f"(ergocap export-recording {path} --worker {workers[0]} -o trial.parquet)"
            )
        worker = workers[0]
    if worker not in workers:
        raise InputError(f"{path}: no worker {worker!r}; the recording holds {workers}")
    pk = [x for x in data.packets if x.worker == worker]
    return recording_from_packets(pk, path, worker, workers, data.manifest, data.events, data.skipped_bytes, rate_hz)


def recording_from_packets(pk: list[SensorPacket], path: str | Path, worker: str, workers: list[str],
                           manifest: dict[str, Any], events: list[RecordedEvent], skipped_bytes: dict[str, int],
                           rate_hz: float | None = None) -> Recording:
    """One worker's packets (in recorded order) as a :class:`Recording`: the assembly of
    :func:`read_live_recording_trial`, for any reader of recorded packets (the Parquet
    archive's partition reads too)."""
    if not pk:
        raise InputError(f"{path}: no samples of worker {worker!r}")
    manifest_rate = manifest.get("rate_hz")
    if isinstance(manifest_rate, bool) or not isinstance(manifest_rate, (int, float)) \
            or not RATE_RANGE_HZ[0] <= manifest_rate <= RATE_RANGE_HZ[1]:
        manifest_rate = None
    use_counter = all(x.counter is not None for x in pk)
    dup = rejected_counters = epochs = 0
    if use_counter:
        guess = rate_hz or manifest_rate or _rate_guess(pk)
        ce = CounterEpochs()
        eff: dict[int, int] = {}  # packet index -> effective counter
        seen: dict[int, set[str]] = {}
        for i, x in enumerate(pk):
            names = set(x.sensors)
            placed = ce.place(int(x.counter), float(x.sample_time_s), i,  # type: ignore[arg-type]
                              lambda e: not names <= seen.get(e, set()), guess, float(x.arrival_time_s))
            for why, _ in placed.dropped:
                if why == "duplicate":
                    dup += 1
                else:
                    rejected_counters += 1
            epochs += placed.new_epoch
            for e, j in placed.accept:
                eff[j] = e
                seen.setdefault(e, set()).update(pk[j].sensors)
        for why, _ in ce.drop_held():
            if why == "duplicate":
                dup += 1
            else:
                rejected_counters += 1
        keep = sorted(eff)
        pk = [pk[j] for j in keep]
        keys = np.array([eff[j] for j in keep], dtype=np.int64)
    else:
        finite = [x for x in pk if np.isfinite(x.sample_time_s) and abs(x.sample_time_s) < 1e9]
        rejected_counters = len(pk) - len(finite)  # no counter and no usable time: nowhere to put them
        pk = finite
    if not pk:
        raise InputError(f"{path}: worker {worker!r}: no packet with a usable counter or sample time")
    sensors = list(dict.fromkeys(s for x in pk for s in x.sensors))
    col = {s: j for j, s in enumerate(sensors)}
    st = np.array([x.sample_time_s for x in pk])
    if rate_hz is None:
        if use_counter:
            order = np.argsort(keys, kind="stable")
            with np.errstate(invalid="ignore", over="ignore"):
                dk, dt = np.diff(keys[order]), np.diff(st[order])
                ok = (dk > 0) & np.isfinite(dt) & (dt > 0)
                rate_hz = float(np.median(dk[ok] / dt[ok])) if ok.any() else (manifest_rate or 100.0)
        else:
            dt = np.diff(np.unique(st))
            rate_hz = float(1.0 / np.median(dt)) if dt.size else (manifest_rate or 100.0)
    rate_hz = check_rate(rate_hz, f"{path}: worker {worker!r}")
    if not use_counter:
        keys = np.round(st * rate_hz).astype(np.int64)
    uniq = np.unique(keys)
    k0 = int(uniq[0])
    span = int(uniq[-1]) - k0 + 1
    # Fill missing counters with gap rows unless the keys are so sparse that it is not a stream.
    fill = span <= 4 * uniq.size + 1000
    rows = np.arange(k0, k0 + span) if fill else uniq
    index = {int(k): i for i, k in enumerate(rows)}
    n, s = rows.size, len(sensors)
    quat = np.full((n, s, 4), np.nan)
    has_acc = any(x.acc is not None for x in pk)
    has_gyr = any(x.gyr is not None for x in pk)
    has_mag = any(x.mag is not None for x in pk)
    acc = np.full((n, s, 3), np.nan) if has_acc else None
    gyr = np.full((n, s, 3), np.nan) if has_gyr else None
    mag = np.full((n, s, 3), np.nan) if has_mag else None
    arrival = np.full(n, np.nan)
    sample_t = np.full(n, np.nan)
    seen_rows = np.zeros((n, s), dtype=bool)
    for x, k in zip(pk, keys):
        i = index[int(k)]
        cols = [col[c] for c in x.sensors]
        if seen_rows[i, cols].all():
            dup += 1
            continue
        fresh = [j for j, c in enumerate(cols) if not seen_rows[i, c]]
        cj = [cols[j] for j in fresh]
        quat[i, cj] = x.quat[fresh]
        if x.acc is not None and acc is not None:
            acc[i, cj] = x.acc[fresh]
        if x.gyr is not None and gyr is not None:
            gyr[i, cj] = x.gyr[fresh]
        if x.mag is not None and mag is not None:
            mag[i, cj] = x.mag[fresh]
        seen_rows[i, cj] = True
        if np.isnan(arrival[i]):
            arrival[i], sample_t[i] = x.arrival_time_s, x.sample_time_s
    with np.errstate(over="ignore", invalid="ignore"):
        norm = np.linalg.norm(quat, axis=-1)
    finite_rows = np.all(np.isfinite(quat), axis=-1)
    bad = finite_rows & ~(np.abs(norm - 1.0) <= UNIT_NORM_TOLERANCE)  # an overflowing norm (1e300) too
    rejected = int(bad.sum()) + int((seen_rows & ~finite_rows).sum())
    quat[bad | ~finite_rows] = np.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    for a in (acc, gyr, mag):
        if a is not None:
            a[~np.isfinite(a)] = np.nan  # an infinite reading is a gap too
    time_s = (rows - k0) / rate_hz
    return Recording(
        time_s=time_s, sensor_ids=tuple(sensors), quat=quat, rate_hz=rate_hz, acc=acc, gyr=gyr, mag=mag,
        packet_counter=rows.astype(np.int64) if use_counter else None,
        source={
            "format": "live_recording", "path": str(path), "worker": worker, "workers": workers,
            "segment_level": any(x.segment_level for x in pk), "ecs": manifest.get("ecs"),
            "arrival_time_s": arrival, "sample_time_s": sample_t, "duplicates": dup,
            "counter_rejected": rejected_counters, "epochs": epochs,
            "rejected_quaternions": rejected, "skipped_bytes": dict(skipped_bytes),
            "events": [{"kind": e.kind, **e.data} for e in events],
        },
    )
