"""Running RULA and REBA scores: the batch scorers on each tick's frames, per side.

With numba (extra ``fast``, loaded by ``serve``) the grand scores of every side of every
frame of a tick come from one call of the compiled scorers (:mod:`ergocap.ergonomics._compiled`,
equal to the array form); with ``collect`` (``assess --live``) or without numba, from the
array scorers, one call per side.

Per frame: ``scores["rula:right"]``, ``scores["rula:left"]`` (each side's score, NaN when a
gap leaves it unscored) and ``scores["rula"]``, the worst side — exactly the per-side
arrays of the batch assessment (:func:`ergocap.ergonomics.assess`) and their maximum.
Running, per worker: ``<name>_max``, ``<name>_mean``, ``<name>_high_share`` (share of
scored frames at or above ``high``) and ``<name>_uncovered_s``, over the worst side.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..ergonomics import _compiled as _scorers

__all__ = ["IndexScoreStage", "default_score_stages"]

Array = NDArray[np.float64]

#: Ticks of at most this many frames keep their score bookkeeping in plain Python (one or a
#: few suits: cheaper than the array form's fixed dozen numpy calls; the same numbers).
_FEW = 4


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
    sides_kernel : callable, optional
        ``sides_kernel(angles_rad (N, D), names, sides) -> (score (S, N) int8, valid (S, N))``:
        the grand scores of ``kernel`` for every side at once
        (:func:`ergocap.ergonomics._compiled.rula_sides`), used while not collecting.
    """

    def __init__(self, name: str, kernel: Callable[[Array, Sequence[str], str], Any], top: int, high: int,
                 collect: bool = False,
                 sides_kernel: Callable[[Array, Sequence[str], Sequence[str]], tuple[NDArray[np.int8], NDArray[np.bool_]]]
                 | None = None) -> None:
        self.name, self.kernel, self.top, self.high = name, kernel, top, high
        self.collect = collect
        self.sides_kernel = sides_kernel
        #: Score with :attr:`sides_kernel` (the compiled scorer: every side of every frame of the
        #: tick in one call): None = when it is loaded (``ergonomics._compiled``), or always/never.
        self.compiled: bool | None = None
        # Running state of every worker, one row each: frames per score (column 0: unscored).
        self._hist = np.zeros((0, top + 2), dtype=np.int64)
        self._rows_used = 0
        self._weights = np.arange(top + 2, dtype=np.int64)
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

    def _use_sides_kernel(self) -> bool:
        if self.sides_kernel is None or self.collect:
            return False
        if self.compiled is None:
            return _scorers.loaded()
        return self.compiled

    def __call__(self, workers: Sequence[Any], frames: Sequence[Any], angles_rad: Array,
                 names: Sequence[str]) -> None:
        sides = self.sides(names) or ["right"]
        res = None
        if self._use_sides_kernel():
            score, valid = self.sides_kernel(angles_rad, names, sides)
        else:
            res = self.per_side(angles_rad, names)
            score = np.stack([r.score for r in res.values()])
            valid = np.stack([r.valid for r in res.values()])
        keys = (self.name, *(self._side_key(side) for side in sides))
        if len(frames) <= _FEW:
            self._few(workers, frames, score.tolist(), valid.tolist(), keys)
            if self.collect:
                self._keep(workers, frames, res)
            return
        # Per side, NaN where unscored; the worst side (NaN when a side is unscored, _worst).
        per = np.where(valid, score.astype(float), np.nan)
        worst = per[0]
        for v in per[1:]:
            worst = np.maximum(worst, v)
        # The frames' scores: one dict update per frame from one tolist of the whole tick.
        table = np.vstack((worst[None], per)).T.tolist()
        for f, row in zip(frames, table):
            f.scores.update(zip(keys, row))
        # Running figures: every worker's score histogram is a row of one matrix, counted
        # with one unbuffered add per tick; the figures of the tick's workers from their rows.
        rows = np.fromiter((self._row(w) for w in workers), dtype=np.int64, count=len(workers))
        cols = np.where(valid.all(axis=0), score.max(axis=0), 0).astype(np.int64)
        np.add.at(self._hist, (rows, cols), 1)  # O(frames), however many rows restarts have made
        touched = dict(zip(rows.tolist(), workers))
        if self.collect:
            self._keep(workers, frames, res)
        self._publish(list(touched.values()), np.fromiter(touched, dtype=np.int64, count=len(touched)))

    def _few(self, workers: Sequence[Any], frames: Sequence[Any], score: list[list[int]], valid: list[list[bool]],
             keys: tuple[str, ...]) -> None:
        """:meth:`__call__`'s bookkeeping for a tick of a few frames (one suit) in plain Python:
        the same scores and running figures as the array form, without its dozen numpy calls."""
        nan = math.nan
        touched: dict[int, Any] = {}
        for j, (w, f) in enumerate(zip(workers, frames)):
            vals = [float(sc[j]) if ok[j] else nan for sc, ok in zip(score, valid)]
            scored = all(ok[j] for ok in valid)
            worst = max(vals) if scored else nan  # as np.maximum over the sides: NaN if one is unscored
            f.scores.update(zip(keys, (worst, *vals)))
            r = self._row(w)
            self._hist[r, int(worst) if scored else 0] += 1
            touched[r] = w
        k_unc = self._keys[3]
        keys3 = self._keys[:3]
        for r, w in touched.items():
            row = self._hist[r].tolist()
            n = sum(row[1:])
            run = w.scores_running
            if n:
                mx = max(i for i, c in enumerate(row) if i and c)
                run.update(zip(keys3, (float(mx), sum(i * c for i, c in enumerate(row)) / n, sum(row[self.high:]) / n)))
            run[k_unc] = row[0] / (w.rate_hz or nan)

    def _row(self, w: Any) -> int:
        """The worker's row of the histogram matrix (a new, empty one after a restart:
        ``WorkerState.set_calibration`` gives the worker a new ``score_state``)."""
        r = w.score_state.get(self.name)
        if r is None:
            r = w.score_state[self.name] = self._rows_used
            self._rows_used += 1
            if r >= self._hist.shape[0]:  # room for twice as many workers
                grown = np.zeros((max(8, 2 * self._hist.shape[0]), self._hist.shape[1]), dtype=np.int64)
                grown[:self._hist.shape[0]] = self._hist
                self._hist = grown
        return r

    def _publish(self, workers: Sequence[Any], rows: NDArray[np.int64]) -> None:
        """``<name>_max/_mean/_high_share/_uncovered_s`` of the workers from their rows."""
        h = self._hist[rows]
        scored = h[:, 1:]
        n = scored.sum(axis=1)
        d = np.maximum(n, 1)  # quotients of integers below 2**53: the same doubles as Python's int / int
        table = np.column_stack((np.where(scored > 0, self._weights[1:], 0).max(axis=1).astype(float),
                                 (h @ self._weights) / d, h[:, self.high:].sum(axis=1) / d)).tolist()
        k_unc = self._keys[3]
        keys = self._keys[:3]
        for w, nj, row, u in zip(workers, n.tolist(), table, h[:, 0].tolist()):
            r = w.scores_running
            if nj:
                r.update(zip(keys, row))
            r[k_unc] = u / (w.rate_hz or float("nan"))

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

    # One tuple of configs per set of sides, the same object every tick (the kernel's plan
    # is cached by identity).
    plans: dict[tuple[str, Sequence[str]], tuple[Any, ...]] = {}

    def _configs(method: str, sides: Sequence[str]) -> tuple[Any, ...]:
        key = (method, tuple(sides))
        c = plans.get(key)
        if c is None:
            c = plans[key] = tuple((RulaConfig if method == "rula" else RebaConfig)(side=s) for s in sides)
        return c

    def _rula_sides(a: Array, names: Sequence[str], sides: Sequence[str]) -> Any:
        return _scorers.rula_sides(a, names, _configs("rula", sides))

    def _reba_sides(a: Array, names: Sequence[str], sides: Sequence[str]) -> Any:
        return _scorers.reba_sides(a, names, _configs("reba", sides))

    return [IndexScoreStage("rula", _rula, 7, 5, collect, _rula_sides),
            IndexScoreStage("reba", _reba, 15, 8, collect, _reba_sides)]
