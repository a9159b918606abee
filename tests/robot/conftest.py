"""Fixtures of the cobot stage: one Panda model per session, random states within the limits."""

from __future__ import annotations

import numpy as np
import pytest

from ergocap.robot import PandaModel


@pytest.fixture(scope="session")
def panda() -> PandaModel:
    return PandaModel()


def random_states(panda: PandaModel, n: int, seed: int = 0, margin: float = 0.05):
    """Joint configurations inside the limits and right-arm poses around the robot (RCS, m).

    The arm is a chain of 0.30 / 0.27 / 0.19 m segments with random directions, its
    shoulder 0.3-1.0 m from the base axis at chest height: distances from touching to
    clearly out of reach of the sigmoid.
    """
    rng = np.random.default_rng(seed)
    lo, hi = panda.lower_rad + margin, panda.upper_rad - margin
    out = []
    for _ in range(n):
        q = rng.uniform(lo, hi)
        ang = rng.uniform(-np.pi, np.pi)
        r = rng.uniform(0.3, 1.0)
        pts = [np.array([r * np.cos(ang), r * np.sin(ang), rng.uniform(0.3, 1.3)])]
        for L in (0.30, 0.27, 0.19):
            d = rng.normal(size=3)
            pts.append(pts[-1] + L * d / np.linalg.norm(d))
        out.append((q, np.stack(pts)))
    return out
