"""A simulated 17-IMU suit: plausible smooth work-like motion at an exact 100 Hz.

The motion is a sum of slow sinusoids per joint (trunk bending, reaching, lifting,
squatting), composed down the body tree as in the thesis's 17-segment model, seen
through a fixed, seeded sensor mounting ``q_TRF_BCS`` per segment, in an ENU earth
frame with a fixed subject heading. Accelerometers read gravity (specific force) plus a
little noise in the sensor frame; gyroscopes the body-frame angular velocity.

The motion repeats with a period of :data:`PERIOD_S` seconds and is precomputed once
(``(period·rate, 17, 4)``), so a frame costs an index, not quaternion algebra: fifty
simulated suits at 100 Hz cost almost nothing.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from typing import AsyncIterator, Callable

import numpy as np
from numpy.typing import NDArray

from ... import rotations as rot
from ...body.model import FULL_SUIT, SEGMENTS
from ..types import SensorPacket, SourceStats

__all__ = ["SimSuit", "SimSource", "PERIOD_S", "sim_suit_definition", "GRAVITY"]

PERIOD_S = 20.0
GRAVITY = 9.80665

# Joint motion: segment -> list of (axis in the parent BCS, amplitude deg, offset deg, period divisor, phase)
# Periods are PERIOD_S / k so that the whole motion is periodic with PERIOD_S.
_JOINTS: dict[str, list[tuple[tuple[float, float, float], float, float, int, float]]] = {
    "chest": [((0, 1, 0), 22.0, 18.0, 2, 0.0), ((1, 0, 0), 6.0, 0.0, 3, 1.0), ((0, 0, 1), 12.0, 0.0, 4, 0.5)],
    "head": [((0, 1, 0), 12.0, 8.0, 3, 0.3), ((0, 0, 1), 20.0, 0.0, 2, 1.2)],
    "pelvis": [((0, 1, 0), 10.0, 5.0, 2, 0.0)],
    **{
        f"{s}_{part}": v
        for s, sign, ph in (("right", 1.0, 0.0), ("left", -1.0, np.pi))
        for part, v in {
            "shoulder": [((1, 0, 0), 4.0 * sign, 0.0, 4, ph)],
            "upper_arm": [((0, 1, 0), -40.0, -45.0, 4, ph), ((1, 0, 0), -15.0 * sign, -20.0 * sign, 5, ph + 0.4)],
            "forearm": [((0, 1, 0), -35.0, -55.0, 4, ph + 0.8)],
            "hand": [((0, 1, 0), 15.0, 0.0, 5, ph), ((1, 0, 0), 8.0, 0.0, 10, ph)],
            "thigh": [((0, 1, 0), -20.0, -20.0, 2, 0.0)],
            "shank": [((0, 1, 0), 25.0, 25.0, 2, 0.0)],
            "foot": [((0, 1, 0), -6.0, -6.0, 2, 0.0)],
        }.items()
    },
}


def sim_suit_definition() -> dict[str, str]:
    """Segment → sensor id map of the simulated suit (ids are the segment names)."""
    return {s: s for s in FULL_SUIT}


@dataclass
class SimSuit:
    """Precomputed one-period motion of a simulated suit.

    Attributes
    ----------
    rate_hz : float
    sensors : tuple of str
        The 17 segment names of :data:`ergocap.body.model.FULL_SUIT`.
    quat : numpy.ndarray, shape (M, 17, 4)
        ``q_ECS_TRF`` over one period (ENU earth frame).
    acc, gyr : numpy.ndarray, shape (M, 17, 3)
        Specific force (m/s²) and angular velocity (rad/s) in TRF.
    q_TRF_BCS : numpy.ndarray, shape (17, 4)
        The sensor mounting (truth for calibration tests).
    q_ECS_BCS : numpy.ndarray, shape (M, 17, 4)
        Segment orientations (truth).
    """

    rate_hz: float
    sensors: tuple[str, ...]
    quat: NDArray[np.float64]
    acc: NDArray[np.float64]
    gyr: NDArray[np.float64]
    q_TRF_BCS: NDArray[np.float64]
    q_ECS_BCS: NDArray[np.float64]

    @classmethod
    def build(cls, rate_hz: float = 100.0, seed: int = 7, heading_deg: float = 30.0, noise: float = 0.02) -> "SimSuit":
        """Precompute the motion.

        Parameters
        ----------
        rate_hz : float
        seed : int
            Seeds the sensor mounting and the accelerometer noise.
        heading_deg : float
            Subject heading in the earth frame (about up).
        noise : float
            Accelerometer noise standard deviation (m/s²).
        """
        rng = np.random.default_rng(seed)
        m = int(round(PERIOD_S * rate_hz))
        t = np.arange(m) / rate_hz
        segs = FULL_SUIT
        q_ECS_VCS = rot.from_axis_angle([0.0, 0.0, 1.0], np.deg2rad(heading_deg))
        world: dict[str, NDArray[np.float64]] = {}
        for s in SEGMENTS:  # tree order: parents first
            q = np.tile(rot.identity(), (m, 1))
            for axis, amp, off, k, ph in _JOINTS.get(s, []):
                ang = np.deg2rad(off + amp * np.sin(2 * np.pi * k * t / PERIOD_S + ph))
                q = rot.multiply(q, rot.from_axis_angle(np.asarray(axis, float), ang))
            p = SEGMENTS[s].parent
            base = world[p] if p is not None else np.broadcast_to(q_ECS_VCS, (m, 4))
            world[s] = rot.multiply(base, q)
        q_ECS_BCS = np.stack([world[s] for s in segs], 1)
        # Sensor mounting: segment axes permuted / tilted as a strapped IMU would sit.
        q_TRF_BCS = rot.normalize(rot.multiply(
            rot.from_axis_angle(rng.normal(size=(len(segs), 3)), rng.uniform(0, np.pi, len(segs))),
            rot.identity()))
        q_ECS_TRF = rot.multiply(q_ECS_BCS, rot.conjugate(q_TRF_BCS)[None])  # no sign canonicalisation: keeps q continuous
        g_ECS = np.array([0.0, 0.0, GRAVITY])
        acc = rot.rotate(rot.conjugate(q_ECS_TRF), np.broadcast_to(g_ECS, q_ECS_TRF.shape[:-1] + (3,)))
        acc = acc + rng.normal(scale=noise, size=acc.shape)
        # Angular velocity in TRF from consecutive samples (periodic, so wrap around).
        dq = rot.multiply(rot.conjugate(q_ECS_TRF), np.roll(q_ECS_TRF, -1, axis=0))
        gyr = rot.as_rotvec(dq) * rate_hz
        return cls(rate_hz, tuple(segs), q_ECS_TRF, acc, gyr, q_TRF_BCS, q_ECS_BCS)

    def frame(self, k: int, offset: int = 0) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(quat, acc, gyr)`` of sample ``k`` (copies; the caller may modify them)."""
        i = (k + offset) % self.quat.shape[0]
        return self.quat[i].copy(), self.acc[i].copy(), self.gyr[i].copy()


_SUITS: dict[tuple[float, int], SimSuit] = {}


def _suit(rate_hz: float, seed: int) -> SimSuit:
    key = (float(rate_hz), int(seed))
    if key not in _SUITS:
        _SUITS[key] = SimSuit.build(rate_hz, seed)
    return _SUITS[key]


class SimSource:
    """Simulated suits as a :class:`~ergocap.live.types.Source`, paced at an exact rate.

    Frames are scheduled on absolute deadlines ``t0 + k / rate_hz`` of the loop clock, so
    the rate does not drift whatever the consumer costs (a late frame is sent at once and
    the next deadline is unchanged).

    Parameters
    ----------
    n_workers : int
        Number of suits; worker ids ``sim0``, ``sim1`` …, each phase-shifted.
    rate_hz : float
    duration_s : float, optional
        Stop after this many seconds of samples (``None``: until closed).
    realtime : bool
        Pace on the clock; False yields as fast as the consumer takes them.
    seed : int
    transform : callable, optional
        Applied to each packet before it is yielded (returns a list: zero, one or more
        packets); used by :class:`~ergocap.live.sources.faults.FaultInjector`.
    """

    def __init__(
        self,
        n_workers: int = 1,
        rate_hz: float = 100.0,
        duration_s: float | None = None,
        realtime: bool = True,
        seed: int = 7,
        transform: Callable[[SensorPacket], list[SensorPacket]] | None = None,
    ) -> None:
        if n_workers < 1:
            raise ValueError(f"n_workers must be >= 1, got {n_workers}")
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        self.stats = SourceStats()
        self.n_workers = int(n_workers)
        self.rate_hz = float(rate_hz)
        self.duration_s = duration_s
        self.realtime = realtime
        self.suit = _suit(rate_hz, seed)
        self.workers = tuple(f"sim{i}" for i in range(self.n_workers))
        self._transform = transform
        self._closed = False
        self.sent = 0

    def make_packet(self, worker_index: int, k: int, arrival_s: float) -> SensorPacket:
        """Packet of sample ``k`` of one worker (also used by the network senders)."""
        q, a, g = self.suit.frame(k, offset=worker_index * 137)
        return SensorPacket(
            worker=self.workers[worker_index], sample_time_s=k / self.rate_hz, arrival_time_s=arrival_s,
            sensors=self.suit.sensors, quat=q, counter=k, acc=a, gyr=g,
        )

    async def packets(self) -> AsyncIterator[SensorPacket]:
        """Yield one packet per worker per sample, on schedule.

        Yields
        ------
        SensorPacket
        """
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        n_total = None if self.duration_s is None else int(round(self.duration_s * self.rate_hz))
        k = 0
        while not self._closed and (n_total is None or k < n_total):
            if self.realtime:
                delay = t0 + k / self.rate_hz - loop.time()
                if delay > 0:
                    await asyncio.sleep(delay)
                if self._closed:
                    return
            now = time.monotonic()
            for w in range(self.n_workers):
                pkt = self.make_packet(w, k, now)
                self.stats.received += 1
                self.sent += 1
                out = self._transform(pkt) if self._transform is not None else [pkt]
                for p in out:
                    yield p
            if not self.realtime and k % 64 == 63:
                await asyncio.sleep(0)  # let others run when unpaced
            k += 1

    async def close(self) -> None:
        """Stop producing."""
        self._closed = True
