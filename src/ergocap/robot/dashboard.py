"""What the dashboard draws of a cobot (thesis Fig. 4, the RViz view): robot, right arm, least distance.

:func:`cobot_view` is a self-contained JSON payload built from a running
:class:`~ergocap.robot.controller.CobotController` (copies, so it may be called from the
service's thread while the robot cycle runs: a torn read is at worst one cycle stale);
``service/dashboard/cobot.js`` draws it (``window.ergocapCobot.onFrame(payload)``). The
service adds it to each dashboard frame as ``"cobot"`` when a cobot is configured.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .distance import HUMAN_POINTS, HUMAN_SEGMENTS
from .panda import ROBOT_SEGMENTS

__all__ = ["cobot_view", "VIEW_FORMAT"]

VIEW_FORMAT = "ergocap.cobot_view/1"


def _pt(p: np.ndarray) -> list[float | None]:
    return [float(x) if math.isfinite(x) else None for x in p]


def cobot_view(controller: Any, q: np.ndarray | None = None) -> dict[str, Any]:
    """The robot base frame scene of the last cycle.

    Parameters
    ----------
    controller : CobotController
    q : numpy.ndarray (7,), optional
        Joint angles to draw the robot at (default: the controller model's last update;
        passing ``q`` updates the model, so only do it outside the robot cycle).

    Returns
    -------
    dict
        ``format``, ``frame`` ("RCS", metres), ``robot_chain`` (base, joint 1-7 origins,
        TCP), ``robot_segments`` (the thesis's two, as index pairs into the chain),
        ``arm`` (right shoulder, elbow, wrist, hand tip), ``least_distance`` (robot and
        human witness points, distance, the segment names), ``gain``, ``alpha``,
        ``tripped``, ``reason``, ``tau_null_Nm``.
    """
    p = controller.panda
    if q is not None:
        p.update(np.asarray(q, dtype=float))
    chain = [[0.0, 0.0, 0.0]] + [_pt(p.origins[j]) for j in range(1, 8)] + [_pt(p.ee_position)]
    i, j = controller.robot_segment, controller.human_segment
    d = controller.distance_m
    least = None
    if i >= 0 and math.isfinite(d):
        least = {"robot_point": _pt(controller.robot_point.copy()), "human_point": _pt(controller.human_point.copy()),
                 "distance_m": float(d), "robot_segment": ROBOT_SEGMENTS[i][0], "human_segment": HUMAN_SEGMENTS[j]}
    wd = controller.watchdog
    return {
        "format": VIEW_FORMAT,
        "frame": "RCS",
        "robot_chain": chain,
        "robot_segments": [[a, b] for _, a, b in ROBOT_SEGMENTS],  # chain index = joint number
        "arm_points": list(HUMAN_POINTS),
        "arm": [_pt(x) for x in controller.arm_RCS.copy()],
        "least_distance": least,
        "gain": float(controller.gain) if math.isfinite(controller.gain) else None,
        "alpha": float(controller.alpha),
        "tripped": bool(wd.tripped),
        "reason": wd.reason,
        "tau_null_Nm": _pt(controller.tau_null.copy()),
    }
