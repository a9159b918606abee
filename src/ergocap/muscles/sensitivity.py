"""Sensitivity of the muscle activity to muscle parameters (thesis 3.3.4): LSI and OSI.

As the thesis's AnyBody study (after Carbone et al. 2016 and Blache et al. 2019): the
maximal isometric force and the optimal fibre length of each studied muscle are
perturbed one at a time, from −10 % to +10 % in 2.5 % steps (8 perturbations), and the
static optimisation is re-run over the whole motion (11 muscles × 2 parameters × 8
steps = 176 simulations in the thesis).

For a perturbation δ of muscle *i*, the relative change of muscle *j*'s activity is
``c_j(δ) = RMS_t(A_j(δ) − A_j(0)) / RMS_t(A_j(0))``. Then, per parameter:

- **LSI_i** (local) ``= 100 · mean_δ c_i(δ)`` %: how much the perturbed muscle's own
  activity changes;
- **OSI_i** (overall) ``= 100 · mean_δ mean_{j≠i} c_j(δ)`` % over the other muscles
  that are active at the nominal (RMS activation above ``active_threshold``; a
  relative change of a silent muscle has no meaning).

The joint moments the muscles balance do not depend on muscle parameters (they come
from the inverse dynamics): the moment the muscles deliver changes only where the
reserves take over, which is reported (``moment_change_Nm``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from .activity import solve_motion
from .model import ExternalLoad, MuscleModel
from .motion import CoordinateMotion, smooth_derivatives
from .solver import StaticOptimizationConfig

__all__ = ["THESIS_STEPS", "SensitivityResult", "sensitivity"]

Array = NDArray[np.float64]

#: −10 % … +10 % in 2.5 % steps, without 0.
THESIS_STEPS = (-0.10, -0.075, -0.05, -0.025, 0.025, 0.05, 0.075, 0.10)
PARAMETERS = ("max_force", "fibre_length")


@dataclass
class SensitivityResult:
    """LSI and OSI per parameter and muscle.

    Attributes
    ----------
    muscles : tuple of str
        The perturbed muscles.
    lsi_pct, osi_pct : dict of str to dict of str to float
        ``parameter → muscle → index`` (%).
    relative_change : dict
        ``parameter → muscle → (steps, muscles)`` array of ``c_j(δ)``.
    steps : tuple of float
    moment_change_Nm : float
        Largest change of the muscles' delivered moment over all runs.
    runs : int
    nominal_rms : dict of str to float
        RMS activation of every muscle at the nominal parameters.
    notes : list of str
    """

    muscles: tuple[str, ...]
    lsi_pct: dict[str, dict[str, float]]
    osi_pct: dict[str, dict[str, float]]
    relative_change: dict[str, dict[str, Array]]
    steps: tuple[float, ...]
    moment_change_Nm: float
    runs: int
    nominal_rms: dict[str, float]
    notes: list[str] = field(default_factory=list)

    def mean(self) -> dict[str, dict[str, float]]:
        """``{"lsi_pct"|"osi_pct": {parameter: mean over muscles}}`` (the thesis's averages)."""
        return {k: {p: float(np.nanmean(list(v[p].values()))) for p in v} for k, v in
                (("lsi_pct", self.lsi_pct), ("osi_pct", self.osi_pct))}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"muscles": list(self.muscles), "steps": list(self.steps), "lsi_pct": self.lsi_pct,
                "osi_pct": self.osi_pct, "mean": self.mean(), "moment_change_Nm": self.moment_change_Nm,
                "runs": self.runs, "nominal_rms": self.nominal_rms, "notes": self.notes}


def _rms(x: Array) -> Array:
    return np.sqrt(np.nanmean(x * x, axis=0))


def sensitivity(model: MuscleModel, motion: CoordinateMotion, muscles: Sequence[str],
                steps: Sequence[float] = THESIS_STEPS, parameters: Sequence[str] = PARAMETERS,
                loads: Sequence[ExternalLoad | None] | None = None, config: StaticOptimizationConfig | None = None,
                cutoff_hz: float | None = 6.0, active_threshold: float = 0.01,
                derivatives: tuple[Array, Array, Array] | None = None) -> SensitivityResult:
    """Run the perturbations and compute LSI and OSI (module docstring).

    Parameters
    ----------
    model : MuscleModel
        Its parameters are restored to nominal on return.
    motion : CoordinateMotion
    muscles : sequence of str
        Muscles to perturb (names of ``model.muscle_names``).
    steps : sequence of float
        Relative perturbations.
    parameters : sequence of {"max_force", "fibre_length"}
    loads, config, cutoff_hz
        As :func:`~.activity.solve_motion`.
    active_threshold : float
        RMS activation under which a muscle is left out of the OSI.
    derivatives : (q, qd, qdd), optional
        The model coordinates already smoothed and differentiated (e.g. at a higher rate
        than the frames studied).

    Returns
    -------
    SensitivityResult
    """
    names = list(model.muscle_names)
    unknown = [m for m in muscles if m not in names]
    if unknown:
        raise UsageError(f"muscles {unknown} are not in {model.name}")
    bad = [p for p in parameters if p not in PARAMETERS]
    if bad:
        raise UsageError(f"parameters {bad}: expected {PARAMETERS}")
    mc = model.coordinates(motion)
    der = derivatives if derivatives is not None else smooth_derivatives(mc.time_s, mc.q, cutoff_hz)
    ones = np.ones(len(names))
    model.set_muscle_scales(ones, ones)

    def run() -> tuple[Array, Array]:
        act = solve_motion(model, mc, config, cutoff_hz, loads, derivatives=der)
        return act.activation, act.moments_Nm - act.reserve_Nm

    try:
        a0, m0 = run()
        rms0 = _rms(a0)
        active = rms0 > active_threshold
        lsi: dict[str, dict[str, float]] = {p: {} for p in parameters}
        osi: dict[str, dict[str, float]] = {p: {} for p in parameters}
        rel: dict[str, dict[str, Array]] = {p: {} for p in parameters}
        dmom = 0.0
        runs = 0
        for p in parameters:
            for mu in muscles:
                i = names.index(mu)
                c = np.full((len(steps), len(names)), np.nan)
                for k, dlt in enumerate(steps):
                    kf, kl = ones.copy(), ones.copy()
                    (kf if p == "max_force" else kl)[i] = 1.0 + dlt
                    model.set_muscle_scales(kf, kl)
                    a, mom = run()
                    runs += 1
                    with np.errstate(invalid="ignore", divide="ignore"):
                        c[k] = _rms(a - a0) / rms0
                    dmom = max(dmom, float(np.nanmax(np.abs(mom - m0))))
                rel[p][mu] = c
                lsi[p][mu] = float(100 * np.mean(c[:, i])) if active[i] else float("nan")
                others = active.copy()
                others[i] = False
                osi[p][mu] = float(100 * np.mean(c[:, others])) if others.any() else float("nan")
    finally:
        model.set_muscle_scales(ones, ones)
    notes = []
    silent = [m for m in muscles if not active[names.index(m)]]
    if silent:
        notes.append(f"inactive at the nominal parameters (RMS < {active_threshold:g}), no LSI: {', '.join(silent)}")
    return SensitivityResult(tuple(muscles), lsi, osi, rel, tuple(steps), dmom, runs,
                             {m: float(rms0[j]) for j, m in enumerate(names)}, notes)
