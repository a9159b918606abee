"""Sender sample counters → one increasing counter per stream, across wrap-arounds, restarts and garbage.

Live senders number their samples (MVN's u32 sample counter, Awinda's u16 packet
counter, ...). The live engine (:mod:`ergocap.live.worker`) and the reader of live
recordings (:func:`ergocap.io.live_recording.read_live_recording_trial`) both need the
sample's place in the worker's stream from that number, and both must survive what a
network delivers:

- **wrap-around**: a u16 or u32 counter that passes its maximum continues from 0;
- **sender restarts**: the counter starts again (from 0 or anywhere) — a new *epoch*,
  whose samples continue the worker's record, not duplicates of the old ones;
- **garbage**: a well-formed datagram with a counter far from the stream (2³²−1 in the
  middle of a take) must not open a gap of four billion frames.

:class:`CounterEpochs` maps each raw counter to an *effective* counter that only moves
forward. A counter is placed at once when it continues the stream (ahead by at most
``jump_frames``, or further when the sender's clock moved by as much), or when the
owner knows the place (a late frame filling a gap, a sensor of a frame being
assembled); an exact repeat of a recent sample (same counter and sample time) is a
duplicate. Anything else is *held*: ``confirm_frames`` consecutive counters that
continue each other, with nothing new from the current epoch in between, confirm a new
epoch, and the held samples are released in order, continuing the worker's counter
(no frames are invented or lost at the seam). A run that is interrupted by the current
epoch — the sender was alive all along — is dropped: duplicates or garbage.

Two rules keep a flood of forged and replayed samples from faking or spoiling a
restart (issue 11):

- a held sample that continues no run starts a run of its own beside the others (at
  most ``MAX_RUNS``; the one extended longest ago is given up first), so a stray counter
  cannot throw away a restarted sender's held run;
- a run that lies on the current epoch's own counter → time line (each sample carries
  the time its counter had in this epoch: replays of its past, older than the
  ``recent`` pairs remembered) confirms only once its samples have *arrived* over as
  long as ``confirm_frames`` frames take at the nominal rate, or once it fills
  ``max_held``. A live sender interrupts such a run within one frame period, so
  replays, however many arrive between two of its frames, never open an epoch (four
  consecutive replays did: 4 frames counted twice and a gap of hundreds of frames
  invented). A genuine restart is off that line (its counter or its time starts
  afresh) and still confirms after ``confirm_frames`` counters; one that is on it
  waits ``confirm_frames`` frame periods. Either way its held samples are released.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from typing import Any, Callable

__all__ = ["CounterEpochs", "Placement", "WRAP_MODULI"]

#: Counter widths whose wrap-around is undone (u16: Xsens Awinda; u32: MVN, Movella DOT).
WRAP_MODULI = (1 << 16, 1 << 32)


@dataclass
class Placement:
    """What :meth:`CounterEpochs.place` decided for one sample.

    Attributes
    ----------
    accept : list of (int, Any)
        Samples to process now, in order, with their effective counters: the sample
        itself, or a whole held run when it confirmed a new epoch.
    dropped : list of (str, Any)
        Samples given up, with the reason: ``"duplicate"`` (a repeat, or a run that the
        stream interrupted: behind the newest) or ``"implausible"`` (ahead of it by
        more than the stream can explain).
    new_epoch : bool
        The samples of ``accept`` open a new epoch (a sender restart).
    wrapped : bool
        The counter wrapped around.
    """

    accept: list[tuple[int, Any]] = field(default_factory=list)
    dropped: list[tuple[str, Any]] = field(default_factory=list)
    new_epoch: bool = False
    wrapped: bool = False


class CounterEpochs:
    """Effective counters of one stream (see the module docstring).

    Parameters
    ----------
    jump_frames : int
        A forward jump up to this many frames is a loss the stream explains (a network
        outage); a larger one is believed only when the sample times moved by as much,
        else it must be confirmed as a new epoch.
    confirm_frames : int
        Consecutive counters that confirm a new epoch.
    recent : int
        Accepted (counter, sample time) pairs remembered to recognise duplicates.
    max_held : int
        Samples held at most while a run waits for confirmation (per-sensor packets may
        bring several per counter).
    """

    #: Candidate runs held at most (each a run of counters that continue each other).
    MAX_RUNS = 4

    def __init__(self, jump_frames: int = 2000, confirm_frames: int = 4, recent: int = 512, max_held: int = 256) -> None:
        self.jump_frames = max(1, int(jump_frames))
        self.confirm_frames = max(1, int(confirm_frames))
        self.max_held = max(self.confirm_frames, int(max_held))
        self.offset = 0
        self.c_max: int | None = None
        self.raw_max: int | None = None
        self.t_max = math.nan
        self.epochs = 0
        self.wraps = 0
        # Held runs, the one extended longest ago first. Each: [items (raw, t, item, arrival),
        # ahead of the newest when it began, every sample on the epoch's own line so far].
        self._runs: list[list[Any]] = []
        self._recent: collections.OrderedDict[int, float] = collections.OrderedDict()
        self._recent_n = max(1, int(recent))

    @property
    def holding(self) -> int:
        """Samples held, waiting for a new epoch to be confirmed."""
        return sum(len(r[0]) for r in self._runs)

    def _remember(self, raw: int, t: float) -> None:
        r = self._recent
        r[raw] = t
        r.move_to_end(raw)
        if len(r) > self._recent_n:
            r.popitem(last=False)

    def _wrap(self, raw: int) -> int:
        """The modulus by which ``raw`` continues the stream past a wrap-around (0 if it does not)."""
        top = self.raw_max
        if top is None or raw >= top:
            return 0
        for m in WRAP_MODULI:
            if top < m and top >= m - self.jump_frames and raw < self.jump_frames and raw + m - top <= self.jump_frames:
                return m
        return 0

    def _clock_agrees(self, jump: int, t: float, rate_hz: float | None) -> bool:
        if not rate_hz or not math.isfinite(t) or not math.isfinite(self.t_max):
            return False
        frames = (t - self.t_max) * rate_hz
        return abs(frames - jump) <= max(2.0, 0.02 * jump)

    def _time_fits(self, e: int, t: float, rate_hz: float | None) -> bool:
        """A sample placed behind the newest must carry the time its place implies (a
        restarted sender's counter can fall into a gap of the old epoch; its time does not)."""
        if not rate_hz or not math.isfinite(t) or not math.isfinite(self.t_max):
            return True
        back_s = (self.c_max - e) / rate_hz
        return abs((self.t_max - back_s) - t) <= 0.25 + 0.05 * back_s

    def _on_line(self, raw: int, t: float, rate_hz: float | None) -> bool:
        """``raw`` (behind the newest) carries the time its counter had in the current epoch:
        what a replay of this epoch's past looks like."""
        if not rate_hz or not math.isfinite(t) or not math.isfinite(self.t_max) or self.raw_max is None:
            return False
        back = self.raw_max - raw
        if back <= 0:
            return False
        back_s = back / rate_hz
        return abs((self.t_max - back_s) - t) <= 2.0 / rate_hz + 0.01 * back_s

    def _accept_new(self, e: int, raw: int, t: float) -> None:
        self.c_max, self.raw_max, self.t_max = e, raw, t
        self._remember(raw, t)

    def next_frame(self, raw: int, t: float) -> int | None:
        """The effective counter of ``raw`` if it is the frame right after the newest and
        nothing is held (accepted as :meth:`place` would, at a fraction of the cost), else None."""
        c = self.c_max
        if c is None or self._runs:
            return None
        e = raw + self.offset
        if e != c + 1:
            return None
        self.c_max, self.raw_max, self.t_max = e, raw, t
        r = self._recent
        if raw in r:
            r.move_to_end(raw)
        r[raw] = t
        if len(r) > self._recent_n:
            r.popitem(last=False)
        return e

    @staticmethod
    def _why(run: list[Any]) -> str:
        return "implausible" if run[1] else "duplicate"

    def drop_held(self) -> list[tuple[str, Any]]:
        """Give up the held runs (end of stream, or the current epoch moved on)."""
        out = [(self._why(r), it) for r in self._runs for _, _, it, _ in r[0]]
        self._runs = []
        return out

    def _confirms(self, run: list[Any], rate_hz: float | None) -> bool:
        items = run[0]
        if len({r for r, _, _, _ in items}) < self.confirm_frames:
            return False
        if not run[2] or len(items) >= self.max_held:
            return True
        # On the epoch's own line: only when the current epoch has been silent for as long
        # as confirm_frames frames take (a live sender would have interrupted the run).
        a0, a1 = items[0][3], items[-1][3]
        if not rate_hz or not (math.isfinite(a0) and math.isfinite(a1)):
            return False
        return a1 - a0 >= 0.9 * (self.confirm_frames - 1) / rate_hz

    def place(self, raw: int, t: float, item: Any, known: Callable[[int], bool], rate_hz: float | None = None,
              arrival: float = math.nan) -> Placement:
        """Decide where sample ``item`` with raw counter ``raw`` and sample time ``t`` goes.

        Parameters
        ----------
        raw : int
        t : float
            Sender time stamp (s); NaN if none.
        item : Any
            Returned with its effective counter (or in ``dropped``).
        known : callable
            ``known(effective counter)``: the owner can place a sample at or behind the
            newest there (a frame being assembled, a late frame filling a gap).
        rate_hz : float, optional
            Nominal rate, for believing long jumps whose sample times agree.
        arrival : float, optional
            Arrival time (s) of the sample, for runs that look like replays (see the
            module docstring); NaN if unknown (such a run then waits for ``max_held``).
        """
        out = Placement()
        raw = int(raw)
        if self.c_max is None:
            self._accept_new(raw, raw, t)
            out.accept.append((raw, item))
            return out
        m = self._wrap(raw)
        e = raw + self.offset + m
        if e > self.c_max:
            jump = e - self.c_max
            if jump <= self.jump_frames or self._clock_agrees(jump, t, rate_hz):
                if m:
                    self.offset += m
                    self.wraps += 1
                    out.wrapped = True
                out.dropped.extend(self.drop_held())
                self._accept_new(e, raw, t)
                out.accept.append((e, item))
                return out
            ahead = True
        else:
            if known(e) and self._time_fits(e, t, rate_hz):
                out.accept.append((e, item))
                return out
            if self._recent.get(raw) == t:
                out.dropped.append(("duplicate", item))
                return out
            ahead = False
        # Held: a run of consecutive counters confirms a new epoch.
        runs = self._runs
        i = next((i for i in range(len(runs) - 1, -1, -1) if runs[i][0][-1][0] <= raw <= runs[i][0][-1][0] + 2), None)
        on_line = not ahead and self._on_line(raw, t, rate_hz)
        if i is None:
            run = [[], ahead, True]
            runs.append(run)
            if len(runs) > self.MAX_RUNS:
                old = runs.pop(0)
                out.dropped.extend((self._why(old), it) for _, _, it, _ in old[0])
        else:
            run = runs.pop(i)
            runs.append(run)  # the run extended last is given up last
        run[0].append((raw, t, item, float(arrival)))
        run[2] = run[2] and on_line
        while self.holding > self.max_held:
            victim = runs[0]  # the run extended longest ago (``run`` itself when it is alone)
            out.dropped.append((self._why(victim), victim[0].pop(0)[2]))
            if not victim[0]:
                runs.pop(0)
        if run[0] and self._confirms(run, rate_hz):
            held = run[0]
            base = held[0][0]
            self.offset = self.c_max + 1 - base
            self.epochs += 1
            out.new_epoch = True
            runs.pop()  # ``run`` is the last (runs are compared by identity: items may be arrays)
            out.dropped.extend(self.drop_held())  # the other runs: the old epoch's strays
            for r, tt, it, _ in held:
                eff = r + self.offset
                if eff > self.c_max:
                    self._accept_new(eff, r, tt)
                out.accept.append((eff, it))
        return out
