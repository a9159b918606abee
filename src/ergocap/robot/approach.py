"""The simulated suit of the thesis's test (4.4): the right arm reaches for the robot's elbow.

The operator stands still, the left hand on the handle (left shoulder and elbow flexed),
and after a rest moves the right arm from hanging down to pointing at a target (the
robot's elbow point), holds, and lowers it again; min-jerk timing. The motion is made of
segment orientations only, seen through seeded IMU mountings in an ENU earth frame with
a heading, as a real suit would send them: positions come out of the kinematics stage
of the live pipeline, not from this script.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .. import rotations as rot
from ..body.model import BodyModel, build_body_model
from ..calibration.artifact import BodyCalibration, SegmentCalibration
from ..io.suit import Suit
from ..kinematics.motion import build_model, solve

__all__ = ["ApproachScript", "SimulatedSuit", "SUIT_SEGMENTS"]

Array = NDArray[np.float64]

SUIT_SEGMENTS = ("chest", "right_upper_arm", "right_forearm", "right_hand", "left_upper_arm", "left_forearm",
                 "left_hand")


@dataclass(frozen=True)
class ApproachScript:
    """Timing and posture of the test (s, deg)."""

    rest_s: float = 3.0
    reach_s: float = 4.0
    hold_s: float = 2.0
    back_s: float = 3.0
    end_s: float = 2.0
    right_elbow_flexion_deg: float = 15.0
    left_shoulder_flexion_deg: float = 65.0
    left_elbow_flexion_deg: float = 25.0
    height_m: float = 1.70

    @property
    def duration_s(self) -> float:
        return self.rest_s + self.reach_s + self.hold_s + self.back_s + self.end_s

    def reach_fraction(self, t: Array) -> Array:
        """0 at rest, 1 pointing at the target; min-jerk transitions."""
        t = np.asarray(t, dtype=float)

        def mj(x: Array) -> Array:
            x = np.clip(x, 0.0, 1.0)
            return x ** 3 * (10 - 15 * x + 6 * x * x)

        t1 = self.rest_s
        t2 = t1 + self.reach_s + self.hold_s
        return mj((t - t1) / self.reach_s) - mj((t - t2) / self.back_s)


def _align(a: Array, b: Array) -> Array:
    """The shortest rotation taking unit vector a to unit vector b."""
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return rot.identity()
    return rot.from_axis_angle(axis / s, math.atan2(s, float(a @ b)))


class SimulatedSuit:
    """IMU frames of the test, at ``rate_hz``.

    Parameters
    ----------
    script : ApproachScript
    rate_hz : float
    heading_deg : float
        Operator heading in the earth frame (the VCS in ECS).
    seed : int
        Seeds the IMU mountings.
    """

    def __init__(self, script: ApproachScript | None = None, rate_hz: float = 100.0, heading_deg: float = 30.0,
                 seed: int = 3) -> None:
        self.script = script or ApproachScript()
        self.rate_hz = float(rate_hz)
        self.body: BodyModel = build_body_model(SUIT_SEGMENTS, self.script.height_m)
        self.segments = self.body.segments
        rng = np.random.default_rng(seed)
        self.q_TRF_BCS = rot.normalize(rot.from_axis_angle(rng.normal(size=(len(self.segments), 3)),
                                                           rng.uniform(0, np.pi, len(self.segments))))
        self.q_ECS_VCS = rot.from_axis_angle([0.0, 0.0, 1.0], math.radians(heading_deg))
        s = self.script
        self._rest = np.tile(rot.identity(), (len(self.segments), 1))
        i = {n: k for k, n in enumerate(self.segments)}
        self._i = i
        self._rest[i["right_upper_arm"]] = rot.from_axis_angle([1.0, 0.0, 0.0], math.radians(-8.0))  # slight abduction
        self._rest[i["right_forearm"]] = rot.multiply(self._rest[i["right_upper_arm"]],
                                                      rot.from_axis_angle([0.0, 1.0, 0.0], math.radians(-10.0)))
        self._rest[i["right_hand"]] = self._rest[i["right_forearm"]]
        lua = rot.from_axis_angle([0.0, 1.0, 0.0], -math.radians(s.left_shoulder_flexion_deg))
        lfa = rot.multiply(lua, rot.from_axis_angle([0.0, 1.0, 0.0], -math.radians(s.left_elbow_flexion_deg)))
        self._rest[i["left_upper_arm"]] = lua
        self._rest[i["left_forearm"]] = lfa
        self._rest[i["left_hand"]] = lfa
        self._reach = self._rest.copy()
        self._kin = build_model(self.body, self.calibration())
        self.target_VCS: Array | None = None

    # -- what a suit file and a calibration would say -------------------------------------------
    def suit(self) -> Suit:
        return Suit(name="cobot-sim", segments={s: s for s in self.segments}, ecs="ENU", vcs_segment="chest")

    def calibration(self) -> BodyCalibration:
        """The true sensor-to-segment calibration (the mountings and heading used)."""
        return BodyCalibration(self.q_ECS_VCS.copy(),
                               {s: SegmentCalibration(self.q_TRF_BCS[k].copy(), "simulation truth")
                                for k, s in enumerate(self.segments)},
                               vcs={"from": "simulation truth"}, body={"height_m": self.script.height_m})

    # -- motion ------------------------------------------------------------------------------------
    def rest_positions(self) -> tuple[tuple[str, ...], Array]:
        """Point names and VCS positions at rest (the calibration pose of the test)."""
        _, _, pos = solve(self._kin, rot.multiply(rot.multiply(self.q_ECS_VCS, self._rest),
                                                  rot.conjugate(self.q_TRF_BCS))[None])
        return self._kin.point_names, pos[0]

    def aim_at(self, target_VCS: Array) -> None:
        """Point the reach at ``target_VCS`` (the robot's elbow seen in the operator's frame)."""
        names, pos = self.rest_positions()
        sh = pos[list(names).index("right_shoulder")]
        d = np.asarray(target_VCS, dtype=float) - sh
        d /= np.linalg.norm(d)
        i = self._i
        ua = _align(np.array([0.0, 0.0, -1.0]), d)
        fa = rot.multiply(ua, rot.from_axis_angle([0.0, 1.0, 0.0], -math.radians(self.script.right_elbow_flexion_deg)))
        self._reach[i["right_upper_arm"]] = ua
        self._reach[i["right_forearm"]] = fa
        self._reach[i["right_hand"]] = fa
        self.target_VCS = np.asarray(target_VCS, dtype=float)

    def q_VCS_BCS(self, t: float) -> Array:
        """Segment orientations at time ``t`` (K, 4)."""
        f = float(self.script.reach_fraction(t))
        return rot.slerp(self._rest, self._reach, np.full(len(self.segments), f))

    def quat(self, k: int) -> Array:
        """``q_ECS_TRF`` of sample ``k`` (K, 4): what the IMUs report."""
        q = self.q_VCS_BCS(k / self.rate_hz)
        return rot.multiply(rot.multiply(self.q_ECS_VCS, q), rot.conjugate(self.q_TRF_BCS))

    def truth_positions(self, t: float) -> Array:
        """VCS positions of every point at ``t`` (the kinematics of the true orientations)."""
        q = rot.multiply(rot.multiply(self.q_ECS_VCS, self.q_VCS_BCS(t)), rot.conjugate(self.q_TRF_BCS))
        return solve(self._kin, q[None])[2][0]
