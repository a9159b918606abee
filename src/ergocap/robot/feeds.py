"""Human streams for the controller process: the live pipeline in a background thread.

:class:`LiveFeed` runs the live service (source, calibration, kinematics — the same
stages as ``ergocap serve``) on its own asyncio loop in a thread and hands each frame of
one worker to the controller's :class:`~ergocap.robot.human_stream.HumanBuffer` through
its ``on_frames`` hook and :func:`~ergocap.robot.human_stream.human_sample_from_frame`.
:class:`ApproachFeed` streams the simulated suit of the thesis's test (:mod:`.approach`)
in real time through the live pipeline. Both can stop
delivering after ``stop_after_s`` to exercise the watchdog; neither ever blocks the robot.

:class:`FeedProcess` runs either in a child process that sends the samples over the
loopback socket (:class:`~ergocap.robot.human_stream.HumanUdpSender`): the robot loop
then never shares the interpreter lock with the pipeline (a thread next to a libfranka
loop that holds the lock while it waits for the robot starves, and vice versa).
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from .approach import ApproachScript, SimulatedSuit
from .human_stream import HumanPointMap, HumanUdpSender, human_sample_from_frame
from .registration import GuidePoint, Registration

__all__ = ["LiveFeed", "ApproachFeed", "FeedProcess"]

log = logging.getLogger(__name__)


class _Feed:
    def __init__(self, buffer: Any, stop_after_s: float | None) -> None:
        self.buffer = buffer  # a HumanBuffer, or anything with push(sample) (a UDP sender)
        self.stop_after_s = stop_after_s
        self.delivered = 0
        self.error: str | None = None
        self._t0 = 0.0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def _deliver(self, sample: Any) -> None:
        if self.stop_after_s is not None and time.monotonic() - self._t0 > self.stop_after_s:
            return  # the suit stream "stops": the watchdog must notice
        self.buffer.push(sample)
        self.delivered += 1

    def stopped_at(self) -> float | None:
        """``time.monotonic()`` at which delivery stopped (None while it goes on)."""
        if self.stop_after_s is None:
            return None
        t = self._t0 + self.stop_after_s
        return t if time.monotonic() >= t else None

    def start(self) -> None:
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def _run(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError


class LiveFeed(_Feed):
    """The live pipeline of ``ergocap serve`` feeding the controller.

    Parameters
    ----------
    suit, calibration : path
        Suit file and body calibration JSON.
    source : str
        A ``--source`` of ``ergocap serve`` (``replay:…``, ``mvn-udp:…``, ``sim:1`` …).
    buffer : HumanBuffer
    guide : GuidePoint
    worker : str, optional
        Worker to follow (default: the first that sends).
    stop_after_s : float, optional
    """

    def __init__(self, suit: Path, calibration: Path, source: str, buffer: Any, guide: GuidePoint,
                 worker: str | None = None, stop_after_s: float | None = None, height_m: float | None = None) -> None:
        super().__init__(buffer, stop_after_s)
        from .live_link import make_service

        self.service = make_service(suit, source, calibration, height_m)
        self.points = HumanPointMap(self.service.pipeline.point_names, guide)
        self.worker = worker
        self.service.on_frames.append(self._on_frames)

    def _on_frames(self, frames: list[Any]) -> None:
        for f in frames:
            if self.worker is None:
                self.worker = f.worker
            if f.worker != self.worker or getattr(f, "late", False):
                continue
            s = human_sample_from_frame(f, self.points)
            if s is not None:
                self._deliver(s)

    def _run(self) -> None:
        async def main() -> None:
            await self.service.start()
            while not self._stop.is_set() and not self.service.source_done:
                await asyncio.sleep(0.05)
            await self.service.stop()

        try:
            asyncio.run(main())
        except Exception as e:  # reported by the client; the robot side carries on (watchdog)
            self.error = f"{type(e).__name__}: {e}"
            log.exception("live feed failed")


class ApproachFeed(_Feed):
    """The simulated suit of the thesis's test, paced at its rate, through the live pipeline.

    The operator is placed from the handle's position at start (``handle_RCS``): the
    reach aims at the robot's elbow ``elbow_RCS``.
    """

    def __init__(self, buffer: Any, registration: Registration, handle_RCS: np.ndarray,
                 elbow_RCS: np.ndarray, stop_after_s: float | None = None, rate_hz: float = 100.0,
                 script: ApproachScript | None = None) -> None:
        super().__init__(buffer, stop_after_s)
        from .live_link import make_pipeline

        self.suit = SimulatedSuit(script, rate_hz=rate_hz)
        names, rest = self.suit.rest_positions()
        pm = HumanPointMap(names, registration.guide)
        r0 = np.asarray(handle_RCS) - registration.R_RCS_VCS @ pm.points(rest)[4]
        self.suit.aim_at(registration.R_RCS_VCS.T @ (np.asarray(elbow_RCS) - r0))
        self.pipeline = make_pipeline(self.suit.suit(), self.suit.body, self.suit.calibration(), rate_hz)
        self.points = HumanPointMap(self.pipeline.point_names, registration.guide)
        if self.points.guide_idx is None:
            raise ConfigError("the simulated suit has no guiding arm")

    def _run(self) -> None:
        from .live_link import make_packet

        rate = self.suit.rate_hz
        k = 0
        while not self._stop.is_set():
            due = self._t0 + k / rate
            delay = due - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            pkt = make_packet("operator", k / rate, time.monotonic(), self.suit.segments, self.suit.quat(k), k)
            for f in self.pipeline.push(pkt):
                s = human_sample_from_frame(f, self.points)
                if s is not None:
                    self._deliver(s)
            k += 1


class _UdpSink:
    def __init__(self, port: int) -> None:
        self.sender = HumanUdpSender(port)

    def push(self, sample: Any) -> None:
        self.sender.send(sample)


def _feed_main(kind: str, kwargs: dict[str, Any], port: int, ready: Any, done: Any) -> None:
    """Child process: build the feed with a UDP sink, stream until told to stop."""
    sink = _UdpSink(port)
    feed: _Feed
    if kind == "live":
        feed = LiveFeed(buffer=sink, **kwargs)
    else:
        kwargs = dict(kwargs)
        kwargs["registration"] = Registration(**kwargs["registration"])
        feed = ApproachFeed(buffer=sink, **kwargs)
    feed.start()
    ready.set()
    done.wait()
    feed.stop()


class FeedProcess:
    """A :class:`LiveFeed` (``kind="live"``) or :class:`ApproachFeed` (``"approach"``) in a
    child process, sending to ``port`` on 127.0.0.1.

    Parameters
    ----------
    kind : str
    port : int
        The controller's :class:`~ergocap.robot.human_stream.HumanUdpReceiver` port.
    **kwargs
        The feed's parameters (without ``buffer``); for ``"approach"``, ``registration``
        is a dict of :class:`Registration` fields.
    """

    def __init__(self, kind: str, port: int, **kwargs: Any) -> None:
        import multiprocessing as mp

        if kind not in ("live", "approach"):
            raise ConfigError(f"feed kind {kind!r}: expected live or approach")
        ctx = mp.get_context("spawn")  # a clean interpreter: no inherited threads or sockets
        self._ready, self._done = ctx.Event(), ctx.Event()
        self.proc = ctx.Process(target=_feed_main, args=(kind, kwargs, port, self._ready, self._done), daemon=True)
        self.stop_after_s = kwargs.get("stop_after_s")

    def start(self, timeout_s: float = 60.0) -> None:
        """Start the child and wait until it streams (its imports and compiled kernels load first)."""
        self.proc.start()
        if not self._ready.wait(timeout_s):
            self.stop()
            raise ConfigError(f"the human feed process did not start within {timeout_s:g} s")

    def stop(self) -> None:
        self._done.set()
        self.proc.join(timeout=10.0)
        if self.proc.is_alive():
            self.proc.terminate()
