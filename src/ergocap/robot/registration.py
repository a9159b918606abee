"""The human in the robot frame (thesis 4.2, Eq. 1).

At the calibration pose the operator's left hand rests on the handle and the operator
faces the robot along the RCS x axis, so ``q_RCS_VCS`` is a known 180° turn about z
(both frames z up). The translation is not calibrated once: it is re-synchronised from
the guiding hand every human sample, ``r(t) = p_handle(t) − R p_guide_VCS(t)``, which
pins the guiding hand onto the handle and removes the IMU position drift the thesis
fights this way. Then ``p_RCS_i = R p_VCS_i + r(t)`` (Eq. 1).

``q_RCS_VCS`` may also be *measured*: :func:`fit_registration` fits the yaw (and the
mean translation) to a capture of guide-hand positions (VCS) and handle positions (RCS)
taken while the operator moves the handle about.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import CalibrationError, InputError
from ..io.files import read_json_file
from ..rotations import as_matrix, from_axis_angle, normalize
from ._jit import jit

__all__ = ["Registration", "GuidePoint", "fit_registration", "register_arm_kernel", "FORMAT", "VERSION"]

Array = NDArray[np.float64]
FORMAT = "ergocap.cobot_registration"
VERSION = 1


@jit
def register_arm_kernel(points_VCS: Array, R_RCS_VCS: Array, ee_position: Array, ee_rotation: Array,
                        handle_offset: Array, resync: bool, r_fixed: Array, arm_RCS: Array) -> bool:
    """Eq. 1 for one human sample: the arm rows 0-3 of ``points_VCS`` (5, 3) into ``arm_RCS`` (4, 3).

    With ``resync`` the translation puts row 4 (the guiding-hand grasp point) on the handle
    ``ee_position + ee_rotation · handle_offset``; else it is ``r_fixed``. False when the
    translation is not finite (no guiding hand in the sample).
    """
    r = np.empty(3)
    for k in range(3):
        if resync:
            h = ee_position[k]
            g = 0.0
            for m in range(3):
                h += ee_rotation[k, m] * handle_offset[m]
                g += R_RCS_VCS[k, m] * points_VCS[4, m]
            r[k] = h - g
        else:
            r[k] = r_fixed[k]
    ok = np.isfinite(r[0]) and np.isfinite(r[1]) and np.isfinite(r[2])
    for i in range(4):
        for k in range(3):
            acc = r[k]
            for m in range(3):
                acc += R_RCS_VCS[k, m] * points_VCS[i, m]
            arm_RCS[i, k] = acc
    return ok


@dataclass(frozen=True)
class GuidePoint:
    """Where on the guiding hand the handle is held: a fraction from one body point to another.

    Attributes
    ----------
    start, end : str
        Body point names (``ergocap.body`` points, VCS positions of the kinematics stage).
    fraction : float
        0 = ``start``, 1 = ``end``; the palm is about 0.4 from the wrist to the fingertip.
    """

    start: str = "left_wrist"
    end: str = "left_fingertip"
    fraction: float = 0.4

    def to_dict(self) -> dict[str, Any]:
        return {"from": self.start, "to": self.end, "fraction": self.fraction}


@dataclass
class Registration:
    """``T_RCS_VCS(t)`` of Eq. 1: a fixed rotation and a translation synced to the handle.

    Attributes
    ----------
    q_RCS_VCS : numpy.ndarray, shape (4,)
        Orientation of VCS in RCS.
    handle_offset_m : numpy.ndarray, shape (3,)
        The grasp point on the handle in the end-effector frame (0: the TCP itself).
    guide : GuidePoint
    resync : bool
        True (thesis): translation from the guiding hand every sample. False: the fixed
        ``r_RCS_VCS_m`` (a suit without the guiding arm).
    r_RCS_VCS_m : numpy.ndarray, shape (3,)
        The fixed translation when ``resync`` is False (and the fit's mean translation).
    method : str
        What gave ``q_RCS_VCS``: ``"calibration pose (180° about z)"``, ``"fit"``, ...
    quality : dict
        Fit residuals when measured.
    """

    q_RCS_VCS: Array = field(default_factory=lambda: from_axis_angle([0.0, 0.0, 1.0], math.pi))
    handle_offset_m: Array = field(default_factory=lambda: np.zeros(3))
    guide: GuidePoint = field(default_factory=GuidePoint)
    resync: bool = True
    r_RCS_VCS_m: Array = field(default_factory=lambda: np.zeros(3))
    method: str = "calibration pose: operator facing the robot, 180° about z"
    quality: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.q_RCS_VCS = normalize(np.asarray(self.q_RCS_VCS, dtype=float))
        self.handle_offset_m = np.asarray(self.handle_offset_m, dtype=float).reshape(3)
        self.r_RCS_VCS_m = np.asarray(self.r_RCS_VCS_m, dtype=float).reshape(3)
        #: Rotation matrix RCS ← VCS, computed once (the cycle multiplies by it).
        self.R_RCS_VCS: Array = as_matrix(self.q_RCS_VCS)

    @classmethod
    def from_yaw_deg(cls, yaw_deg: float, **kw: Any) -> "Registration":
        """The operator's heading relative to the robot: ``q_RCS_VCS`` a turn of ``yaw_deg`` about z."""
        return cls(q_RCS_VCS=from_axis_angle([0.0, 0.0, 1.0], math.radians(yaw_deg)),
                   method=kw.pop("method", f"calibration pose: {yaw_deg:g}° about z"), **kw)

    # -- Eq. 1 --------------------------------------------------------------------------------
    def handle_position(self, ee_position: Array, ee_rotation: Array) -> Array:
        """The grasp point in RCS from the end-effector pose."""
        return ee_position + ee_rotation @ self.handle_offset_m

    def translation(self, guide_VCS: Array, handle_RCS: Array) -> Array:
        """``r(t)``: the translation that puts the guiding hand on the handle (or the fixed one)."""
        if not self.resync:
            return self.r_RCS_VCS_m
        return handle_RCS - self.R_RCS_VCS @ guide_VCS

    def to_rcs(self, points_VCS: Array, r: Array) -> Array:
        """Eq. 1: ``p_RCS = R p_VCS + r`` for points ``(..., 3)``."""
        return np.asarray(points_VCS) @ self.R_RCS_VCS.T + r

    # -- artifact ------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        yaw = 2.0 * math.degrees(math.atan2(self.q_RCS_VCS[3], self.q_RCS_VCS[0]))
        return {
            "format": FORMAT, "version": VERSION,
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "units": {"q_RCS_VCS": "unit quaternion [w, x, y, z]", "handle_offset_m": "m, end-effector frame",
                      "r_RCS_VCS_m": "m, RCS"},
            "q_RCS_VCS": [float(x) for x in self.q_RCS_VCS],
            "yaw_deg": yaw,
            "handle_offset_m": [float(x) for x in self.handle_offset_m],
            "guide": self.guide.to_dict(),
            "resync": self.resync,
            "r_RCS_VCS_m": [float(x) for x in self.r_RCS_VCS_m],
            "method": self.method,
            "quality": self.quality,
            "domain": "the robot base frame (z up, robot on a floor-parallel surface) and the operator standing "
                      "where the calibration was made; VCS of the same body calibration",
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "Registration":
        """Read a registration JSON.

        Raises
        ------
        InputError
            Naming the file and the field when it is not a registration.
        """
        d = read_json_file(path, "cobot registration file")
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise InputError(f"cobot registration file {path}: format must be {FORMAT!r}")
        if d.get("version") != VERSION:
            raise InputError(f"cobot registration file {path}: version {d.get('version')!r} unsupported; expected {VERSION}")

        def vec(key: str, n: int, default: list[float] | None = None) -> Array:
            v = d.get(key, default)
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                a = np.zeros(0)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise InputError(f"cobot registration file {path}: {key}: expected {n} finite numbers, got {v!r}")
            return a

        q = vec("q_RCS_VCS", 4)
        if abs(np.linalg.norm(q) - 1.0) > 1e-6:
            raise InputError(f"cobot registration file {path}: q_RCS_VCS is not a unit quaternion (norm {np.linalg.norm(q):.6f})")
        g = d.get("guide", {}) or {}
        try:
            guide = GuidePoint(str(g.get("from", "left_wrist")), str(g.get("to", "left_fingertip")),
                               float(g.get("fraction", 0.4)))
        except (TypeError, ValueError):
            raise InputError(f"cobot registration file {path}: guide: expected from, to (point names) and fraction") from None
        return cls(q_RCS_VCS=q, handle_offset_m=vec("handle_offset_m", 3, [0.0, 0.0, 0.0]), guide=guide,
                   resync=bool(d.get("resync", True)), r_RCS_VCS_m=vec("r_RCS_VCS_m", 3, [0.0, 0.0, 0.0]),
                   method=str(d.get("method", "file")), quality=dict(d.get("quality", {}) or {}))


def fit_registration(guide_VCS: Array, handle_RCS: Array, min_spread_m: float = 0.05, **kw: Any) -> Registration:
    """Measure ``q_RCS_VCS`` (a yaw: both frames are z up) from guide-hand and handle positions.

    Parameters
    ----------
    guide_VCS : numpy.ndarray, shape (N, 3)
        Guiding-hand grasp point from the kinematics stage.
    handle_RCS : numpy.ndarray, shape (N, 3)
        The handle position from the robot's forward kinematics at the same instants.
    min_spread_m : float
        The handle must move at least this far (RMS, horizontally) for the yaw to be defined.

    Returns
    -------
    Registration
        With ``method="fit"``, ``r_RCS_VCS_m`` the least-squares translation, and the RMS
        residual in ``quality``.

    Raises
    ------
    CalibrationError
        If the capture has too few finite samples or no horizontal motion.
    """
    p = np.asarray(guide_VCS, dtype=float)
    h = np.asarray(handle_RCS, dtype=float)
    if p.shape != h.shape or p.ndim != 2 or p.shape[1] != 3:
        raise CalibrationError(f"registration fit: expected two (N, 3) arrays, got {p.shape} and {h.shape}")
    ok = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(h), axis=1)
    p, h = p[ok], h[ok]
    if len(p) < 3:
        raise CalibrationError(f"registration fit: {len(p)} finite samples; need at least 3")
    pc, hc = p - p.mean(0), h - h.mean(0)
    spread = float(np.sqrt((hc[:, :2] ** 2).sum(1).mean()))
    if spread < min_spread_m:
        raise CalibrationError(f"registration fit: the handle moved {spread:.3f} m RMS horizontally; "
                               f"need at least {min_spread_m} m to see the operator's heading")
    # Planar Kabsch: maximise sum h·(R p) over the yaw.
    yaw = math.atan2(float((hc[:, 1] * pc[:, 0] - hc[:, 0] * pc[:, 1]).sum()),
                     float((hc[:, 0] * pc[:, 0] + hc[:, 1] * pc[:, 1]).sum()))
    reg = Registration.from_yaw_deg(math.degrees(yaw), method="fit", **kw)
    r = (h - p @ reg.R_RCS_VCS.T).mean(0)
    res = h - (p @ reg.R_RCS_VCS.T + r)
    reg.r_RCS_VCS_m = r
    reg.quality = {"n_samples": int(len(p)), "residual_rms_m": float(np.sqrt((res ** 2).sum(1).mean())),
                   "handle_spread_m": spread}
    return reg
