"""Append-only recording of everything a live session receives, built to survive SIGKILL.

Callers (the pipeline, ``ergocap record``) hand packets, warnings and calibration
events to :class:`Recorder` as they arrive; the call only encodes and queues them. A
writer thread appends the queued records to the current part file every
``flush_s`` seconds (default 0.2 s) with one ``write`` system call, and ``fsync``\\ s at
least every ``fsync_s`` (1 s). Data handed to the kernel survives the death of the
process (SIGKILL, a crash); the fsync bounds what a power cut can take. So a killed
process loses at most the records of the last flush interval, and every file stays
readable: each record carries sync bytes, its length and a CRC, and the reader skips a
torn tail (format: :mod:`ergocap.io.live_recording`).

Parts rotate every ``rotate_s`` seconds (default 10 minutes), so a long shift is many
bounded files, and a damaged file costs only its own span.

With ``archive="parquet"`` each part, once closed (rotation, :meth:`Recorder.close`, or
the next start in the folder after a crash), is converted to a Parquet archive
partitioned by worker, UTC date and hour (:mod:`ergocap.io.live_archive`) and its
``.ecr`` file deleted once the Parquet files are durable: the journal still takes every
record first, so the guarantees above hold unchanged, and readers take either form.
"""

from __future__ import annotations

import json
import os
import queue
import threading
import time
from pathlib import Path
from typing import Any

from ..io.live_recording import (
    FORMAT_NAME,
    MAGIC,
    MANIFEST,
    VERSION,
    encode_json,
    encode_packet,
    frame_record,
    part_name,
)
from ..io.live_archive import archived_parts, convert_journal_part, part_index
from .types import SensorPacket

__all__ = ["Recorder"]


class Recorder:
    """Append-only, crash-safe recorder of a live session.

    Parameters
    ----------
    directory : str or Path
        Created if missing. An existing recording there is continued in new parts (its
        parts are never rewritten).
    rotate_s : float
        Start a new part file after this many seconds.
    flush_s : float
        Hand queued records to the kernel at least this often (≤ 0.5 s keeps the loss
        on SIGKILL under a second with margin).
    fsync_s : float
        ``fsync`` the part at least this often.
    meta : dict, optional
        Extra manifest fields (suit name, source string, nominal ``rate_hz``, ``ecs`` …).
    archive : {None, "parquet"}
        ``"parquet"``: convert every closed part to the Parquet archive (module docstring);
        None (default): keep the ``.ecr`` parts.

    Notes
    -----
    Thread-safe; the ``write_*`` methods never block on the disk. If the disk fails,
    the error is kept in :attr:`error`, records stay queued (bounded by memory) and
    writing is retried on the next flush — a recording is never silently truncated.
    """

    def __init__(self, directory: str | Path, rotate_s: float = 600.0, flush_s: float = 0.2,
                 fsync_s: float = 1.0, meta: dict[str, Any] | None = None, archive: str | None = None) -> None:
        if not rotate_s > 0 or not flush_s > 0 or not fsync_s > 0:
            raise ValueError("rotate_s, flush_s and fsync_s must be positive")
        if archive not in (None, "parquet"):
            raise ValueError(f"archive = {archive!r}: expected None or 'parquet'")
        self.archive = archive
        #: Parts converted to the Parquet archive by this recorder.
        self.archived_parts = 0
        #: Parts whose conversion failed and has not succeeded since (name → error). Their
        #: ``.ecr`` journal stays (read as such); each is tried again before the next part is
        #: converted and at :meth:`close`, and leaves this map only once it converts — a later
        #: part's success does not hide an earlier failure.
        self.archive_failures: dict[str, str] = {}
        self._archive_lock = threading.Lock()  # the archiver thread writes the map; anyone reads it
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.rotate_s, self.flush_s, self.fsync_s = float(rotate_s), float(flush_s), float(fsync_s)
        self.records = 0
        self.packets = 0
        self.bytes_written = 0
        self.error: str | None = None
        self._lock = threading.Lock()
        self._io_lock = threading.Lock()  # one writer at a time: flush() may race the writer thread
        self._queue: list[bytes] = []
        self._schemas: dict[tuple, int] = {}  # (worker, sensors, segment_level) -> stream id
        self._declared: set[int] = set()  # stream ids declared in the current part
        self._closed = False
        self._wake = threading.Event()
        existing = sorted(self.directory.glob("part-*.ecr"))
        # Parts already converted to the archive keep their indices too: a new part never reuses one.
        used = [k for f in existing if (k := part_index(f.name)) is not None] + sorted(archived_parts(self.directory))
        self._part_index = max(used) + 1 if used else 0
        self._fd: int | None = None
        self._part_started = 0.0
        self._last_fsync = time.monotonic()
        self._write_manifest(meta or {})
        # Conversion runs in its own thread: the writer never waits for it (records keep
        # reaching the kernel every flush interval while a part is converted).
        self._to_convert: queue.Queue[Path | None] = queue.Queue()
        self._archiver: threading.Thread | None = None
        if archive == "parquet":
            for f in existing:  # closed parts of an earlier session (a crash left them)
                self._to_convert.put(self.directory / f.name)
            self._archiver = threading.Thread(target=self._archive_loop, name="ergocap-archiver", daemon=True)
            self._archiver.start()
        self._open_part()
        self._thread = threading.Thread(target=self._writer, name="ergocap-recorder", daemon=True)
        self._thread.start()

    # -- files ------------------------------------------------------------------------
    def _write_manifest(self, meta: dict[str, Any]) -> None:
        path = self.directory / MANIFEST
        if path.exists():
            return  # continuing a recording: its manifest stays as first written
        doc = {"format": FORMAT_NAME, "version": VERSION, "started_unix_s": time.time(),
               "started_monotonic_s": time.monotonic(), "rotate_s": self.rotate_s, **meta}
        tmp = path.with_suffix(".json.tmp")
        with open(tmp, "w") as f:
            json.dump(doc, f, default=str, indent=1)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)  # atomic: a reader sees no manifest or the whole of it

    def _open_part(self) -> None:
        path = self.directory / part_name(self._part_index)
        self._part_index += 1
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.write(fd, MAGIC)
        if self.archive is not None:
            # The part's clock first: the archive partitions packets by their UTC arrival hour.
            os.write(fd, frame_record(encode_json("E", {"t": time.monotonic(), "wall": time.time(), "event": "clock"})))
        self._fd = fd
        self._part_path = path
        self._part_started = time.monotonic()
        with self._lock:
            self._declared = set()
        try:  # make the new file's name durable too
            dfd = os.open(self.directory, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
        except OSError:
            pass

    def _rotate(self) -> None:
        closed = None
        if self._fd is not None:
            os.fsync(self._fd)
            os.close(self._fd)
            closed = self._part_path
        self._open_part()
        if closed is not None and self.archive is not None:
            self._to_convert.put(closed)

    @property
    def archive_error(self) -> str | None:
        """The latest conversion failure still unresolved (``"part-….ecr: Error: …"``), or None."""
        with self._archive_lock:
            failures = list(self.archive_failures.items())
        if not failures:
            return None
        name, err = failures[-1]
        more = len(failures) - 1
        return f"{name}: {err}" + (f" (and {more} more part{'s' if more > 1 else ''} not archived)" if more else "")

    def _archive_loop(self) -> None:
        while True:
            part = self._to_convert.get()
            with self._archive_lock:
                pending = list(self.archive_failures)
            for name in pending:  # earlier failures first: the disk may be back
                if (self.directory / name).exists():
                    self._convert(self.directory / name)
                else:  # converted or removed by someone else: nothing of it is left to archive here
                    with self._archive_lock:
                        self.archive_failures.pop(name, None)
            if part is None:
                return
            self._convert(part)

    def _convert(self, part: Path) -> None:
        """A closed part into the Parquet archive; on failure the ``.ecr`` part stays (and is read as such)."""
        try:
            convert_journal_part(self.directory, part)
        except Exception as e:  # noqa: BLE001 - the journal part keeps the data whatever went wrong
            with self._archive_lock:
                self.archive_failures.pop(part.name, None)  # re-insert: the map's last entry is the latest failure
                self.archive_failures[part.name] = f"{type(e).__name__}: {e}"
            return
        self.archived_parts += 1
        with self._archive_lock:
            self.archive_failures.pop(part.name, None)

    # -- producer side ----------------------------------------------------------------
    #: Stream schemas remembered at most: a stream of packets that each name other sensors
    #: (garbage) must not grow the recorder without bound; past it, the ids start again and
    #: every stream is declared anew before its next packet (the reader takes the latest).
    MAX_STREAMS = 4096

    def _stream_id(self, key: tuple, batch: list[bytes]) -> int:
        sid = self._schemas.get(key)
        if sid is None and len(self._schemas) >= self.MAX_STREAMS:
            self._schemas.clear()
            self._declared = set()
        if sid is None:
            sid = len(self._schemas)
            self._schemas[key] = sid
        if sid not in self._declared:
            self._declared.add(sid)
            batch.append(frame_record(encode_json("S", {"id": sid, "worker": key[0], "sensors": list(key[1]),
                                                           "segment_level": key[2]})))
        return sid

    def write_packet(self, packet: SensorPacket) -> None:
        """Record one received packet (raw values, arrival time, raw bytes).

        Parameters
        ----------
        packet : SensorPacket
        """
        key = (str(packet.worker), tuple(str(s) for s in packet.sensors), bool(packet.segment_level))
        with self._lock:
            if self._closed:
                raise RuntimeError("recorder is closed")
            batch: list[bytes] = []
            sid = self._stream_id(key, batch)
            batch.append(frame_record(encode_packet(sid, packet.arrival_time_s, packet.sample_time_s, packet.counter,
                                                    packet.quat, packet.acc, packet.gyr, packet.raw,
                                                    packet.mag)))
            self._queue.extend(batch)
            self.packets += 1

    def _write_json(self, kind: str, data: dict[str, Any]) -> None:
        rec = {"t": time.monotonic(), "wall": time.time(), **data}
        with self._lock:
            if self._closed:
                raise RuntimeError("recorder is closed")
            self._queue.append(frame_record(encode_json(kind, rec)))

    def write_warning(self, warning: dict[str, Any]) -> None:
        """Record a warning the pipeline raised (any JSON-able dict; arrays become lists)."""
        self._write_json("W", dict(warning))

    def write_calibration(self, event: dict[str, Any]) -> None:
        """Record a calibration event (pose captured, calibration computed, its quality …)."""
        self._write_json("C", dict(event))

    def write_event(self, kind: str, data: dict[str, Any] | None = None) -> None:
        """Record another event (session start, source stats, gaps …) under ``kind``."""
        self._write_json("E", {"event": kind, **(data or {})})

    # -- writer thread ----------------------------------------------------------------
    def _flush_once(self, force_sync: bool = False) -> None:
        with self._io_lock:
            self._flush_locked(force_sync)

    def _flush_locked(self, force_sync: bool) -> None:
        with self._lock:
            batch, self._queue = self._queue, []
        try:
            now = time.monotonic()
            if now - self._part_started >= self.rotate_s:
                self._rotate()
                # Streams are re-declared in the new part: put their schemas first. Always, even
                # with nothing in this batch: a packet queued after the batch was taken but before
                # the rotation carries no declaration of its own (its stream was declared in the
                # old part), and a part read alone (the archive's conversion) would drop it.
                batch = self._redeclare(batch)
            if batch:
                buf = b"".join(batch)
                view = memoryview(buf)
                while view:
                    n = os.write(self._fd, view)  # type: ignore[arg-type]
                    view = view[n:]
                self.bytes_written += len(buf)
                self.records += len(batch)
            if force_sync or time.monotonic() - self._last_fsync >= self.fsync_s:
                os.fsync(self._fd)  # type: ignore[arg-type]
                self._last_fsync = time.monotonic()
            self.error = None
        except OSError as e:
            self.error = repr(e)
            with self._lock:  # keep the data: put it back in front and retry later
                self._queue[:0] = batch

    def _redeclare(self, batch: list[bytes]) -> list[bytes]:
        # Schema records queued before rotation belong to the old part's declarations;
        # make the new part self-contained by declaring every stream again up front.
        with self._lock:
            self._declared = set(self._schemas.values())
        head = [frame_record(encode_json("S", {"id": sid, "worker": k[0], "sensors": list(k[1]), "segment_level": k[2]}))
                for k, sid in self._schemas.items()]
        return head + batch

    def _writer(self) -> None:
        while True:
            self._wake.wait(self.flush_s)
            self._wake.clear()
            closing = self._closed
            self._flush_once(force_sync=closing)
            if closing:
                return

    def flush(self) -> None:
        """Write and fsync everything queued so far (blocks until done)."""
        self._flush_once(force_sync=True)

    def close(self) -> None:
        """Flush, fsync and close the current part."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._wake.set()
        self._thread.join()
        if self._queue:
            self._flush_once(force_sync=True)
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
            if self.archive is not None:
                self._to_convert.put(self._part_path)
        if self._archiver is not None:
            self._to_convert.put(None)
            self._archiver.join()  # every closed part converted before close() returns

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
