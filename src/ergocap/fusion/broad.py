"""Reader of BROAD trials (Laidig et al. 2021, CC-BY-4.0): one IMU with optical ground truth.

Fields: ``imu_gyr`` (rad/s), ``imu_acc`` (m/s²), ``imu_mag`` (µT), ``opt_quat``
(``q_ENU_IMU``, w x y z, NaN where markers were lost), ``movement`` (bool, the
samples the benchmark scores), attribute ``sampling_rate`` (Hz).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.recording import InputError, Recording

__all__ = ["read_broad"]


def read_broad(path: str | Path) -> Recording:
    """Read a BROAD ``.hdf5`` trial into a one-sensor :class:`Recording`.

    Returns
    -------
    Recording
        Raw ``acc``, ``gyr``, ``mag``; ``quat`` NaN (nothing fused yet). The optical
        reference is in ``source["opt_quat"]`` (N, 4) and ``source["movement"]`` (N,).

    Raises
    ------
    InputError
        Missing fields or attribute, mismatched lengths (naming the file and field).
    """
    import h5py

    p = Path(path)
    try:
        f = h5py.File(p, "r")
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except OSError as e:
        raise InputError(f"{p}: not an HDF5 file ({e})") from None
    with f:
        missing = [k for k in ("imu_gyr", "imu_acc", "imu_mag") if k not in f]
        if missing:
            raise InputError(f"{p}: missing field(s) {missing}; a BROAD trial has imu_gyr, imu_acc, imu_mag, opt_quat, movement")
        if "sampling_rate" not in f.attrs:
            raise InputError(f"{p}: missing attribute 'sampling_rate'")
        rate = float(np.asarray(f.attrs["sampling_rate"]).reshape(()))
        arrs = {k: np.asarray(f[k][()], dtype=float) for k in ("imu_gyr", "imu_acc", "imu_mag")}
        n = len(arrs["imu_gyr"])
        for k, a in arrs.items():
            if a.shape != (n, 3):
                raise InputError(f"{p}: field {k!r} has shape {a.shape}, expected ({n}, 3)")
        opt = np.asarray(f["opt_quat"][()], dtype=float) if "opt_quat" in f else np.full((n, 4), np.nan)
        mov = np.asarray(f["movement"][()], dtype=bool) if "movement" in f else np.ones(n, bool)
        if opt.shape != (n, 4) or mov.shape != (n,):
            raise InputError(f"{p}: opt_quat/movement lengths do not match imu_gyr ({n} samples)")
    return Recording(
        np.arange(n) / rate, (p.stem,), np.full((n, 1, 4), np.nan), rate,
        acc=arrs["imu_acc"][:, None], gyr=arrs["imu_gyr"][:, None], mag=arrs["imu_mag"][:, None],
        source={"format": "broad_hdf5", "path": str(p), "acc_unit": "m/s^2", "gyr_unit": "rad/s", "mag_unit": "uT",
                "ecs": "ENU", "opt_quat": opt, "movement": mov},
    )
