"""Static optimisation over a motion and its result: activations, reserves, %MVC per muscle and joint.

:func:`solve_motion` smooths and differentiates the model's coordinates
(:func:`~.motion.smooth_derivatives`), builds each frame's moment balance with the
model backend and solves it (:func:`~.solver.solve_frame`), warm-starting every frame
from the previous one. Frames whose coordinates (or hand load) are missing give NaN.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from .model import ExternalLoad, MuscleModel
from .motion import CoordinateMotion, smooth_derivatives
from .solver import StaticOptimizationConfig, solve_frame

__all__ = ["MuscleActivity", "solve_motion"]

Array = NDArray[np.float64]


@dataclass
class MuscleActivity:
    """Muscle activity over a motion.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    muscle_names : tuple of str
    activation : numpy.ndarray, shape (N, n)
        0..1 (muscle force over its capacity at full activation, the thesis's activity A).
    coordinate_names : tuple of str
    reserve_Nm : numpy.ndarray, shape (N, m)
        Reserve moment per coordinate: what the muscles could not provide.
    moments_Nm : numpy.ndarray, shape (N, m)
        Moments the muscles had to provide (inverse dynamics less passive muscle forces).
    residual_Nm : numpy.ndarray, shape (N,)
        ``max |muscle moments + reserves − required|`` of each frame.
    muscle_joints : dict of str to tuple of str
        Joints each muscle crosses (its %MVC counts for each).
    model : str
    notes : list of str
    timing : dict
        ``frames``, ``seconds``, ``ms_per_frame`` of the solve (model calls included).
    config : StaticOptimizationConfig
    """

    time_s: Array
    muscle_names: tuple[str, ...]
    activation: Array
    coordinate_names: tuple[str, ...]
    reserve_Nm: Array
    moments_Nm: Array
    residual_Nm: Array
    muscle_joints: dict[str, tuple[str, ...]]
    model: str
    notes: list[str] = field(default_factory=list)
    timing: dict[str, float] = field(default_factory=dict)
    config: StaticOptimizationConfig = field(default_factory=StaticOptimizationConfig)

    @property
    def joints(self) -> tuple[str, ...]:
        """Joints with at least one muscle, in model order."""
        return tuple(dict.fromkeys(j for js in self.muscle_joints.values() for j in js))

    def reserve_frames(self) -> NDArray[np.bool_]:
        """Frames where some reserve moment exceeds ``config.reserve_report_Nm``."""
        with np.errstate(invalid="ignore"):
            return np.nanmax(np.abs(self.reserve_Nm), axis=1, initial=0.0) > self.config.reserve_report_Nm

    def joint_activity(self) -> dict[str, Array]:
        """Per joint, the activity of its most active muscle at each frame (thesis Eq. 10's max A_j)."""
        out = {}
        for j in self.joints:
            cols = [i for i, m in enumerate(self.muscle_names) if j in self.muscle_joints[m]]
            out[j] = np.max(self.activation[:, cols], axis=1)
        return out

    def driving_muscle(self) -> dict[str, Array]:
        """Per joint, the index (into :attr:`muscle_names`) of its most active muscle at each frame (-1 on gaps)."""
        out = {}
        for j in self.joints:
            cols = np.array([i for i, m in enumerate(self.muscle_names) if j in self.muscle_joints[m]])
            a = self.activation[:, cols]
            k = np.where(np.isfinite(a).all(axis=1), np.argmax(np.nan_to_num(a, nan=-1.0), axis=1), -1)
            out[j] = np.where(k >= 0, cols[np.clip(k, 0, None)], -1)
        return out

    def mvc_pct(self) -> dict[str, dict[str, float]]:
        """Mean %MVC per muscle (100 × mean activation) and per joint (its most active muscle, thesis Eq. 10)."""
        with np.errstate(invalid="ignore"):
            mus = {m: float(100 * np.nanmean(self.activation[:, i])) for i, m in enumerate(self.muscle_names)}
            jnt = {j: float(100 * np.nanmean(a)) for j, a in self.joint_activity().items()}
        return {"muscles": mus, "joints": jnt}

    def table(self, reserves: bool | None = None) -> dict[str, Array]:
        """``{"time_s", <muscle>..., reserve_<coordinate>_Nm...}`` for a CSV writer.

        Parameters
        ----------
        reserves : bool, optional
            Write the reserve columns; default: only when some frame needed one.
        """
        out = {"time_s": self.time_s}
        out.update({m: self.activation[:, i] for i, m in enumerate(self.muscle_names)})
        if reserves is None:
            reserves = bool(self.reserve_frames().any())
        if reserves:
            out.update({f"reserve_{c}_Nm": self.reserve_Nm[:, j] for j, c in enumerate(self.coordinate_names)})
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures: peak and mean activity per muscle and joint, reserves, timing."""
        def stat(x: Array) -> dict[str, float | None]:
            ok = np.isfinite(x)
            return {"mean": float(np.mean(x[ok])) if ok.any() else None, "peak": float(np.max(x[ok])) if ok.any() else None}

        rf = self.reserve_frames()
        return {
            "model": self.model, "frames": int(self.time_s.size),
            "muscles": {m: stat(self.activation[:, i]) for i, m in enumerate(self.muscle_names)},
            "joints": {j: stat(a) for j, a in self.joint_activity().items()},
            "mvc_pct": self.mvc_pct(),
            "reserve_frames": int(rf.sum()),
            "max_reserve_Nm": float(np.nanmax(np.abs(self.reserve_Nm))) if np.isfinite(self.reserve_Nm).any() else None,
            "max_residual_Nm": float(np.nanmax(self.residual_Nm)) if np.isfinite(self.residual_Nm).any() else None,
            "timing": self.timing, "notes": self.notes,
        }


def solve_motion(model: MuscleModel, motion: CoordinateMotion, config: StaticOptimizationConfig | None = None,
                 cutoff_hz: float | None = 6.0, loads: Sequence[ExternalLoad | None] | None = None,
                 gravity: Array | None = None, derivatives: tuple[Array, Array, Array] | None = None,
                 progress: Callable[[int, int], None] | None = None) -> MuscleActivity:
    """Static optimisation of every frame of a motion.

    Parameters
    ----------
    model : MuscleModel
    motion : CoordinateMotion
        Any motion the model accepts (:meth:`MuscleModel.coordinates` maps it).
    config : StaticOptimizationConfig, optional
    cutoff_hz : float or None
        Low-pass cut-off of the coordinates before differentiation (None: none).
    loads : sequence of ExternalLoad or None, optional
        Hand load of each frame (None: no load at that frame).
    gravity : numpy.ndarray, shape (N, 3), optional
        Gravity in the model's world frame at each frame (a trunk that leans).
    derivatives : (q, qd, qdd), optional
        Model coordinates already smoothed and differentiated (skips the smoothing).
    progress : callable, optional
        ``progress(done, total)``.

    Returns
    -------
    MuscleActivity
    """
    config = config or StaticOptimizationConfig()
    mc = model.coordinates(motion)
    t = np.asarray(mc.time_s, float)
    q, qd, qdd = derivatives if derivatives is not None else smooth_derivatives(t, mc.q, cutoff_hz)
    N, n, m = t.size, len(model.muscle_names), len(model.coordinate_names)
    act = np.full((N, n), np.nan)
    res = np.full((N, m), np.nan)
    mom = np.full((N, m), np.nan)
    resid = np.full(N, np.nan)
    lam = None
    t0 = time.perf_counter()
    solved = 0
    for k in range(N):
        if not (np.isfinite(q[k]).all() and np.isfinite(qdd[k]).all()):
            lam = None
            continue
        ld = loads[k] if loads is not None else None
        if ld is not None and not (np.isfinite(ld.force_N).all() and np.isfinite(ld.moment_Nm).all()):
            lam = None
            continue
        p = model.problem(q[k], qd[k], qdd[k], ld, None if gravity is None else gravity[k])
        sol = solve_frame(p, config, lam)
        lam = sol.multipliers
        act[k], res[k], mom[k], resid[k] = sol.activation, sol.reserve_Nm, p.b, sol.residual
        solved += 1
        if progress is not None and k % 500 == 0:
            progress(k, N)
    dt = time.perf_counter() - t0
    notes = [f"static optimisation (sum of squared activations, thesis Eq. 9 with p = 2) on {model.name}: "
             f"{len(model.coordinate_names)} coordinates balanced, {n} muscles; coordinates low-passed at "
             + (f"{cutoff_hz:g} Hz" if cutoff_hz else "no filter") + ", quintic-spline derivatives"]
    if solved < N:
        notes.append(f"{N - solved} of {N} frames without coordinates or load: empty cells")
    out = MuscleActivity(t.copy(), tuple(model.muscle_names), act, tuple(model.coordinate_names), res, mom, resid,
                         model.muscle_joints(), model.name, notes,
                         {"frames": float(solved), "seconds": dt, "ms_per_frame": 1e3 * dt / max(solved, 1)}, config)
    rf = out.reserve_frames()
    if rf.any():
        worst = np.nanmax(np.abs(res), axis=0)
        j = int(np.argmax(worst))
        notes.append(f"{int(rf.sum())} frames need reserve moments (muscles too weak or a coordinate without muscle): "
                     f"largest {worst[j]:.3g} N·m about {model.coordinate_names[j]}")
    return out
