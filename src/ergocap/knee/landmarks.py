"""Bony landmarks found on a bone in its automatic frame: where markers are palpated.

Each rule picks one vertex, the most prominent point of the landmark in a direction of
the bone's own frame, which is what palpation finds:

================  =====  ===========================================================
landmark          bone   rule (in the bone's automatic frame)
================  =====  ===========================================================
lateral/medial    femur  furthest along ±Z_f among the distal ``epicondyle_height_m``
epicondyle               (the transepicondylar extremes)
tibial tuberosity tibia  furthest along +X_t, ``tuberosity_band_m`` below the top
posterior shank   tibia  furthest along -X_t in the same band
lateral/medial    tibia  furthest along ±Z_t, ``condyle_band_m`` below the top
tibial condyle           (the rims felt at the joint line)
greater           femur  furthest along +Z in the proximal ``trochanter_fraction``
trochanter               of a full femur
medial malleolus  tibia  the distal-most point of a full tibia
lateral malleolus fibula the distal-most point of the fibula
================  =====  ===========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .frame import Frame

__all__ = ["LandmarkConfig", "femur_knee_landmarks", "tibia_knee_landmarks", "extreme_vertex"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LandmarkConfig:
    """Where the rules search (metres, measured along the bone's long axis)."""

    epicondyle_height_m: float = 0.045
    tuberosity_band_m: tuple[float, float] = (0.015, 0.035)
    condyle_band_m: tuple[float, float] = (0.003, 0.012)
    trochanter_fraction: float = 0.12


def extreme_vertex(vertices: ArrayLike, direction: ArrayLike, mask: ArrayLike, what: str) -> int:
    """Index of the vertex furthest along ``direction`` among those where ``mask`` holds."""
    v = np.asarray(vertices, float)
    m = np.asarray(mask, bool)
    if not m.any():
        raise InputError(f"{what}: no vertex in the region searched")
    score = np.where(m, v @ np.asarray(direction, float), -np.inf)
    return int(np.argmax(score))


def femur_knee_landmarks(vertices: ArrayLike, frame: Frame, distal_m: float, long_axis: ArrayLike,
                         config: LandmarkConfig | None = None) -> dict[str, int]:
    """Lateral and medial epicondyle vertices of a femur.

    Parameters
    ----------
    vertices : array_like, shape (V, 3)
    frame : Frame
        The femur's automatic frame (Table 1).
    distal_m : float
        The distal-most extent of the bone along ``long_axis``.
    long_axis : array_like, shape (3,)

    Returns
    -------
    dict
        ``{"lateral_epicondyle": i, "medial_epicondyle": j}``
    """
    cfg = config or LandmarkConfig()
    v = np.asarray(vertices, float)
    distal = v @ np.asarray(long_axis, float) < distal_m + cfg.epicondyle_height_m
    z = frame.axes[:, 2]
    return {"lateral_epicondyle": extreme_vertex(v, z, distal, "lateral epicondyle"),
            "medial_epicondyle": extreme_vertex(v, -z, distal, "medial epicondyle")}


def tibia_knee_landmarks(vertices: ArrayLike, frame: Frame, proximal_m: float,
                         config: LandmarkConfig | None = None) -> dict[str, int]:
    """Tuberosity, posterior shank and the two condyle rims of a tibia.

    Parameters
    ----------
    vertices : array_like, shape (V, 3)
    frame : Frame
        The tibia's automatic frame (Table 2); its ``Y`` is the long axis.
    proximal_m : float
        The proximal-most extent of the bone along ``Y``.

    Returns
    -------
    dict
        ``tibial_tuberosity``, ``posterior_shank``, ``lateral_tibial_condyle``,
        ``medial_tibial_condyle`` → vertex index.
    """
    cfg = config or LandmarkConfig()
    v = np.asarray(vertices, float)
    depth = proximal_m - v @ frame.axes[:, 1]
    x, z = frame.axes[:, 0], frame.axes[:, 2]
    band = (depth > cfg.tuberosity_band_m[0]) & (depth < cfg.tuberosity_band_m[1])
    rim = (depth > cfg.condyle_band_m[0]) & (depth < cfg.condyle_band_m[1])
    return {"tibial_tuberosity": extreme_vertex(v, x, band, "tibial tuberosity"),
            "posterior_shank": extreme_vertex(v, -x, band, "posterior shank"),
            "lateral_tibial_condyle": extreme_vertex(v, z, rim, "lateral tibial condyle"),
            "medial_tibial_condyle": extreme_vertex(v, -z, rim, "medial tibial condyle")}
