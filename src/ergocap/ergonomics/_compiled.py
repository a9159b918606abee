"""RULA and REBA compiled with numba: every side of every frame of a chunk in one loop.

The same rules, thresholds and tables as :func:`~ergocap.ergonomics.rula.rula_scores` and
:func:`~ergocap.ergonomics.reba.reba_scores`, which stay the reference:
``tests/ergonomics/test_posture_compiled.py`` holds the grand scores and the valid flags
of the two equal, exactly, on measured poses and on random ones (NaN, inf, thresholds).
Why a compiled loop: the live service scores a 50-suit tick of 50 frames; as numpy array
passes each scorer is ~60 operations per side whose call overhead, not arithmetic, is the
cost (~0.12 ms a call, four calls a tick). Here one call scores every side of every frame.

Only what the live path reads comes out: the grand score (int8, 0 where unscored) and
``valid``; the part scores of a full :class:`~ergocap.ergonomics.rula.RulaResult` come from
the array form. Degrees are the array form's (``np.degrees``: one multiplication by
``180/π``); a frame is invalid when any angle the side reads is not finite, as
:class:`~ergocap.ergonomics._posture.Angles` marks it, and then scores 0.

numba is optional (extra ``fast``) and imported only when :func:`kernels` is first called.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from .reba import RebaConfig
from .rula import RulaConfig
from .rula_reba_tables import REBA_A, REBA_B, REBA_C, RULA_A, RULA_B, RULA_C

__all__ = ["available", "loaded", "preload", "rula_sides", "reba_sides", "RULA_SLOTS", "REBA_SLOTS"]

#: The angles each method reads, in the kernel's order (``{s}``: the scored side), and the
#: value assumed when the suit does not measure one (``_posture.Angles.get``'s default).
RULA_SLOTS = ("{s}_shoulder_flexion", "{s}_shoulder_abduction", "{s}_elbow_flexion", "{s}_wrist_flexion",
              "{s}_wrist_deviation", "{s}_elbow_pronation", "neck_flexion", "neck_rotation", "neck_lateral_bending",
              "trunk_flexion", "trunk_rotation", "trunk_lateral_bending")
REBA_SLOTS = ("neck_flexion", "neck_rotation", "neck_lateral_bending", "trunk_flexion", "trunk_rotation",
              "trunk_lateral_bending", "right_knee_flexion", "left_knee_flexion", "{s}_shoulder_flexion",
              "{s}_shoulder_abduction", "{s}_shoulder_rotation", "{s}_elbow_flexion", "{s}_wrist_flexion",
              "{s}_wrist_deviation", "{s}_elbow_pronation")
_ASSUMED = {"{s}_elbow_flexion": 80.0}
_DEG = 180.0 / math.pi  # np.degrees multiplies by this double


def _gather(a, i, cols, s, assumed, v):  # noqa: ANN001, ANN202 - compiled arrays
    """Frame ``i``'s angles in degrees into ``v`` in slot order (the assumed value where the
    suit lacks one); False when one it has is not finite (the frame is not scored)."""
    for j in range(cols.shape[1]):
        c = cols[s, j]
        if c < 0:
            v[j] = assumed[j]
        else:
            x = a[i, c] * _DEG
            if not math.isfinite(x):
                return False
            v[j] = x
    return True


def _rula(a, cols, assumed, prm, TA, TB, TC, score, valid):  # noqa: ANN001, ANN202 - compiled arrays
    n = a.shape[0]
    v = np.empty(cols.shape[1])
    for s in range(cols.shape[0]):
        tol, abducted, wdev, twist_end, twist, bend = prm[s, 0], prm[s, 1], prm[s, 2], prm[s, 3], prm[s, 4], prm[s, 5]
        shift_ua = int(prm[s, 6]) - int(prm[s, 7])  # shoulder raised - arm supported
        midline, legs = int(prm[s, 8]), int(prm[s, 9])
        add_a, add_b = int(prm[s, 10]), int(prm[s, 11])  # muscle use + force, per table
        for i in range(n):
            if not _gather(a, i, cols, s, assumed, v):
                score[s, i] = 0
                valid[s, i] = False
                continue
            fl = v[0]
            ua = 2 if fl < -20 else (1 if fl <= 20 else (2 if fl <= 45 else (3 if fl <= 90 else 4)))
            ua = min(max(ua + (1 if v[1] > abducted else 0) + shift_ua, 1), 6)
            la = min(max((1 if 60 <= v[2] <= 100 else 2) + midline, 1), 3)
            aw = abs(v[3])
            wr = 1 if aw <= tol else (2 if aw <= 15 else 3)
            wr = min(max(wr + (1 if abs(v[4]) > wdev else 0), 1), 4)
            tw = 2 if abs(v[5]) > twist_end else 1
            nf = v[6]
            nk = 4 if nf < -tol else (1 if nf <= 10 else (2 if nf <= 20 else 3))
            nk = min(max(nk + (1 if abs(v[7]) > twist else 0) + (1 if abs(v[8]) > bend else 0), 1), 6)
            tf = v[9]
            tk = 1 if abs(tf) <= tol else (2 if tf <= 20 else (3 if tf <= 60 else 4))
            tk = min(max(tk + (1 if abs(v[10]) > twist else 0) + (1 if abs(v[11]) > bend else 0), 1), 6)
            sa = min(max(TA[ua - 1, la - 1, wr - 1, tw - 1] + add_a, 1), 8)
            sb = min(max(TB[nk - 1, tk - 1, legs - 1] + add_b, 1), 7)
            score[s, i] = TC[sa - 1, sb - 1]
            valid[s, i] = True


def _reba(a, cols, assumed, prm, TA, TB, TC, score, valid):  # noqa: ANN001, ANN202 - compiled arrays
    n = a.shape[0]
    v = np.empty(cols.shape[1])
    for s in range(cols.shape[0]):
        tol, abducted, wdev, twist_end, twist, bend = prm[s, 0], prm[s, 1], prm[s, 2], prm[s, 3], prm[s, 4], prm[s, 5]
        shift_ua = int(prm[s, 6]) - int(prm[s, 7])
        rotated, legs_base, sitting = prm[s, 8], int(prm[s, 9]), prm[s, 10] != 0.0
        load, coupling, activity = int(prm[s, 11]), int(prm[s, 12]), int(prm[s, 13])
        for i in range(n):
            if not _gather(a, i, cols, s, assumed, v):
                score[s, i] = 0
                valid[s, i] = False
                continue
            nf = v[0]
            nk = 2 if (nf > 20 or nf < -tol) else 1
            nk = min(max(nk + (1 if (abs(v[1]) > twist or abs(v[2]) > bend) else 0), 1), 3)
            tf = v[3]
            if abs(tf) <= tol:
                tk = 1
            elif -20 <= tf <= 20:
                tk = 2
            elif (-20 <= tf <= 60) or tf < -20:
                tk = 3
            else:
                tk = 4
            tk = min(max(tk + (1 if (abs(v[4]) > twist or abs(v[5]) > bend) else 0), 1), 5)
            knee = max(v[6], v[7])
            lg = legs_base
            if not sitting:
                lg += 2 if knee > 60 else (1 if knee >= 30 else 0)
            lg = min(max(lg, 1), 4)
            fl = v[8]
            ua = 2 if fl < -20 else (1 if fl <= 20 else (2 if fl <= 45 else (3 if fl <= 90 else 4)))
            ua += 1 if (v[9] > abducted or abs(v[10]) > rotated) else 0
            ua = min(max(ua + shift_ua, 1), 6)
            la = 1 if 60 <= v[11] <= 100 else 2
            wr = 1 if abs(v[12]) <= 15 else 2
            wr = min(max(wr + (1 if (abs(v[13]) > wdev or abs(v[14]) > twist_end) else 0), 1), 3)
            sa = min(max(TA[nk - 1, tk - 1, lg - 1] + load, 1), 12)
            sb = min(max(TB[ua - 1, la - 1, wr - 1] + coupling, 1), 12)
            score[s, i] = min(max(TC[sa - 1, sb - 1] + activity, 1), 15)
            valid[s, i] = True


_KERNELS: tuple[Callable[..., None], Callable[..., None]] | None = None
_TABLES = tuple(np.ascontiguousarray(t, dtype=np.int64) for t in (RULA_A, RULA_B, RULA_C, REBA_A, REBA_B, REBA_C))


def available() -> bool:
    """numba is installed (the compiled scorers can run)."""
    import importlib.util

    return importlib.util.find_spec("numba") is not None


def loaded() -> bool:
    """The compiled scorers are loaded already (numba's import and compilation paid)."""
    return _KERNELS is not None


def kernels() -> tuple[Callable[..., None], Callable[..., None]]:
    """The compiled ``(_rula, _reba)`` (numba ``njit``, cached on disk next to this module)."""
    global _KERNELS
    if _KERNELS is None:
        from numba import njit

        jit = njit(cache=True, nogil=True, error_model="numpy")
        g = globals()
        g["_gather"] = jit(g["_gather"])  # inlined into both kernels
        _KERNELS = (jit(_rula), jit(_reba))
    return _KERNELS


def preload() -> bool:
    """Load (and compile, or read numba's cache for) both kernels now when numba is
    installed, so that the first tick does not pay for it. True when loaded."""
    if not available():
        return False
    if _KERNELS is None:
        kernels()
        names = ("neck_flexion",)
        rula_sides(np.zeros((1, 1)), names, [RulaConfig()])
        reba_sides(np.zeros((1, 1)), names, [RebaConfig()])
    return True


_PLANS: dict[tuple[Any, ...], tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]] = {}
_BY_ID: dict[tuple[Any, ...], tuple[Any, Any, tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]]] = {}


def _plan(slots: Sequence[str], names: Sequence[str], configs: Sequence[Any], params: Callable[[Any], list[float]]
          ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Column of each slot per config's side (-1: absent, scored from the assumed value), the
    assumed values and the configs' parameters; cached per (names, configs)."""
    # By identity first (the live path passes the same names and configs tuples every tick;
    # the objects are kept with the plan, so an id is never reused), then by value.
    fast = _BY_ID.get((slots, id(names), id(configs)))
    if fast is not None and fast[0] is names and fast[1] is configs:
        return fast[2]
    key = (slots, tuple(names), tuple(configs))
    hit = _PLANS.get(key)
    if hit is None:
        index = {n: i for i, n in enumerate(names)}
        cols = np.array([[index.get(t.format(s=c.side), -1) for t in slots] for c in configs], dtype=np.int64)
        assumed = np.array([_ASSUMED.get(t, 0.0) for t in slots])
        prm = np.array([params(c) for c in configs], dtype=float)
        hit = (cols, assumed, prm)
        if len(_PLANS) < 256:
            _PLANS[key] = hit
    if len(_BY_ID) < 256:
        _BY_ID[(slots, id(names), id(configs))] = (names, configs, hit)
    return hit


def _rula_params(c: RulaConfig) -> list[float]:
    return [c.neutral_tol_deg, c.abducted_deg, c.wrist_deviation_deg, c.twist_end_range_deg, c.twist_deg,
            c.side_bend_deg, float(c.shoulder_raised), float(c.arm_supported), float(c.across_midline),
            1.0 if c.legs_supported else 2.0, float(c.muscle_use_a + c.force_a), float(c.muscle_use_b + c.force_b)]


def _reba_params(c: RebaConfig) -> list[float]:
    return [c.neutral_tol_deg, c.abducted_deg, c.wrist_deviation_deg, c.twist_end_range_deg, c.twist_deg,
            c.side_bend_deg, float(c.shoulder_raised), float(c.arm_supported), c.rotated_deg,
            2.0 if c.unilateral else 1.0, float(c.sitting), float(c.load), float(c.coupling), float(c.activity)]


def _run(which: int, slots: Sequence[str], params: Callable[[Any], list[float]], angles_rad: NDArray[np.float64],
         names: Sequence[str], configs: Sequence[Any]) -> tuple[NDArray[np.int8], NDArray[np.bool_]]:
    a = np.ascontiguousarray(angles_rad, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != len(names):
        raise ValueError(f"angle chunk must be (n, {len(names)}), got {a.shape}")
    cols, assumed, prm = _plan(slots, names, configs, params)
    score = np.empty((len(configs), a.shape[0]), dtype=np.int8)
    valid = np.empty((len(configs), a.shape[0]), dtype=np.bool_)
    t = _TABLES[3 * which:3 * which + 3]
    kernels()[which](a, cols, assumed, prm, t[0], t[1], t[2], score, valid)
    return score, valid


def rula_sides(angles_rad: NDArray[np.float64], names: Sequence[str], configs: Sequence[RulaConfig]
               ) -> tuple[NDArray[np.int8], NDArray[np.bool_]]:
    """RULA grand scores ``(len(configs), N)`` (int8, 0 where unscored) and ``valid`` of every
    frame of ``angles_rad (N, D)``, one row per config (one per side): row ``k`` equals
    ``rula_scores(angles_rad, names, configs[k])``'s ``score`` and ``valid``."""
    return _run(0, RULA_SLOTS, _rula_params, angles_rad, names, configs)


def reba_sides(angles_rad: NDArray[np.float64], names: Sequence[str], configs: Sequence[RebaConfig]
               ) -> tuple[NDArray[np.int8], NDArray[np.bool_]]:
    """REBA grand scores and ``valid``, as :func:`rula_sides` for ``reba_scores``."""
    return _run(1, REBA_SLOTS, _reba_params, angles_rad, names, configs)
