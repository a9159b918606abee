"""Shared machinery of the live sources: counters, the thread → asyncio hand-over, size caps."""

from __future__ import annotations

import asyncio
import collections
import fnmatch
import threading
import time
from typing import Any, AsyncIterator, Iterable, Sequence

from ..types import SensorPacket, SourceStats

__all__ = ["QueueSource", "MAX_MESSAGE_BYTES", "MAX_BACKLOG", "WorkerGate", "AddressBudget"]

#: Messages above this size are counted as ``dropped_oversize`` and dropped. The largest
#: legitimate message of the supported streams is far smaller (an MVN datagram holds at
#: most 24 + 255·32 bytes; a Motion SDK frame of 64 nodes × 20 floats is ~5 KiB).
MAX_MESSAGE_BYTES = 64 * 1024

#: Packets waiting for a slow consumer beyond this are dropped (and counted in
#: ``stats.extra["dropped_backlog"]``) so that a stalled pipeline cannot exhaust memory.
MAX_BACKLOG = 200_000


class WorkerGate:
    """Which workers a source lets through: an allow-list, a bound, and a probation for new ones.

    A stray or hostile datagram can name any worker (an MVN avatar id is one byte), and
    each new worker costs the engine state. So a worker is let through when it is on the
    allow-list (at once: the operator vouched for it), or, without an allow-list, once
    it has sent ``confirm`` samples whose counters continue each other (a real sender
    streams; garbage does not). Its held samples are then released in order — nothing
    of a real worker is lost, its first samples are only ``confirm - 1`` frames late.
    At most ``max_workers`` are let through; the rest is dropped and counted.

    A sample that does not continue the run being built starts a run of its own beside
    it (up to ``MAX_RUNS`` per worker; the one extended longest ago is given up first),
    and an exact repeat of a held sample is ignored: a forged far counter or a replayed
    datagram of that worker cannot reset the real stream's run (it used to, and the
    real first samples were lost). When a run confirms, it is released together with
    the held samples near it (within ``RELEASE_SPAN`` counters: the real stream's first
    samples when a run of replays of them happened to confirm first), in counter order;
    the engine drops what repeats.

    Parameters
    ----------
    stats : SourceStats
        ``extra`` receives ``dropped_unknown_worker`` (not on the allow-list),
        ``dropped_worker_limit`` and ``dropped_unconfirmed_worker`` (samples of a worker
        that never confirmed).
    allow : sequence of str, optional
        Worker names or globs.
    max_workers : int
    confirm : int
        Samples with continuing counters that admit a new worker (1: at once).
    """

    #: Workers on probation at most (the one heard from longest ago is forgotten first).
    #: An MVN avatar id is one byte: every possible avatar fits, so a spray of samples of
    #: fake avatars cannot push a real one out of probation (with 64, a flood of 196 fake
    #: avatars did, and each real suit lost its first sample).
    MAX_PENDING = 256
    #: Candidate runs per worker on probation (each holds fewer than ``confirm`` samples).
    #: The real stream's run is lost only if more strays naming that worker arrive
    #: between two of its samples (with 8, a burst of forged counters did, once in ~25).
    MAX_RUNS = 64
    #: Samples held on probation at most, all workers together (the worker heard from
    #: longest ago is forgotten first): ~1.4 KB each for a whole MVN suit.
    MAX_HELD = 4096
    #: Held samples this close (in counter) to a confirming run are released with it.
    RELEASE_SPAN = 64

    def __init__(self, stats: SourceStats, allow: Sequence[str] | None = None, max_workers: int = 64,
                 confirm: int = 3) -> None:
        self.stats = stats
        self.allow = tuple(allow) if allow else None
        self.max_workers = max(1, int(max_workers))
        self.confirm = max(1, int(confirm))
        self.admitted: set[str] = set()
        # Workers on probation, the one heard from longest ago first.
        self._pending: collections.OrderedDict[str, _Probation] = collections.OrderedDict()
        self._held = 0

    def _count(self, key: str, n: int = 1) -> None:
        self.stats.extra[key] = self.stats.extra.get(key, 0) + n

    @property
    def holding(self) -> int:
        """Samples held for workers on probation."""
        return self._held

    def _allowed(self, worker: str) -> bool:
        return self.allow is None or any(worker == a or fnmatch.fnmatchcase(worker, a) for a in self.allow)

    def passes(self, packets: list[SensorPacket]) -> list[SensorPacket] | None:
        """None when every packet is of an admitted worker (the common case: nothing to do)."""
        adm = self.admitted
        for p in packets:
            if p.worker not in adm:
                return self.filter(packets)
        return None

    def _forget_oldest(self) -> None:
        _, old = self._pending.popitem(last=False)
        self._held -= old.held
        self._count("dropped_unconfirmed_worker", old.held)

    def filter(self, packets: Iterable[SensorPacket]) -> list[SensorPacket]:
        """The packets let through (held ones released in order when their worker confirms)."""
        out: list[SensorPacket] = []
        for p in packets:
            w = p.worker
            if w in self.admitted:
                out.append(p)
                continue
            if not self._allowed(w):
                self._count("dropped_unknown_worker")
                continue
            if len(self.admitted) >= self.max_workers:
                self._count("dropped_worker_limit")
                continue
            if self.allow is not None or self.confirm <= 1:
                self.admitted.add(w)
                out.append(p)
                continue
            pr = self._pending.get(w)
            if pr is None:
                pr = self._pending[w] = _Probation()
                if len(self._pending) > self.MAX_PENDING:
                    self._forget_oldest()
            else:
                self._pending.move_to_end(w)
            key = _key(p)
            if key in pr.keys:
                self._count("dropped_unconfirmed_worker")  # a repeat proves nothing and breaks nothing
                continue
            run = pr.add(p, key)
            self._held += 1
            if len(pr.runs) > self.MAX_RUNS:
                n = pr.drop_oldest_run()
                self._held -= n
                self._count("dropped_unconfirmed_worker", n)
            while self._held > self.MAX_HELD and len(self._pending) > 1:
                if next(iter(self._pending)) == w:
                    self._pending.move_to_end(w)
                self._forget_oldest()
            if len(run) >= self.confirm:
                del self._pending[w]
                self._held -= pr.held
                self.admitted.add(w)
                out.extend(self._release(run, list(pr.runs.values())))
        return out

    def _release(self, run: list[SensorPacket], runs: list[list[SensorPacket]]) -> list[SensorPacket]:
        """The confirming run with the held samples near it, in counter order; the rest is counted dropped."""
        lo, hi = _order(run[0]), _order(run[-1])
        span = self.RELEASE_SPAN if run[0].counter is not None else self.RELEASE_SPAN / 100.0
        keep, dropped = list(run), 0
        for r in runs:
            if r is run:
                continue
            for q in r:
                if lo - span <= _order(q) <= hi + span:
                    keep.append(q)
                else:
                    dropped += 1
        if dropped:
            self._count("dropped_unconfirmed_worker", dropped)
        keep.sort(key=_order)  # stable: samples of one counter keep their order of arrival
        return keep


class _Probation:
    """One worker on probation: its candidate runs (the one extended longest ago first), the
    runs by the counter of their newest sample (a continuation is found with a few look-ups,
    however many runs), and the keys of its held samples (exact repeats)."""

    __slots__ = ("runs", "by_last", "keys", "held", "_next")

    def __init__(self) -> None:
        self.runs: collections.OrderedDict[int, list[SensorPacket]] = collections.OrderedDict()
        self.by_last: dict[int, int] = {}
        self.keys: set[tuple] = set()
        self.held = 0
        self._next = 0

    def _find(self, p: SensorPacket) -> int | None:
        if p.counter is not None:
            for d in range(1, 9):  # what _continues accepts
                rid = self.by_last.get(p.counter - d)
                if rid is not None:
                    return rid
            return None
        for rid in reversed(self.runs):
            if _continues(self.runs[rid][-1], p):
                return rid
        return None

    def add(self, p: SensorPacket, key: tuple) -> list[SensorPacket]:
        """Hold ``p`` in the run it continues, else in a new run; returns that run."""
        rid = self._find(p)
        if rid is None:
            rid, self._next = self._next, self._next + 1
            run = self.runs[rid] = []
        else:
            run = self.runs[rid]
            self.runs.move_to_end(rid)  # the run extended last is given up last
            self._unindex(rid, run[-1])
        run.append(p)
        if p.counter is not None:
            self.by_last[p.counter] = rid
        self.keys.add(key)
        self.held += 1
        return run

    def _unindex(self, rid: int, last: SensorPacket) -> None:
        if last.counter is not None and self.by_last.get(last.counter) == rid:
            del self.by_last[last.counter]

    def drop_oldest_run(self) -> int:
        """Give up the run extended longest ago; returns its number of samples."""
        rid, run = self.runs.popitem(last=False)
        self._unindex(rid, run[-1])
        self.keys.difference_update(_key(q) for q in run)
        self.held -= len(run)
        return len(run)


def _key(p: SensorPacket) -> tuple:
    """What makes a held sample's exact repeat: counter, sample time, sensors."""
    s = p.sensors
    return (p.counter, p.sample_time_s, s if type(s) is tuple else tuple(s))


def _order(p: SensorPacket) -> float:
    """Place of a sample in its stream: its counter, else its sample time."""
    return p.counter if p.counter is not None else p.sample_time_s


def _continues(a: SensorPacket, b: SensorPacket) -> bool:
    """``b`` is one of the next few samples after ``a`` (by counter, else by sample time)."""
    if a.counter is not None and b.counter is not None:
        return 0 < b.counter - a.counter <= 8
    return 0 < b.sample_time_s - a.sample_time_s <= 1.0


class AddressBudget:
    """A token bucket of malformed messages per sender address.

    A sender whose messages keep failing to decode spends its budget (``burst``
    messages, refilled at ``rate_per_s``); once it is spent, everything from that
    address is dropped unread for ``mute_s`` — a dictionary look-up per datagram instead
    of a decode — so a flood of garbage costs the valid senders as little as possible.
    """

    def __init__(self, rate_per_s: float = 200.0, burst: float = 1000.0, mute_s: float = 1.0,
                 max_addresses: int = 4096) -> None:
        self.rate, self.burst, self.mute_s = float(rate_per_s), float(burst), float(mute_s)
        self.max_addresses = max_addresses
        self._tokens: dict[Any, tuple[float, float]] = {}  # addr -> (tokens, time)
        self.muted: dict[Any, float] = {}  # addr -> until
        self.dropped = 0

    def is_muted(self, addr: Any, now: float) -> bool:
        until = self.muted.get(addr)
        if until is None:
            return False
        if now >= until:
            del self.muted[addr]
            self._tokens.pop(addr, None)
            return False
        self.dropped += 1
        return True

    def spend(self, addr: Any, now: float, n: int = 1) -> None:
        """``n`` malformed messages from ``addr``."""
        tok, t0 = self._tokens.get(addr, (self.burst, now))
        tok = min(self.burst, tok + (now - t0) * self.rate) - n
        if tok < 0:
            self.muted[addr] = now + self.mute_s
            self._tokens.pop(addr, None)
            return
        if len(self._tokens) >= self.max_addresses and addr not in self._tokens:
            self._tokens.clear()  # a spray from many addresses: start counting afresh
        self._tokens[addr] = (tok, now)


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
