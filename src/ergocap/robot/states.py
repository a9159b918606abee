"""``ergocap cobot nullspace``: robot states and arm poses in, Eq. 3-4 out (JSON).

Input: a JSON list of ``{"q": [7 rad], "human_rcs_m": {"right_shoulder": [x, y, z],
"right_elbow": …, "right_wrist": …, "right_hand": …}, "params": {"h", "s", "w_mid"}}``
(``params`` optional, ``projector`` too). Output, in the same order: ``distance_m``,
``gain``, ``grad_w_q``, ``tau_nullspace_Nm``, ``robot_point_m``, ``human_point_m``,
``robot_segment``, ``human_segment``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..io.files import read_json_file
from .distance import HUMAN_POINTS
from .nullspace import NullSpaceParams

__all__ = ["RobotState", "read_states", "parse_states", "evaluate_states"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RobotState:
    """One entry of a states file."""

    q: Array
    arm_RCS: Array
    params: NullSpaceParams


def _numbers(v: Any, n: int, where: str) -> Array:
    if (not isinstance(v, list) or len(v) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
        raise InputError(f"{where}: expected a list of {n} finite numbers, got {v!r}"[:300])
    return np.array(v, dtype=float)


def parse_states(data: Any, where: str = "states", projector: str | None = None) -> list[RobotState]:
    """Validate a decoded states document.

    Raises
    ------
    InputError
        Naming the entry and the field that is wrong.
    """
    if not isinstance(data, list):
        raise InputError(f"{where}: expected a JSON list of states, got {type(data).__name__}")
    out = []
    for i, st in enumerate(data):
        at = f"{where}[{i}]"
        if not isinstance(st, dict):
            raise InputError(f"{at}: expected an object with q and human_rcs_m")
        unknown = set(st) - {"q", "human_rcs_m", "params"}
        if unknown:
            raise InputError(f"{at}: unknown keys {sorted(unknown)}; expected q, human_rcs_m, params")
        if "q" not in st or "human_rcs_m" not in st:
            raise InputError(f"{at}: needs q (7 joint angles, rad) and human_rcs_m (right-arm points, m)")
        q = _numbers(st["q"], 7, f"{at}.q")
        h = st["human_rcs_m"]
        if not isinstance(h, dict):
            raise InputError(f"{at}.human_rcs_m: expected an object with {list(HUMAN_POINTS)}")
        missing = [p for p in HUMAN_POINTS if p not in h]
        if missing:
            raise InputError(f"{at}.human_rcs_m: missing {missing}; expected {list(HUMAN_POINTS)}")
        arm = np.stack([_numbers(h[p], 3, f"{at}.human_rcs_m.{p}") for p in HUMAN_POINTS])
        raw = dict(st.get("params") or {})
        if projector is not None:
            raw.setdefault("projector", projector)
        try:
            params = NullSpaceParams.from_dict(raw, f"{at}.params")
        except ValueError as e:
            raise InputError(str(e)) from None
        out.append(RobotState(q, arm, params))
    return out


def read_states(path: str | Path, projector: str | None = None) -> list[RobotState]:
    """Read and validate a states file (see the module docstring)."""
    return parse_states(read_json_file(path, "states file"), where=f"states file {path}", projector=projector)


def evaluate_states(states: list[RobotState], panda: Any = None) -> list[dict[str, Any]]:
    """Eq. 3-4 for every state (one null-space projector carried along, as in the cycle).

    Parameters
    ----------
    states : list of RobotState
    panda : PandaModel, optional
    """
    from .controller import null_space_command
    from .nullspace import NullSpaceProjector
    from .panda import PandaModel

    panda = panda or PandaModel()
    proj = NullSpaceProjector()
    return [null_space_command(panda, s.q, s.arm_RCS, s.params, proj).to_dict() for s in states]
