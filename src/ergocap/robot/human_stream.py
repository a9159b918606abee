"""The 100 Hz human stream into the 1 kHz robot cycle: samples, a lock-free buffer, a local socket.

The robot side never blocks on the human side. The live pipeline (same process, or
another one on this machine through :class:`HumanUdpSender`) publishes
:class:`HumanSample` objects; the controller reads the newest one every cycle from a
:class:`HumanBuffer`, whose state is one immutable tuple swapped by reference (atomic in
CPython), so a reader never sees half an update and never waits for a lock. The buffer
keeps the newest two samples; the controller holds the newest or interpolates between
the two, and tracks the age on its own clock.

:func:`human_sample_from_frame` is the one place that reads the live pipeline's
``FrameResult`` (``counter``, ``sample_time_s``, ``arrival_time_s``, ``positions_m``), by
attribute and through point names only, so a reorganised live package needs at most a
change here.
"""

from __future__ import annotations

import socket
import struct
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from .distance import HUMAN_POINTS
from .registration import GuidePoint

__all__ = ["HumanSample", "HumanPointMap", "HumanBuffer", "HumanUdpSender", "HumanUdpReceiver",
           "human_sample_from_frame", "BODY_POINT_OF", "WIRE_SIZE", "STREAM_POINTS"]

Array = NDArray[np.float64]

#: The body-model point behind each right-arm point of the thesis (the hand segment ends at the fingertip).
BODY_POINT_OF = {"right_shoulder": "right_shoulder", "right_elbow": "right_elbow", "right_wrist": "right_wrist",
                 "right_hand": "right_fingertip"}
#: Rows of ``HumanSample.points_VCS``: the four right-arm points, then the guiding-hand grasp point.
STREAM_POINTS = HUMAN_POINTS + ("guide",)

_WIRE = struct.Struct("<4sB3xqdd15d")  # magic, version, counter, sample time, arrival time, 5 points
_MAGIC = b"ECHS"
WIRE_SIZE = _WIRE.size


@dataclass(frozen=True, slots=True)
class HumanSample:
    """One human frame as the controller needs it.

    Attributes
    ----------
    counter : int
        Frame counter of the suit stream.
    sample_time_s : float
        Sender time stamp.
    arrival_s : float
        ``time.monotonic()`` when the suit frame reached this machine (the pipeline's
        arrival stamp): the controller's age of the data is ``now − arrival_s``.
    points_VCS : numpy.ndarray, shape (5, 3)
        Right shoulder, elbow, wrist, hand tip and the guiding-hand grasp point, in VCS (m);
        NaN where the kinematics had a gap.
    """

    counter: int
    sample_time_s: float
    arrival_s: float
    points_VCS: Array

    def to_bytes(self) -> bytes:
        """The local-socket datagram (152 bytes, little endian)."""
        return _WIRE.pack(_MAGIC, 1, int(self.counter), float(self.sample_time_s), float(self.arrival_s),
                          *self.points_VCS.reshape(15).tolist())

    @classmethod
    def from_bytes(cls, data: bytes) -> "HumanSample":
        """Parse a datagram.

        Raises
        ------
        ValueError
            On a wrong size, magic or version.
        """
        if len(data) != WIRE_SIZE:
            raise ValueError(f"human sample datagram of {len(data)} bytes; expected {WIRE_SIZE}")
        magic, version, counter, t, arr, *pts = _WIRE.unpack(data)
        if magic != _MAGIC or version != 1:
            raise ValueError(f"human sample datagram: magic {magic!r} version {version}; expected {_MAGIC!r} 1")
        p = np.array(pts).reshape(5, 3)
        p.setflags(write=False)
        return cls(counter, t, arr, p)


class HumanPointMap:
    """Indices of the stream's points in a live pipeline's ``point_names``.

    Parameters
    ----------
    point_names : sequence of str
        The pipeline's (kinematics model's) output point names.
    guide : GuidePoint

    Raises
    ------
    ConfigError
        If the body has no right arm points (the suit lacks the right arm).
    """

    def __init__(self, point_names: Sequence[str], guide: GuidePoint | None = None) -> None:
        names = list(point_names)
        missing = [BODY_POINT_OF[p] for p in HUMAN_POINTS if BODY_POINT_OF[p] not in names]
        if missing:
            raise ConfigError(f"the suit's body has no points {missing}: the cobot stage needs the right arm "
                              "(chest, right upper arm, forearm and hand IMUs)")
        self.arm = np.array([names.index(BODY_POINT_OF[p]) for p in HUMAN_POINTS])
        self.guide = guide or GuidePoint()
        g = self.guide
        #: None when the body has no guiding arm: the registration must then be a fixed one.
        self.guide_idx: tuple[int, int] | None = ((names.index(g.start), names.index(g.end))
                                                   if g.start in names and g.end in names else None)

    def points(self, positions_m: Array) -> Array:
        """The (5, 3) stream rows from a frame's (P, 3) positions."""
        out = np.empty((5, 3))
        out[:4] = positions_m[self.arm]
        if self.guide_idx is None:
            out[4] = np.nan
        else:
            a, b = positions_m[self.guide_idx[0]], positions_m[self.guide_idx[1]]
            out[4] = a + self.guide.fraction * (b - a)
        return out


def human_sample_from_frame(frame: Any, points: HumanPointMap) -> HumanSample | None:
    """The controller's view of one live-pipeline frame (None while the worker is uncalibrated).

    Parameters
    ----------
    frame : ergocap.live FrameResult
        Read by attribute only: ``counter``, ``sample_time_s``, ``arrival_time_s``, ``positions_m``.
    points : HumanPointMap
    """
    pos = getattr(frame, "positions_m", None)
    if pos is None:
        return None
    p = points.points(np.asarray(pos, dtype=float))
    p.setflags(write=False)
    return HumanSample(int(frame.counter), float(frame.sample_time_s), float(frame.arrival_time_s), p)


class HumanBuffer:
    """The newest human samples, written by the stream, read by the robot cycle without locks.

    The state is the tuple ``(newest, previous)``, replaced whole by :meth:`push`: a reader
    (:attr:`state`) gets both or neither, and never waits.
    """

    def __init__(self) -> None:
        self.state: tuple[HumanSample | None, HumanSample | None] = (None, None)
        self.pushed = 0
        self.dropped_old = 0

    def push(self, sample: HumanSample) -> None:
        """Publish a sample (any thread). Older or repeated samples are dropped."""
        newest = self.state[0]
        if newest is not None and sample.sample_time_s <= newest.sample_time_s and sample.counter <= newest.counter:
            self.dropped_old += 1
            return
        self.state = (sample, newest)  # one reference swap
        self.pushed += 1

    def reset(self) -> None:
        self.state = (None, None)

    @property
    def newest(self) -> HumanSample | None:
        return self.state[0]


class HumanUdpSender:
    """Publish samples to a controller in another process of this machine (loopback UDP)."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.addr = (host, int(port))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sent = 0

    def send(self, sample: HumanSample) -> None:
        self.sock.sendto(sample.to_bytes(), self.addr)
        self.sent += 1

    def close(self) -> None:
        self.sock.close()


class HumanUdpReceiver:
    """The controller end of the local socket: a non-blocking poll, once per robot cycle.

    Parameters
    ----------
    port : int
        UDP port to bind (0: any free port; see :attr:`port`).
    host : str
        Address to bind: loopback unless told otherwise.
    """

    def __init__(self, port: int = 0, host: str = "127.0.0.1") -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, int(port)))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.received = 0
        self.malformed = 0

    def poll(self, buffer: HumanBuffer, now: float) -> int:
        """Move every waiting datagram into ``buffer``; never blocks. Returns how many arrived."""
        n = 0
        while True:
            try:
                data = self.sock.recv(WIRE_SIZE + 1)
            except (BlockingIOError, InterruptedError):
                return n
            try:
                s = HumanSample.from_bytes(data)
            except ValueError:
                self.malformed += 1
                continue
            if not (now - 10.0 < s.arrival_s <= now + 1e-3):  # not this machine's clock: stamp it here
                s = HumanSample(s.counter, s.sample_time_s, now, s.points_VCS)
            buffer.push(s)
            self.received += 1
            n += 1

    def close(self) -> None:
        self.sock.close()
