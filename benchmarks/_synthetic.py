"""A cheap, smooth, plausible synthetic IMU suit: any subset of the 17 segments, any length, in chunks.

Model (all closed-form in time, so any chunk can be generated on its own and memory
stays bounded by the chunk):

- every joint rotation ``q_BCSp_BCSc(t) = exp(r(t))`` with ``r(t)`` a sum of three
  sinusoids per axis (0.05-1.2 Hz, random phases, amplitudes of a few tens of degrees,
  larger about the flexion axis);
- the pelvis turns slowly about the vertical (heading wandering ±60° over minutes) and
  tilts a few degrees;
- segment orientations compose down the tree: ``q_VCS_BCSc = q_VCS_BCSp ⊗ q_BCSp_BCSc``;
- every IMU sits on its segment with a fixed random mounting ``q_BCS_TRF`` (the pelvis
  IMU with a case axis forward, as a suit file declares), and the fusion's earth frame
  has a random heading: ``q_ECS_TRF = q_ECS_VCS ⊗ q_VCS_BCS ⊗ q_BCS_TRF``;
- the first ``still_s`` seconds are the N-pose (every ``q_VCS_BCS`` = identity, plus
  0.2° of sensor noise) and the motion fades in over 2 s after it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from ergocap.body.model import FULL_SUIT, SEGMENTS
from ergocap.io.recording import Recording
from ergocap.io.suit import Suit
from ergocap.rotations import conjugate, from_axis_angle, from_rotvec, multiply, normalize, rotate

_K = 3  # sinusoids per joint axis


@dataclass
class SyntheticSuit:
    """Parameters of one synthetic subject and suit (deterministic from ``seed``)."""

    segments: tuple[str, ...] = FULL_SUIT
    rate_hz: float = 100.0
    still_s: float = 5.0
    seed: int = 0
    noise_deg: float = 0.2
    _p: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        rng = np.random.default_rng(self.seed)
        S = len(self.segments)
        # Joint motion: frequency, phase, amplitude (rad) per segment, axis, harmonic.
        freq = rng.uniform(0.05, 1.2, (S, 3, _K))
        phase = rng.uniform(0, 2 * np.pi, (S, 3, _K))
        amp = rng.uniform(0.03, 0.15, (S, 3, _K))
        amp[:, 1, :] *= 2.5  # the flexion axis (y, mediolateral) moves most
        root = [i for i, s in enumerate(self.segments) if SEGMENTS[s].parent not in self.segments]
        for i in root:  # the root: small tilts; heading handled separately
            amp[i] *= 0.3
        self._p = dict(freq=freq, phase=phase, amp=amp)
        # Fixed mountings: random for every IMU, the VCS IMU with a case axis anterior.
        mount = normalize(rng.normal(size=(S, 4)))
        vseg = "pelvis" if "pelvis" in self.segments else self.segments[0]
        j = self.segments.index(vseg)
        mount[j] = from_axis_angle([0.0, 0.0, 1.0], rng.choice([0.0, 0.5, 1.0, 1.5]) * np.pi)  # x, y, -x or -y forward
        self._p["mount"] = mount  # q_BCS_TRF
        self._p["ecs_yaw"] = rng.uniform(-np.pi, np.pi)
        self._p["heading"] = (rng.uniform(0.002, 0.01, 3), rng.uniform(0, 2 * np.pi, 3))
        # Parent index within the suit (nearest present ancestor), -1 for the root.
        par = []
        for s in self.segments:
            p = SEGMENTS[s].parent
            while p is not None and p not in self.segments:
                p = SEGMENTS[p].parent
            par.append(self.segments.index(p) if p is not None else -1)
        self._p["parent"] = par
        self._p["vcs_segment"] = vseg
        self._rng_noise = np.random.default_rng(self.seed + 1)

    @property
    def sensor_ids(self) -> tuple[str, ...]:
        return tuple(f"imu_{s}" for s in self.segments)

    def suit(self) -> Suit:
        """The suit file this synthetic subject wears (sensor ids ``imu_<segment>``)."""
        vseg = self._p["vcs_segment"]
        j = self.segments.index(vseg)
        fwd = rotate(conjugate(self._p["mount"][j]), np.array([1.0, 0.0, 0.0]))  # BCS x in TRF
        fwd = np.round(fwd, 12)
        return Suit(name="synthetic", segments={s: i for s, i in zip(self.segments, self.sensor_ids)},
                    ecs="ENU", vcs_segment=vseg, vcs_forward_axis=fwd)

    def truth(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``q_VCS_BCS`` (N, S, 4) and joint rotations ``q_BCSp_BCSc`` (N, S, 4; root: in VCS) at times ``t``."""
        p = self._p
        t = np.asarray(t, dtype=float)
        fade = np.clip((t - self.still_s) / 2.0, 0.0, 1.0)
        fade = fade * fade * (3 - 2 * fade)  # smoothstep
        arg = 2 * np.pi * p["freq"][None] * t[:, None, None, None] + p["phase"][None]
        rv = (p["amp"][None] * np.sin(arg)).sum(-1) * fade[:, None, None]  # (N, S, 3)
        joint = from_rotvec(rv)
        f, ph = p["heading"]
        yaw = (1.0 * np.sin(2 * np.pi * f[None] * t[:, None] + ph[None])).sum(-1) * 0.35 * fade
        seg = np.empty_like(joint)
        for i, pi in enumerate(p["parent"]):
            if pi < 0:
                seg[:, i] = multiply(from_axis_angle([0.0, 0.0, 1.0], yaw), joint[:, i])
            else:
                seg[:, i] = multiply(seg[:, pi], joint[:, i])
        return seg, joint

    def imu(self, t: np.ndarray) -> np.ndarray:
        """``q_ECS_TRF`` (N, S, 4) at times ``t``, with sensor noise."""
        seg, _ = self.truth(t)
        q_ECS_VCS = from_axis_angle([0.0, 0.0, 1.0], self._p["ecs_yaw"])
        q = multiply(multiply(q_ECS_VCS, seg), self._p["mount"][None])
        if self.noise_deg > 0:
            n = self._rng_noise.normal(scale=np.radians(self.noise_deg) / np.sqrt(3), size=q.shape[:-1] + (3,))
            q = multiply(q, from_rotvec(n))
        return q

    def recording(self, t0_s: float, n: int) -> Recording:
        """``n`` samples from ``t0_s`` as a :class:`Recording`."""
        t = t0_s + np.arange(n) / self.rate_hz
        return Recording(time_s=t, sensor_ids=self.sensor_ids, quat=self.imu(t), rate_hz=self.rate_hz,
                         source={"format": "synthetic", "ecs": "ENU"})

    def chunks(self, duration_s: float, chunk_s: float = 60.0) -> Iterator[Recording]:
        """Consecutive recordings covering ``[0, duration_s)``, ``chunk_s`` long each."""
        total = int(round(duration_s * self.rate_hz))
        step = int(round(chunk_s * self.rate_hz))
        for a in range(0, total, step):
            yield self.recording(a / self.rate_hz, min(step, total - a))
