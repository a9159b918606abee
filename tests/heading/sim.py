"""Simulated multi-IMU chains with known truth for the heading stage.

A right arm (chest, upper arm, forearm, hand) or a leg moves through smooth joint
rotations (``tests/simulate.py``'s ``posture``); every sensor is strapped on with a random
mounting ``q_TRF_BCS``; its fusion reports in its own earth frame, turned about the
vertical by a known offset against the common one; its magnetometer reads the room's
field (dip 65°) through a known hard-iron offset, with noise; magnetic disturbances
(a local field turned and weakened) can be injected per sensor and time window.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ergocap import rotations as rot
from ergocap.io import Recording, Suit
from tests.simulate import posture

RATE_HZ = 100.0
DIP = np.radians(65.0)
FIELD_ENU = 0.95 * np.array([0.0, np.cos(DIP), -np.sin(DIP)])  # north = +y, pointing down
ARM = ("chest", "right_upper_arm", "right_forearm", "right_hand")
LEG = ("pelvis", "right_thigh", "right_shank")


@dataclass
class SimChain:
    recording: Recording
    suit: Suit
    offsets_deg: dict[str, float]  # heading of each sensor's fusion frame in the common (reference) frame
    q_true: np.ndarray  # (N, S, 4) q_common_TRF
    q_TRF_BCS: dict[str, np.ndarray]
    hard_iron: dict[str, np.ndarray]
    disturbed: dict[str, tuple[float, float]] = field(default_factory=dict)


def _joint_rotations(t: np.ndarray, rng: np.random.Generator, segments: tuple[str, ...], amp: float) -> dict[str, np.ndarray]:
    """Smooth, multi-axis joint rotations (rad) per segment: a few sinusoids per axis."""
    out = {}
    for s in segments:
        rv = np.zeros((len(t), 3))
        for k in range(3):
            for f in rng.uniform(0.1, 0.6, 2):
                rv[:, k] += amp * rng.uniform(0.2, 1.0) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
        if s in ("chest", "pelvis"):
            rv *= 0.15  # the trunk sways, it does not swing
        out[s] = rot.from_rotvec(rv)
    return out


def simulate_chain(
    seed: int = 0,
    duration_s: float = 30.0,
    segments: tuple[str, ...] = ARM,
    offsets_deg: dict[str, float] | None = None,
    hard_iron: dict[str, np.ndarray] | None = None,
    disturb: dict[str, tuple[float, float, float, float]] | None = None,
    rest_s: float = 2.0,
    amp: float = 0.9,
    noise: float = 0.01,
    with_mag: bool = True,
    hinge: bool = False,
    two_dof: bool = False,
) -> SimChain:
    """A chain of IMUs with known per-sensor heading offsets.

    Parameters
    ----------
    offsets_deg : dict
        Per segment, the heading of its fusion frame in the common frame (the reference
        segment, the first, has 0 unless given).
    hard_iron : dict
        Per segment, the magnetometer's sensor-fixed offset (field units).
    disturb : dict
        Per segment ``(t0_s, t1_s, turn_deg, scale)``: the local field is turned about the
        vertical by ``turn_deg`` and scaled by ``scale`` between ``t0_s`` and ``t1_s``.
    rest_s : float
        Still seconds at the start (a rest pose).
    hinge : bool
        Joints below the root rotate about their medio-lateral axis only (knee-like).
    two_dof : bool
        The elbow is flexion about the upper arm's y then pronation about the forearm's z,
        the wrist flexion about the forearm's x then deviation about the hand's y (the
        2-DoF joints of ``ergocap.heading.constraints``).
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * RATE_HZ))
    t = np.arange(n) / RATE_HZ
    ramp = np.clip((t - rest_s) / 1.0, 0.0, 1.0)[:, None]  # start still, then move
    rots = _joint_rotations(t, rng, segments, amp)
    for s in rots:
        rv = rot.as_rotvec(rots[s]) * ramp
        if hinge and s not in ("chest", "pelvis"):
            rv[:, [0, 2]] = 0.0
            rv[:, 1] = np.abs(rv[:, 1]) * -1.0  # flexion one way
        rots[s] = rot.from_rotvec(rv)
    if two_dof:
        def wave(f, a, ph):
            return a * np.sin(2 * np.pi * f * t + ph) * ramp[:, 0]
        e = {"right_forearm": ((0, 1.0, 0), (0, 0, 1.0)), "right_hand": ((1.0, 0, 0), (0, 1.0, 0))}
        for s, (ax1, ax2) in e.items():
            if s in rots:
                a1 = wave(rng.uniform(0.15, 0.4), 0.9, rng.uniform(0, 6.3)) - (0.6 if s == "right_forearm" else 0.0)
                a2 = wave(rng.uniform(0.15, 0.4), 0.6, rng.uniform(0, 6.3))
                rots[s] = rot.multiply(rot.from_axis_angle(ax1, a1), rot.from_axis_angle(ax2, a2))
    # The chest turns about the vertical as a whole too (a worker turning).
    yaw = 0.8 * np.sin(2 * np.pi * 0.05 * t) * ramp[:, 0]
    root = rot.multiply(rot.from_axis_angle([0.0, 0.0, 1.0], yaw), rots[segments[0]])
    rots[segments[0]] = root
    q_E_BCS = np.stack([posture(segments, {s: rots[s][i] for s in segments}) for i in range(n)])
    q_TRF_BCS = {s: rot.normalize(rng.normal(size=4)) for s in segments}
    q_true = rot.multiply(q_E_BCS, rot.conjugate(np.stack([q_TRF_BCS[s] for s in segments])))
    offs = {s: 0.0 for s in segments}
    offs.update(offsets_deg or {})
    hi = {s: np.zeros(3) for s in segments}
    hi.update(hard_iron or {})
    # Each fusion reports in its own frame: q_ECSs_TRF = Rz(-offset) ⊗ q_common_TRF.
    rep = np.stack([rot.multiply(rot.from_axis_angle([0.0, 0.0, 1.0], -np.radians(offs[s])), q_true[:, j])
                    for j, s in enumerate(segments)], axis=1)
    # Body rates (rad/s, TRF) from the true orientations, plus noise.
    gyr = np.zeros((n, len(segments), 3))
    for j in range(len(segments)):
        w = rot.angular_velocity_body(q_true[:, j], 1.0 / RATE_HZ)
        gyr[: len(w), j] = w
        gyr[len(w):, j] = w[-1]
    gyr += rng.normal(0, 0.003, gyr.shape)
    mag = None
    if with_mag:
        mag = np.zeros((n, len(segments), 3))
        for j, s in enumerate(segments):
            F = np.broadcast_to(FIELD_ENU, (n, 3)).copy()
            if disturb and s in disturb:
                t0, t1, turn, scale = disturb[s]
                m = (t >= t0) & (t <= t1)
                F[m] = scale * rot.rotate(rot.from_axis_angle([0.0, 0.0, 1.0], np.radians(turn)), FIELD_ENU)
            mag[:, j] = rot.rotate(rot.conjugate(q_true[:, j]), F) + hi[s] + rng.normal(0, noise, (n, 3))
    rec = Recording(t, tuple(f"dev{j}" for j in range(len(segments))), rep, RATE_HZ, gyr=gyr, mag=mag,
                    source={"ecs": "ENU", "mag_unit": "a.u.", "path": f"simulated chain {seed}"})
    suit = Suit(name="sim", segments={s: f"dev{j}" for j, s in enumerate(segments)}, ecs="ENU", vcs_segment=segments[0],
                vcs_forward_axis=rot.rotate(q_TRF_BCS[segments[0]], [1.0, 0.0, 0.0]))
    return SimChain(rec, suit, offs, q_true, q_TRF_BCS, hi, {s: v[:2] for s, v in (disturb or {}).items()})


def heading_error_deg(q: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Per sample and sensor: heading of ``q ⊗ q_true*`` (how far the output frame is turned), degrees."""
    d = rot.multiply(q, rot.conjugate(q_true))
    return np.degrees(np.angle(np.exp(2j * np.arctan2(d[..., 3], d[..., 0]))))
