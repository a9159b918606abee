"""Cobot hand guiding with online collision avoidance (thesis chapter 4).

A Franka Emika Panda is guided by a handle on its end effector with the left hand while
the IMU suit tracks the right arm; a null-space torque moves the robot's links away from
the arm without moving the end effector. Modules, one concern each:

- :mod:`.panda` — the Panda of example-robot-data through pinocchio (fingers locked);
- :mod:`.registration` — the human in the robot frame (Eq. 1), translation re-synced
  from the guiding hand;
- :mod:`.distance` — least segment-segment distance, witness points, ``∂w/∂q``;
- :mod:`.nullspace` — Eq. 3-4 (misprint fixed), fast and reference projectors;
- :mod:`.failsafe` — stale / impossible human data ramps ``τ_null`` to zero;
- :mod:`.human_stream` — the 100 Hz stream into the 1 kHz cycle, never blocking;
- :mod:`.controller` — the real-time cycle ``τ_c = τ_task + τ_null``;
- :mod:`.sim` — the thesis's test (4.4) in MuJoCo; :mod:`.franka_client` — libfranka.

Heavy libraries (pinocchio, mujoco, pylibfranka) are imported by the modules that need
them, so ``import ergocap.robot`` stays light.
"""

from .controller import CobotConfig, CobotController, NullSpaceCommand, null_space_command
from .distance import HUMAN_POINTS, HUMAN_SEGMENTS, least_distance, segment_closest_points
from .failsafe import FailSafeConfig, Watchdog
from .human_stream import HumanBuffer, HumanSample, human_sample_from_frame
from .nullspace import NullSpaceParams, sigmoid_gain
from .panda import ROBOT_SEGMENTS, PandaModel
from .registration import GuidePoint, Registration, fit_registration

__all__ = [
    "CobotConfig", "CobotController", "NullSpaceCommand", "null_space_command",
    "HUMAN_POINTS", "HUMAN_SEGMENTS", "least_distance", "segment_closest_points",
    "FailSafeConfig", "Watchdog", "HumanBuffer", "HumanSample", "human_sample_from_frame",
    "NullSpaceParams", "sigmoid_gain", "ROBOT_SEGMENTS", "PandaModel",
    "GuidePoint", "Registration", "fit_registration",
]
