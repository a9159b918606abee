"""C3D optical marker trajectories, through ``ezc3d``."""

from __future__ import annotations

import gzip
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ._text import is_gzip
from .recording import InputError, MarkerRecording

__all__ = ["read_c3d"]

FORMAT = "c3d"
_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "dm": 0.1, "in": 0.0254}


def _param(c: dict, group: str, name: str, where: str):
    try:
        return c["parameters"][group][name]["value"]
    except KeyError:
        raise InputError(f"{where}: parameter {group}:{name} missing; expected it in every C3D file") from None


def read_c3d(path: str | Path) -> MarkerRecording:
    """Read the 3-D points (markers) of a C3D file.

    Parameters
    ----------
    path : str or Path
        ``.c3d`` (a gzipped file is decompressed to a temporary copy first).

    Returns
    -------
    MarkerRecording
        Positions in metres (scaled from ``POINT:UNITS``), labels from ``POINT:LABELS``
        (and ``LABELS2``… for more than 255 points), ``rate_hz`` from ``POINT:RATE``,
        ``time_s`` from 0 at the first frame (``source["first_frame"]`` is the file's
        frame number). A marker sample with a negative residual (the C3D flag for "not
        seen") or exactly ``(0, 0, 0)`` is NaN.

    Raises
    ------
    InputError
        If the file is missing, not a C3D file, or lacks the POINT parameters.
    """
    import ezc3d  # local import: only marker readers need it

    where = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{where}: no such file")
    with tempfile.TemporaryDirectory() as tmp:
        if is_gzip(p):
            plain = Path(tmp) / p.name.removesuffix(".gz")
            with gzip.open(p, "rb") as fin, open(plain, "wb") as fout:
                shutil.copyfileobj(fin, fout)
            p = plain
        try:
            c = ezc3d.c3d(str(p))
        except Exception as e:  # ezc3d raises plain RuntimeError/IOError on bad files
            raise InputError(f"{where}: not a readable C3D file ({e})") from None
    labels = list(_param(c, "POINT", "LABELS", where))
    k = 2
    while f"LABELS{k}" in c["parameters"]["POINT"]:
        labels += list(c["parameters"]["POINT"][f"LABELS{k}"]["value"])
        k += 1
    labels = [str(s).strip() for s in labels]
    pts = np.asarray(c["data"]["points"], dtype=float)  # (4, M, N)
    m = pts.shape[1]
    labels = labels[:m]
    if len(labels) < m:
        raise InputError(f"{where}: POINT:LABELS has {len(labels)} names for {m} points")
    units = str(_param(c, "POINT", "UNITS", where)[0]).strip().lower() if m else "m"
    if units not in _TO_M:
        raise InputError(f"{where}: POINT:UNITS = {units!r}: expected one of {list(_TO_M)}")
    rate = float(np.ravel(_param(c, "POINT", "RATE", where))[0])
    if not rate > 0:
        raise InputError(f"{where}: POINT:RATE = {rate}: expected a positive frame rate")
    xyz = np.transpose(pts[:3], (2, 1, 0)) * _TO_M[units]  # (N, M, 3)
    res = np.asarray(c["data"]["meta_points"]["residuals"], dtype=float)[0].T  # (N, M)
    lost = (res < 0) | np.all(xyz == 0, axis=-1) | ~np.all(np.isfinite(xyz), axis=-1)
    xyz[lost] = np.nan
    n = xyz.shape[0]
    if len(set(labels)) != len(labels):
        dup = sorted({s for s in labels if labels.count(s) > 1})
        raise InputError(f"{where}: POINT:LABELS repeats {dup}; expected unique marker names")
    return MarkerRecording(
        time_s=np.arange(n) / rate,
        labels=tuple(labels),
        positions_m=xyz,
        rate_hz=rate,
        source={
            "format": FORMAT,
            "files": [where],
            "units_in_file": units,
            "first_frame": int(c["header"]["points"]["first_frame"]),
            "residuals": res,
        },
    )
