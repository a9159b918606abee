"""Running RULA and REBA scores: the batch scorers on each tick's frames, per side.

Per frame: ``scores["rula:right"]``, ``scores["rula:left"]`` (each side's score, NaN when a
gap leaves it unscored) and ``scores["rula"]``, the worst side — exactly the per-side
arrays of the batch assessment (:func:`ergocap.ergonomics.assess`) and their maximum.
Running, per worker: ``<name>_max``, ``<name>_mean``, ``<name>_high_share`` (share of
scored frames at or above ``high``) and ``<name>_uncovered_s``, over the worst side.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["IndexScoreStage", "default_score_stages"]

Array = NDArray[np.float64]


class IndexScoreStage:
    """Running RULA or REBA: the batch scorer on the frames of a tick, a score histogram per worker.

    Parameters
    ----------
    name : str
        ``"rula"`` or ``"reba"``.
    kernel : callable
        ``kernel(angles_rad (N, D), names, side) -> result`` with per-frame ``score`` and
        ``valid`` arrays (:func:`~ergocap.ergonomics.rula_scores`, :func:`~ergocap.ergonomics.reba_scores`).
    top : int
        Highest score of the method.
    high : int
        Score from which a frame counts as "high" (RULA 5, REBA 8: "act soon").
    collect : bool
        Keep every frame's per-side result per worker (:meth:`collected`): what
        ``assess --live`` builds its report from. Off in the service (memory).
    """

    def __init__(self, name: str, kernel: Callable[[Array, Sequence[str], str], Any], top: int, high: int,
                 collect: bool = False) -> None:
        self.name, self.kernel, self.top, self.high = name, kernel, top, high
        self.collect = collect
        self._sides: dict[int, tuple[Sequence[str], list[str]]] = {}
        k = name
        self._keys = (f"{k}_max", f"{k}_mean", f"{k}_high_share", f"{k}_uncovered_s")
        self._side_keys: dict[str, str] = {}
        self._collected: dict[str, dict[str, list[tuple[NDArray[np.int64], Any]]]] = {}

    def sides(self, names: Sequence[str]) -> list[str]:
        """Sides with a shoulder angle (RULA/REBA score one arm at a time)."""
        # Keyed by identity (one tuple per kinematics model), the tuple kept alive with the plan.
        hit = self._sides.get(id(names))
        if hit is None or hit[0] is not names:
            hit = (names, [s for s in ("right", "left") if f"{s}_shoulder_flexion" in names])
            self._sides[id(names)] = hit
        return hit[1]

    def per_side(self, angles_rad: Array, names: Sequence[str]) -> dict[str, Any]:
        """The batch scorer's result of every side with an arm, on ``(N, D)`` angles."""
        a = np.asarray(angles_rad, dtype=float)
        return {side: self.kernel(a, names, side) for side in (self.sides(names) or ["right"])}

    def batch(self, angles_rad: Array, names: Sequence[str]) -> Array:
        """Per-frame score of the worst side (NaN where a side is unscored) of ``(N, D)`` angles."""
        return _worst(self.per_side(angles_rad, names))

    def _side_key(self, side: str) -> str:
        k = self._side_keys.get(side)
        if k is None:
            k = self._side_keys[side] = f"{self.name}:{side}"
        return k

    def __call__(self, workers: Sequence[Any], frames: Sequence[Any], angles_rad: Array,
                 names: Sequence[str]) -> None:
        res = self.per_side(angles_rad, names)
        per = {side: np.where(r.valid, r.score.astype(float), np.nan).tolist() for side, r in res.items()}
        worst = _worst(res).tolist()
        key, high = self.name, self.high
        side_keys = [(self._side_key(side), v) for side, v in per.items()]
        touched: dict[int, Any] = {}
        for j, (w, f) in enumerate(zip(workers, frames)):
            # Plain-Python running state ([histogram, scored frames, sum, max, high]): a few
            # int operations per frame, no numpy calls; the running figures once per worker.
            h = w.score_state.get(key)
            if h is None:
                h = w.score_state[key] = [[0] * (self.top + 2), 0, 0, 0, 0]
            v = worst[j]
            sc = f.scores
            sc[key] = v
            for sk, vals in side_keys:
                sc[sk] = vals[j]
            if v != v:
                h[0][0] += 1
            else:
                iv = int(v)
                h[0][iv] += 1
                h[1] += 1
                h[2] += iv
                if iv >= high:
                    h[4] += 1
                if iv > h[3]:
                    h[3] = iv
            touched[id(w)] = w
        if self.collect:
            self._keep(workers, frames, res)
        k_max, k_mean, k_high, k_unc = self._keys
        for w in touched.values():
            hist, n, tot, mx, hi = w.score_state[key]
            r = w.scores_running
            if n:
                r[k_max] = float(mx)
                r[k_mean] = tot / n
                r[k_high] = hi / n
            r[k_unc] = hist[0] / (w.rate_hz or float("nan"))

    def _keep(self, workers: Sequence[Any], frames: Sequence[Any], res: dict[str, Any]) -> None:
        rows: dict[str, list[int]] = {}
        for j, w in enumerate(workers):
            rows.setdefault(w.name, []).append(j)
        for name, idx in rows.items():
            ix = np.array(idx)
            counters = np.array([frames[j].counter for j in idx], dtype=np.int64)
            store = self._collected.setdefault(name, {})
            for side, r in res.items():
                store.setdefault(side, []).append((counters, _take(r, ix)))

    def collected(self, worker: str) -> dict[str, tuple[NDArray[np.int64], Any]]:
        """``{side: (counters, result)}`` of every frame scored for ``worker`` (``collect=True``),
        the result's arrays in counter order, as one batch call on the take returns them."""
        out = {}
        for side, parts in self._collected.get(worker, {}).items():
            c = np.concatenate([p[0] for p in parts])
            order = np.argsort(c, kind="stable")
            out[side] = (c[order], _take(_concat([p[1] for p in parts]), order))
        return out


def _worst(res: dict[str, Any]) -> Array:
    """Per-frame maximum over the sides; a side that cannot be scored leaves the frame unscored
    (NaN propagates through np.maximum) rather than reporting the other side alone."""
    vals = [np.where(r.valid, r.score.astype(float), np.nan) for r in res.values()]
    out = vals[0]
    for v in vals[1:]:
        out = np.maximum(out, v)
    return out


def _take(result: Any, idx: NDArray[np.int64]) -> Any:
    """The rows ``idx`` of a per-frame result dataclass (array fields indexed, others kept)."""
    kw = {k: (v[idx] if isinstance(v, np.ndarray) else v) for k, v in vars(result).items()}
    return type(result)(**kw)


def _concat(results: Sequence[Any]) -> Any:
    """Per-frame results one after the other (array fields concatenated, lists merged)."""
    first = results[0]
    kw: dict[str, Any] = {}
    for k, v in vars(first).items():
        if isinstance(v, np.ndarray):
            kw[k] = np.concatenate([getattr(r, k) for r in results])
        elif isinstance(v, list):
            kw[k] = sorted({x for r in results for x in getattr(r, k)})
        else:
            kw[k] = v
    return type(first)(**kw)


def default_score_stages(collect: bool = False) -> list[IndexScoreStage]:
    """RULA and REBA stages over :mod:`ergocap.ergonomics`'s batch scorers."""
    from ..ergonomics.reba import RebaConfig, reba_scores
    from ..ergonomics.rula import RulaConfig, rula_scores

    def _rula(a: Array, names: Sequence[str], side: str) -> Any:
        return rula_scores(a, names, RulaConfig(side=side))

    def _reba(a: Array, names: Sequence[str], side: str) -> Any:
        return reba_scores(a, names, RebaConfig(side=side))

    return [IndexScoreStage("rula", _rula, 7, 5, collect), IndexScoreStage("reba", _reba, 15, 8, collect)]
