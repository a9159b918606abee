"""File replay: a recorded take streamed as it was recorded, or faster.

Two kinds of input:

* any take :func:`ergocap.io.read_trial` reads (a file or a folder of per-sensor
  files): one packet per sample with all sensors, ``sample_time_s`` the take's time,
  ``counter`` the packet counter (or the sample index), paced on ``time_s``;
* a live recording folder written by :class:`ergocap.live.recorder.Recorder`: the
  recorded packets exactly as received (workers, sensor subsets, NaNs, duplicates and
  raw bytes included), paced on their recorded arrival times — so a replay goes through
  the pipeline as the live session did.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import AsyncIterator

import numpy as np

from ...io.live_recording import is_live_recording, read_live_recording
from ...io.recording import InputError, Recording
from ...io.packets import SensorPacket, recording_packets
from ..types import SourceStats

__all__ = ["ReplaySource", "packets_from_recording"]


def packets_from_recording(rec: Recording, worker: str = "replay") -> list[tuple[float, SensorPacket]]:
    """``(offset_s, packet)`` per sample of a Recording (arrival times are filled in on replay).

    Parameters
    ----------
    rec : Recording
    worker : str

    Returns
    -------
    list of (float, SensorPacket)
    """
    t = rec.time_s - rec.time_s[0]
    return [(float(dt), p) for dt, p in zip(t, recording_packets(rec, worker))]


class ReplaySource:
    """Replay a take or a live recording at ``speed`` times the recorded rate.

    Parameters
    ----------
    path : str or Path
    speed : float
        1 = recorded rate; 10 = ten times faster; ``math.inf`` (or 0) = as fast as the
        consumer takes them.
    worker : str, optional
        Worker id of a take (default: the file or folder name); ignored for live
        recordings, which keep theirs.
    loop : bool
        Start again at the end (counters keep increasing), for demos and load tests.
    format : str, optional
        Passed to :func:`read_trial` (e.g. the suit file's ``format``).

    Raises
    ------
    InputError
        If the path cannot be read (raised on construction, not mid-stream).
    """

    def __init__(self, path: str | Path, speed: float = 1.0, worker: str | None = None, loop: bool = False,
                 format: str | None = None) -> None:
        self.path = Path(path)
        if not (speed >= 0) or (isinstance(speed, float) and math.isnan(speed)):
            raise InputError(f"replay speed must be positive, got {speed}")
        self.speed = math.inf if speed == 0 else float(speed)
        self.loop = loop
        self.stats = SourceStats()
        self._closed = False
        if is_live_recording(self.path):
            data = read_live_recording(self.path)
            if not data.packets:
                raise InputError(f"{self.path}: the live recording holds no samples to replay")
            a0 = data.packets[0].arrival_time_s
            # Arrival order is the recorded order; offsets never go backwards.
            offs = np.maximum.accumulate(np.array([p.arrival_time_s - a0 for p in data.packets]))
            self.items = list(zip(offs.tolist(), data.packets))
            self.kind = "live_recording"
            self.recording: Recording | None = None
            r = data.manifest.get("rate_hz")
            #: Nominal sample rate (None when unknown).
            self.rate_hz: float | None = float(r) if r else None
        else:
            from ...io import read_trial

            rec = read_trial(self.path, format=format)
            self.recording = rec
            self.items = packets_from_recording(rec, worker or self.path.name.split(".")[0])
            self.kind = str(rec.source.get("format", "trial"))
            self.rate_hz = float(rec.rate_hz)
        self.duration_s = self.items[-1][0] if self.items else 0.0
        cs = [p.counter for _, p in self.items if p.counter is not None]
        self._counter_span = (max(cs) - min(cs) + 1) if cs else 0
        self.period_s = self.duration_s + (1.0 / self.recording.rate_hz if self.recording is not None else 0.01)

    async def packets(self) -> AsyncIterator[SensorPacket]:
        """Yield the packets on their recorded schedule (scaled by ``speed``).

        Yields
        ------
        SensorPacket
            Copies with ``arrival_time_s`` set to the replay time.
        """
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        rnd = 0
        while not self._closed:
            for i, (off, pkt) in enumerate(self.items):
                if self._closed:
                    return
                if math.isfinite(self.speed):
                    delay = t0 + (rnd * self.period_s + off) / self.speed - loop.time()
                    if delay > 0:
                        await asyncio.sleep(delay)
                elif i % 64 == 63:
                    await asyncio.sleep(0)
                c = pkt.counter
                if rnd and c is not None:
                    c = c + rnd * self._counter_span
                self.stats.received += 1
                yield replace(pkt, arrival_time_s=time.monotonic(), counter=c,
                              sample_time_s=pkt.sample_time_s + rnd * self.period_s)
            if not self.loop:
                return
            rnd += 1

    async def close(self) -> None:
        """Stop the replay."""
        self._closed = True
