"""Coordinate trajectories for the muscle stage: reading, smoothing, differentiating.

A MOTION is either an ergocap angles CSV (``time_s`` + ``<side>_<joint>_<dof>_deg``,
written by ``ergocap kinematics``) or an OpenSim ``.mot``/``.sto`` of model coordinates
(``inDegrees=yes|no``). Inside, every coordinate is in radians (rotational) or metres.

Smoothing follows the preprocessing of OpenSim's analyses (so that the Arm26 cross-check
compares solvers, not filters): the series is padded by half its length on each side
with its point reflection about the end values, low-pass filtered forward and backward
with a 3rd-order Butterworth at ``cutoff_hz``, and a quintic interpolating spline gives
q, q̇ and q̈. Gaps (NaN) split a series into runs that are smoothed separately; runs
shorter than 12 frames and the gaps themselves give NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["CoordinateMotion", "read_motion", "smooth_derivatives"]

Array = NDArray[np.float64]
_MIN_RUN = 12


@dataclass
class CoordinateMotion:
    """Named coordinates over time.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    names : tuple of str
        Coordinate names: ergocap angle stems (``right_elbow_flexion``) or a model's.
    q : numpy.ndarray, shape (N, C)
        Radians (rotational) or metres; NaN in gaps.
    kind : str
        ``"ergocap"`` (angles CSV) or ``"opensim"`` (model coordinates).
    source : dict
    """

    time_s: Array
    names: tuple[str, ...]
    q: Array
    kind: str
    source: dict[str, Any] = field(default_factory=dict)

    def column(self, name: str) -> Array:
        """One coordinate by name."""
        return self.q[:, self.names.index(name)]


def read_motion(path: str | Path, rotational: set[str] | None = None) -> CoordinateMotion:
    """Read an ergocap angles CSV or an OpenSim ``.mot``/``.sto``.

    Parameters
    ----------
    path : str or Path
    rotational : set of str, optional
        For an OpenSim file in degrees: the coordinates that are angles (the others,
        translations, stay in metres). Default: every column.

    Raises
    ------
    InputError
        Unreadable file, no time column, no angle column.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such motion file (expected an ergocap angles CSV or an OpenSim .mot)")
    head = path.read_text(errors="replace")[:4000]
    from ..io.opensim_sto import looks_like_opensim, read_sto

    if looks_like_opensim(head):
        tab = read_sto(path)
        names = tuple(tab.columns)
        q = np.stack([tab.columns[n] for n in names], axis=1)
        if tab.in_degrees:
            rot = [n in rotational if rotational is not None else True for n in names]
            q = np.where(np.array(rot)[None, :], np.radians(q), q)
        # ``ergocap kinematics --mot`` writes ergocap's own angle names: the same motion as the angles CSV.
        kind = "ergocap" if names and all(_is_ergocap_angle(n) for n in names) else "opensim"
        return CoordinateMotion(tab.time_s, names, q, kind,
                                {"path": str(path), "format": "opensim", "in_degrees": bool(tab.in_degrees)})
    from ..io.table import read_table_csv

    tab = read_table_csv(path)
    if "time_s" not in tab:
        raise InputError(f"{path}: line 1: no time_s column; expected an ergocap angles CSV "
                         "(time_s, <side>_<joint>_<dof>_deg) or an OpenSim .mot")
    names = tuple(k[:-4] for k in tab if k.endswith("_deg"))
    if not names:
        raise InputError(f"{path}: line 1: no <side>_<joint>_<dof>_deg column")
    q = np.radians(np.stack([tab[n + "_deg"] for n in names], axis=1))
    t = tab["time_s"]
    if not np.all(np.diff(t) > 0):
        raise InputError(f"{path}: column time_s: times must increase strictly")
    return CoordinateMotion(t, names, q, "ergocap", {"path": str(path), "format": "ergocap_angles_csv"})


def _is_ergocap_angle(name: str) -> bool:
    """``<side>_<joint>_<dof>`` or ``<joint>_<dof>`` of :data:`ergocap.kinematics.JOINTS`."""
    from ..kinematics.angles import JOINTS

    parts = name.split("_")
    if parts and parts[0] in ("right", "left"):
        parts = parts[1:]
    if len(parts) < 2 or parts[0] not in JOINTS:
        return False
    return "_".join(parts[1:]) in {d for d, _, _ in JOINTS[parts[0]].dofs}


def _runs(ok: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``[start, stop)`` of the runs of True."""
    d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def smooth_derivatives(time_s: Array, q: Array, cutoff_hz: float | None = 6.0) -> tuple[Array, Array, Array]:
    """Smoothed q, q̇, q̈ of every column (module docstring).

    Parameters
    ----------
    time_s : numpy.ndarray, shape (N,)
        Uniformly sampled.
    q : numpy.ndarray, shape (N, C)
    cutoff_hz : float or None
        Low-pass cut-off; None or <= 0: no filtering (the spline alone).

    Returns
    -------
    q, qd, qdd : numpy.ndarray, shape (N, C)
    """
    from scipy.interpolate import make_interp_spline
    from scipy.signal import butter, filtfilt

    t = np.asarray(time_s, float)
    q = np.asarray(q, float)
    out = [np.full_like(q, np.nan) for _ in range(3)]
    ok = np.isfinite(q).all(axis=1)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    for a, z in _runs(ok):
        if z - a < _MIN_RUN:
            continue
        x = q[a:z]
        tt = t[a:z]
        if cutoff_hz is not None and cutoff_hz > 0 and cutoff_hz < 0.5 / dt:
            n = x.shape[0]
            pad = n // 2
            # Point reflection about each end value (OpenSim's Storage::pad), then zero-phase Butterworth.
            xp = np.concatenate([2 * x[:1] - x[pad:0:-1], x, 2 * x[-1:] - x[-2:-pad - 2:-1]])
            bb, aa = butter(3, cutoff_hz * 2 * dt)
            x = filtfilt(bb, aa, xp, axis=0, padtype=None)[pad:pad + n]
        sp = make_interp_spline(tt, x, k=5)
        out[0][a:z] = sp(tt)
        out[1][a:z] = sp(tt, 1)
        out[2][a:z] = sp(tt, 2)
    return out[0], out[1], out[2]
