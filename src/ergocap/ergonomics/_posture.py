"""Shared helpers of the posture scores: angle look-up by name, action-level summaries."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class Angles:
    """Degrees of named joint angles in a ``(n, D)`` radian chunk, recording which are absent.

    Parameters
    ----------
    angles_rad : array, shape (n, D)
    names : sequence of str
        Column names (``KinematicsResult.angle_names``).
    """

    def __init__(self, angles_rad: Array, names: Sequence[str]) -> None:
        a = np.asarray(angles_rad, float)
        if a.ndim != 2 or a.shape[1] != len(names):
            raise ValueError(f"angle chunk must be (n, {len(names)}), got {a.shape}")
        self.a, self.names, self.n = a, tuple(names), a.shape[0]
        self.invalid = np.zeros(self.n, dtype=bool)
        self.used: list[str] = []
        self.assumed: list[str] = []

    def get(self, name: str, assumed_deg: float = 0.0) -> Array:
        """The angle in degrees; a constant ``assumed_deg`` (noted) when the column is absent.

        A NaN (gap) in a present column marks the frame invalid: its score is withheld.
        """
        if name in self.names:
            x = np.degrees(self.a[:, self.names.index(name)])
            self.invalid |= ~np.isfinite(x)
            self.used.append(name)
            return np.nan_to_num(x)
        self.assumed.append(name)
        return np.full(self.n, float(assumed_deg))


def clamp(x: NDArray, lo: int, hi: int) -> NDArray[np.int8]:
    """Scores clipped to a table's range, as int8."""
    return np.clip(x, lo, hi).astype(np.int8)


def distribution(scores: NDArray, valid: NDArray[np.bool_], top: int) -> dict[int, float]:
    """Share of valid frames at each score 1..top."""
    v = scores[valid]
    n = max(v.size, 1)
    c = np.bincount(v.astype(np.int64), minlength=top + 1)
    return {k: float(c[k]) / n for k in range(1, top + 1)}


def level_shares(dist: dict[int, float], levels: Sequence[tuple[int, int, str]]) -> dict[str, float]:
    """Share of time in each ``(low, high, label)`` action level."""
    return {lab: float(sum(dist.get(k, 0.0) for k in range(lo, hi + 1))) for lo, hi, lab in levels}
