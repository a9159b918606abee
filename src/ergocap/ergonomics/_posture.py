"""What RULA and REBA share: angle look-up by name, the common options, results and summaries."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar, Sequence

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
        # One conversion and one finiteness test for the whole chunk (angle-major, so each
        # column is contiguous) instead of one per look-up: a scorer asks ~25 names per call,
        # and the live path calls it every tick. Values are those of a per-column np.degrees.
        self._index = {n: i for i, n in enumerate(self.names)}
        self._deg: Array | None = None
        self._fin: NDArray[np.bool_] | None = None
        self._col_ok: list[bool] = []

    def get(self, name: str, assumed_deg: float = 0.0) -> Array:
        """The angle in degrees; a constant ``assumed_deg`` (noted) when the column is absent.

        A NaN (gap) in a present column marks the frame invalid: its score is withheld.
        """
        i = self._index.get(name)
        if i is not None:
            if self._deg is None:
                self._deg = np.degrees(self.a.T)
                self._fin = np.isfinite(self._deg)
                self._col_ok = self._fin.all(axis=1).tolist()
            x = self._deg[i]
            self.used.append(name)
            if self._col_ok[i]:  # the usual case: nothing to mark, nothing to replace
                return x.copy()
            self.invalid |= ~self._fin[i]
            return np.nan_to_num(x)
        self.assumed.append(name)
        return np.full(self.n, float(assumed_deg))


def select(conds: Sequence[NDArray[np.bool_]], values: Sequence[int], default: int) -> NDArray[np.int64]:
    """``np.select(conds, values, default)`` for integer scores: the first true condition wins.

    The same int64 result, several times cheaper on the small chunks of the live path
    (``np.select`` broadcasts and stacks every choice first): assign from the last
    condition to the first so that earlier conditions overwrite later ones.
    """
    out = np.full(np.shape(conds[0]), default, dtype=np.int64)
    for c, v in zip(conds[::-1], values[::-1]):
        out[c] = v
    return out


def clamp(x: NDArray, lo: int, hi: int) -> NDArray[np.int8]:
    """Scores clipped to a table's range, as int8."""
    # np.minimum/np.maximum: the same integers as np.clip without its Python-level wrapper
    # (the scorers clamp ~17 times per call).
    return np.minimum(np.maximum(x, lo), hi).astype(np.int8)


def distribution(scores: NDArray, valid: NDArray[np.bool_], top: int) -> dict[int, float]:
    """Share of valid frames at each score 1..top."""
    v = scores[valid]
    n = max(v.size, 1)
    c = np.bincount(v.astype(np.int64), minlength=top + 1)
    return {k: float(c[k]) / n for k in range(1, top + 1)}


def level_shares(dist: dict[int, float], levels: Sequence[tuple[int, int, str]]) -> dict[str, float]:
    """Share of time in each ``(low, high, label)`` action level."""
    return {lab: float(sum(dist.get(k, 0.0) for k in range(lo, hi + 1))) for lo, hi, lab in levels}


@dataclass(frozen=True)
class PostureScoreConfig:
    """Options RULA and REBA share (one side).

    Attributes
    ----------
    side : {"right", "left"}
    neutral_tol_deg : float
        A wrist or trunk within this of 0° counts as "neutral"/"upright" and a neck
        beyond ``-tol`` as extended (5°: about the static accuracy of IMU joint angles;
        exact zero never occurs in measured data).
    abducted_deg : float
        Upper-arm abduction above which the "+1 abducted" adjustment applies.
    wrist_deviation_deg, twist_end_range_deg : float
        "+1 deviated" of the wrist and "end of twisting range" (forearm rotation).
    twist_deg, side_bend_deg : float
        Neck and trunk "+1 twisted" and "+1 side-bent".
    shoulder_raised, arm_supported : bool
    """

    side: str = "right"
    neutral_tol_deg: float = 5.0
    abducted_deg: float = 20.0
    wrist_deviation_deg: float = 10.0
    twist_end_range_deg: float = 60.0
    twist_deg: float = 10.0
    side_bend_deg: float = 10.0
    shoulder_raised: bool = False
    arm_supported: bool = False


@dataclass
class PostureScores:
    """Per-frame scores of one side: int8 arrays (0 where ``valid`` is False), ``valid``,
    ``assumed`` (angles scored as neutral because the suit does not measure them).

    Subclasses declare their part scores as fields before ``score``, and ``TOP``,
    ``LEVELS`` and ``SOURCE`` for :meth:`summary`."""

    TOP: ClassVar[int]
    LEVELS: ClassVar[tuple[tuple[int, int, str], ...]]
    SOURCE: ClassVar[str]

    def mask_invalid(self) -> None:
        """Zero every score array of the frames that could not be scored."""
        bad = ~self.valid
        if bad.any():
            for f in fields(self):
                v = getattr(self, f.name)
                if isinstance(v, np.ndarray) and v.dtype == np.int8:
                    v[bad] = 0

    def summary(self) -> dict[str, Any]:
        """Score distribution, action-level shares, the worst and median score, gaps."""
        dist = distribution(self.score, self.valid, self.TOP)
        v = self.score[self.valid]
        return {"distribution": dist, "levels": level_shares(dist, self.LEVELS),
                "max": int(v.max()) if v.size else None, "median": float(np.median(v)) if v.size else None,
                "gap_share": float(1 - self.valid.mean()) if self.valid.size else 0.0,
                "assumed_neutral": sorted(set(self.assumed)), "source": self.SOURCE}

