"""Stop-gap readers used by the validation until ``ergocap.io`` provides them.

:func:`read_c3d` prefers ``ergocap.io.c3d.read_c3d`` and falls back to a minimal ezc3d
reader; :func:`read_movella_dot_trial` prefers ``ergocap.io`` readers when they exist and
falls back to a minimal Movella DOT CSV parser. Both return the in-memory types of
:mod:`ergocap.io.recording`, so callers do not change when the real readers land.
"""

from __future__ import annotations

import glob
import os
from pathlib import Path

import numpy as np

from ..io.recording import InputError, MarkerRecording, Recording, check_quaternions

__all__ = ["read_c3d", "read_movella_dot_trial"]


def _read_c3d_ezc3d(path: str | os.PathLike[str]) -> MarkerRecording:
    import ezc3d

    c = ezc3d.c3d(str(path))
    p = c["parameters"]["POINT"]
    labels = [str(s).strip() for s in p["LABELS"]["value"]]
    rate = float(np.atleast_1d(p["RATE"]["value"])[0])
    unit = str(np.atleast_1d(p["UNITS"]["value"])[0]).strip().lower()
    scale = {"mm": 1e-3, "m": 1.0, "cm": 1e-2}.get(unit)
    if scale is None:
        raise InputError(f"{path}: POINT:UNITS {unit!r} not understood (expected mm, cm or m)")
    pts = np.asarray(c["data"]["points"], dtype=float)  # (4, M, N)
    xyz = np.transpose(pts[:3], (2, 1, 0)) * scale  # (N, M, 3)
    # A residual < 0 marks an invalid sample in C3D; exact zeros are also "not seen".
    res = c["data"].get("meta_points", {}).get("residuals") if "meta_points" in c["data"] else None
    bad = np.all(xyz == 0.0, axis=-1)
    if res is not None:
        res = np.asarray(res, dtype=float)
        if res.shape == (1, pts.shape[1], pts.shape[2]):
            bad |= (res[0].T < 0)
    xyz[bad] = np.nan
    n = xyz.shape[0]
    first = int(c["header"]["points"]["first_frame"])
    return MarkerRecording(
        time_s=np.arange(n) / rate, labels=tuple(labels), positions_m=xyz, rate_hz=rate,
        source={"format": "c3d", "files": [str(path)], "first_frame": first},
    )


def read_c3d(path: str | os.PathLike[str]) -> MarkerRecording:
    """Read a C3D file into a :class:`MarkerRecording` (metres, lab frame, NaN where not seen).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    MarkerRecording
    """
    try:
        from ..io.c3d import read_c3d as _real  # type: ignore[attr-defined]
    except ImportError:
        return _read_c3d_ezc3d(path)
    return _real(path)


def _read_dot_csv(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    with open(path, encoding="utf-8-sig") as fh:
        lines = fh.read().splitlines()
    i = 0
    while i < len(lines) and not lines[i].startswith("PacketCounter"):
        i += 1
    if i == len(lines):
        raise InputError(f"{path}: no 'PacketCounter,...' header line found (not a Movella DOT CSV?)")
    cols = [c.strip() for c in lines[i].split(",") if c.strip()]
    data = np.genfromtxt(lines[i + 1:], delimiter=",", dtype=float)
    data = np.atleast_2d(data)[:, : len(cols)]
    col = {c: k for k, c in enumerate(cols)}
    pc = data[:, col["PacketCounter"]].astype(np.int64)
    t_us = data[:, col["SampleTimeFine"]]
    q = data[:, [col["Quat_W"], col["Quat_X"], col["Quat_Y"], col["Quat_Z"]]]
    acc = data[:, [col["Acc_X"], col["Acc_Y"], col["Acc_Z"]]]
    gyr = np.deg2rad(data[:, [col["Gyr_X"], col["Gyr_Y"], col["Gyr_Z"]]])  # DOT exports deg/s
    return pc, t_us, q, acc, gyr


def _read_movella_fallback(folder: str | os.PathLike[str], sensors: tuple[str, ...]) -> Recording:
    files = []
    for s in sensors:
        hits = sorted(glob.glob(os.path.join(str(folder), f"{s}_*.csv")))
        if not hits:
            raise InputError(f"{folder}: no Movella DOT file matching {s}_*.csv")
        files.append(hits[0])
    parts = [_read_dot_csv(f) for f in files]
    # Align on SampleTimeFine (µs, shared clock of a synchronised DOT session).
    t0 = max(p[1][0] for p in parts)
    t1 = min(p[1][-1] for p in parts)
    dt_us = float(np.median(np.diff(parts[0][1])))
    n = int(np.floor((t1 - t0) / dt_us + 0.5)) + 1
    grid = t0 + dt_us * np.arange(n)
    quat = np.full((n, len(sensors), 4), np.nan)
    acc = np.full((n, len(sensors), 3), np.nan)
    gyr = np.full((n, len(sensors), 3), np.nan)
    for j, (pc, t, q, a, g) in enumerate(parts):
        k = np.rint((t - t0) / dt_us).astype(np.int64)
        ok = (k >= 0) & (k < n)
        quat[k[ok], j] = q[ok]
        acc[k[ok], j] = a[ok]
        gyr[k[ok], j] = g[ok]
    quat = check_quaternions(quat, str(folder))
    return Recording(
        time_s=(grid - t0) * 1e-6, sensor_ids=sensors, quat=quat, rate_hz=1e6 / dt_us, acc=acc, gyr=gyr,
        source={"format": "movella_dot", "files": files, "ecs": "ENU", "reader": "validation fallback"},
    )


def read_movella_dot_trial(folder: str | os.PathLike[str], sensors: tuple[str, ...] = ("1TRK", "3RUA", "4RLA", "5RHA")) -> Recording:
    """Read the Movella DOT CSV files of one trial folder into one :class:`Recording`.

    Parameters
    ----------
    folder : path-like
        Folder holding ``<sensor>_<mac>_<date>_<time>.csv`` files.
    sensors : tuple of str
        File-name prefixes, in the column order wanted; they become the sensor ids.

    Returns
    -------
    Recording
        ``q_ECS_TRF`` on the common ``SampleTimeFine`` clock (ENU fusion frame).
    """
    return _read_movella_fallback(Path(folder), tuple(sensors))
