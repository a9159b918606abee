"""Shared machinery of the live sources: counters, the thread → asyncio hand-over, size caps."""

from __future__ import annotations

import asyncio
import collections
import threading
import time
from typing import Any, AsyncIterator, Iterable

from ..types import SensorPacket, SourceStats

__all__ = ["QueueSource", "MAX_MESSAGE_BYTES", "MAX_BACKLOG"]

#: Messages above this size are counted as ``dropped_oversize`` and dropped. The largest
#: legitimate message of the supported streams is far smaller (an MVN datagram holds at
#: most 24 + 255·32 bytes; a Motion SDK frame of 64 nodes × 20 floats is ~5 KiB).
MAX_MESSAGE_BYTES = 64 * 1024

#: Packets waiting for a slow consumer beyond this are dropped (and counted in
#: ``stats.extra["dropped_backlog"]``) so that a stalled pipeline cannot exhaust memory.
MAX_BACKLOG = 200_000


class QueueSource:
    """Base of sources fed from a receiver thread (sockets, LSL inlets).

    A receiver thread decodes what arrives and hands batches of packets to the event
    loop with :meth:`_push` (one ``call_soon_threadsafe`` per batch, not per packet, so a
    burst of datagrams costs one wake-up). :meth:`packets` yields them in arrival order;
    :meth:`batches` yields the bursts as they were handed over (the service ingests a
    burst in one pass). A source that reads on the event loop itself (MVN UDP) calls
    :meth:`_accept` directly from its reader callback.

    Subclasses implement :meth:`_run` (the thread body; return when ``self._stop`` is
    set) and may override :meth:`_start` and :meth:`_release`.
    """

    name = "source"

    def __init__(self) -> None:
        self.stats = SourceStats()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        # Bursts as handed over: (packets, stacked quaternions or None).
        self._buf: collections.deque[tuple[list[SensorPacket], Any]] = collections.deque()
        self._backlog = 0
        self._wake: asyncio.Event | None = None
        self._ended = False
        self._closed = False
        self.last_error: str | None = None

    # -- receiver thread side ---------------------------------------------------------
    def _run(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _thread_main(self) -> None:
        try:
            self._run()
        except Exception as e:  # never let a receiver error vanish silently: count it, end the stream
            self.stats.extra["receiver_errors"] = self.stats.extra.get("receiver_errors", 0) + 1
            self.last_error = repr(e)
        finally:
            self._signal_end()

    def _push(self, batch: Iterable[SensorPacket]) -> None:
        """Hand decoded packets to the event loop (callable from any thread)."""
        batch = list(batch)
        if not batch or self._loop is None:
            return
        try:
            self._loop.call_soon_threadsafe(self._accept, batch)
        except RuntimeError:  # loop closed while we were receiving: nobody is listening any more
            pass

    def _signal_end(self) -> None:
        if self._loop is not None:
            try:
                self._loop.call_soon_threadsafe(self._mark_end)
            except RuntimeError:
                pass

    # -- event loop side --------------------------------------------------------------
    def _accept(self, batch: list[SensorPacket], quat: Any = None) -> None:
        room = MAX_BACKLOG - self._backlog
        if room < len(batch):
            lost = len(batch) - max(room, 0)
            self.stats.extra["dropped_backlog"] = self.stats.extra.get("dropped_backlog", 0) + lost
            batch = batch[: max(room, 0)]
            quat = None if quat is None else quat[: len(batch)]
        if batch:
            self._buf.append((batch, quat))
            self._backlog += len(batch)
        if self._wake is not None:
            self._wake.set()

    def _mark_end(self) -> None:
        self._ended = True
        if self._wake is not None:
            self._wake.set()

    def _start(self) -> None:
        if self._thread is not None:
            return
        self._loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        self._thread = threading.Thread(target=self._thread_main, name=f"ergocap-{self.name}", daemon=True)
        self._thread.start()

    async def batches(self) -> AsyncIterator[tuple[list[SensorPacket], Any]]:
        """Yield bursts of packets as they arrive until the source ends or is closed.

        Yields
        ------
        packets : list of SensorPacket
        quat : numpy.ndarray of shape (B, S, 4) or None
            The packets' quaternions stacked, when the decoder had them so.
        """
        self._start()
        assert self._wake is not None
        while True:
            while self._buf:
                b = self._buf.popleft()
                self._backlog -= len(b[0])
                yield b
            if self._ended or self._closed:
                return
            self._wake.clear()
            if self._buf or self._ended or self._closed:
                continue
            await self._wake.wait()

    async def packets(self) -> AsyncIterator[SensorPacket]:
        """Yield packets as they arrive until the source ends or is closed.

        Yields
        ------
        SensorPacket
        """
        async for batch, _ in self.batches():
            for p in batch:
                yield p

    def _release(self) -> None:
        """Close sockets / inlets (called once, from :meth:`close`)."""

    async def close(self) -> None:
        """Stop the receiver thread and release its resources."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._release()
        if self._thread is not None:
            await asyncio.to_thread(self._thread.join, 2.0)
        if self._wake is not None:
            self._wake.set()

    async def __aenter__(self) -> "QueueSource":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()


def monotonic() -> float:
    """Arrival clock of every packet (``time.monotonic``)."""
    return time.monotonic()
