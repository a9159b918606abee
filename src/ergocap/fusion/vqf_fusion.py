"""Orientation from calibrated raw IMU data with VQF (Laidig & Seel 2023).

Frame convention, checked on BROAD (``tests/imu_calibration/test_fusion.py``): VQF's
quaternion ``^S_E q`` is the orientation of the sensor S in its earth frame E and maps
sensor vectors to E, i.e. ergocap's ``q_ECS_TRF``. With a magnetometer (9D) E is
East-North-Up: rotated into it, BROAD's magnetometer points north (+y) and down, and
the online 9D error against BROAD's ENU ground truth equals the published figures with
no alignment. Without one (6D), E is z-up with the heading of the first samples —
arbitrary, so 6D results need a heading alignment before comparison with a reference.

Bad samples never go into the filter unnoticed: a sample with a non-finite gyroscope
reading is a gap (NaN orientation, the filter holds its state); non-finite
accelerometer or magnetometer readings skip that correction only (VQF skips all-zero
vectors by design); samples at a saturation limit are flagged.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..imu_calibration.artifact import recording_unit
from ..io.recording import InputError, Recording
from ..frames import EarthFrame
from .stream import prepare_block

__all__ = ["FusionResult", "fuse", "MODES"]

MODES = ("6d", "9d")


@dataclass
class FusionResult:
    """Output of :func:`fuse`.

    Attributes
    ----------
    recording : Recording
        The input with ``quat`` = ``q_ECS_TRF`` (ECS ENU for 9D), NaN in gaps, and
        ``earth`` naming the frame (9D: the frame the ``vqf9d`` heading methods make,
        shared by every sensor; 6D: each sensor's own); ``source["fusion"]`` describes it.
    mag_disturbed : numpy.ndarray of bool, shape (N, S)
        VQF's magnetic disturbance detection per sample, once the filter has a magnetic
        reference (all False in 6D). VQF's own flag (``magDistDetected``) also reads True
        from the start until it accepts its first reference field, which needs the
        sensor to turn (at least ``magNewMinGyr`` = 20°/s for ``magNewFirstTime`` = 5 s
        of a consistent field): a take that starts at rest is "disturbed" for as long
        as it rests (48 s, 26 % of BROAD's undisturbed trial 02). Those samples are
        :attr:`mag_reference_pending`, not disturbed (docs/validation.md, "Fusion on BROAD").
    mag_reference_pending : numpy.ndarray of bool, shape (N, S)
        Samples before the online filter accepted its first magnetic reference (all
        False offline, whose backward pass has one from the start, and in 6D).
    rest : numpy.ndarray of bool, shape (N, S)
        Rest detected (gyroscope bias is being estimated).
    bias_rad_s : numpy.ndarray, shape (N, S, 3)
        Gyroscope bias estimate.
    invalid : numpy.ndarray of bool, shape (N, S)
        Samples with a non-finite reading of any used instrument.
    saturated : numpy.ndarray of bool, shape (N, S)
        Samples at a saturation limit of any used instrument.
    """

    recording: Recording
    mag_disturbed: NDArray[np.bool_]
    rest: NDArray[np.bool_]
    bias_rad_s: NDArray[np.float64]
    invalid: NDArray[np.bool_]
    saturated: NDArray[np.bool_]
    mag_reference_pending: NDArray[np.bool_] | None = None

    def magnetic_summary(self) -> dict[str, Any]:
        """Per sensor: when the magnetic reference was acquired and the share of samples disturbed after it."""
        out: dict[str, Any] = {}
        rate = self.recording.rate_hz
        pend = self.mag_reference_pending if self.mag_reference_pending is not None else np.zeros_like(self.mag_disturbed)
        for j, sid in enumerate(self.recording.sensor_ids):
            n_p = int(pend[:, j].sum())
            after = ~pend[:, j]
            out[sid] = {"reference_acquired_s": None if n_p == len(pend) else n_p / rate,
                        "disturbed_fraction_after_reference": float(self.mag_disturbed[after, j].mean()) if after.any()
                        else None,
                        "vqf_flag_fraction": float((self.mag_disturbed[:, j] | pend[:, j]).mean())}
        return out


def _saturated(a: np.ndarray, full_scale: float | None, run: int = 3, min_ratio: float = 4.0) -> np.ndarray:
    """Per-sample flag: at ``|a| >= full_scale``, or held at the extreme value ``run`` times in a row.

    Without a known full scale, a saturated axis shows as a flat top at the limit, and
    the limit (the same for the three axes of an instrument) is then the largest (or
    smallest) value of the whole array; so only the global extremes are checked, on
    the flat, contiguous array: the check must cost next to nothing beside the filter.
    ``a`` must be finite.
    """
    flat = a.reshape(-1)
    if full_scale is not None:
        return np.any(np.abs(a) >= full_scale, axis=1)
    out = np.zeros(len(a), bool)
    # A still sensor holds its values too (gravity on one axis, quantised): a limit is
    # only a saturation when it is well above the typical |a| (x1.5 for an
    # accelerometer, which reads 1 g at rest; x4 for a gyroscope, which reads noise).
    typical = None
    for lim in (flat.max(), flat.min()):
        at = flat == lim
        if lim == 0 or np.count_nonzero(at) < run:  # clean data hits its extreme once
            continue
        if typical is None:
            typical = float(np.median(np.linalg.norm(a[:: max(1, len(a) // 1000)], axis=1)))
        if abs(lim) < min_ratio * typical:
            continue
        at = at.reshape(a.shape)
        for k in range(a.shape[1]):
            d = np.diff(np.concatenate([[0], at[:, k].astype(np.int8), [0]]))
            for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
                if e - s >= run:
                    out[s:e] = True
    return out


def _check_units(rec: Recording, mode: str, where: str) -> None:
    acc_u, gyr_u = recording_unit(rec, "acc"), recording_unit(rec, "gyr")
    if acc_u != "m/s^2":
        raise InputError(f"{where}: field 'acc' is in {acc_u!r}; fusion needs m/s^2 (apply an IMU calibration first)")
    if gyr_u != "rad/s":
        raise InputError(f"{where}: field 'gyr' is in {gyr_u!r}; fusion needs rad/s (apply an IMU calibration first)")
    if mode == "9d" and rec.mag is None:
        raise InputError(f"{where}: 9D fusion needs magnetometer data ('mag'); use --mode 6d")


def fuse(rec: Recording, mode: str = "9d", offline: bool = False, params: dict[str, Any] | None = None,
         full_scale: dict[str, float] | None = None) -> FusionResult:
    """Fuse gyroscope, accelerometer (and magnetometer) into ``q_ECS_TRF`` with VQF.

    Parameters
    ----------
    rec : Recording
        Calibrated data: ``acc`` in m/s², ``gyr`` in rad/s (``source`` units), ``mag``
        in any unit (VQF uses directions and relative norms only).
    mode : {"6d", "9d"}
    offline : bool
        ``vqf.offlineVQF`` (acausal, forward-backward) instead of the online filter.
    params : dict, optional
        VQF parameters (``tauAcc``, ``tauMag``, ``magDistRejectionEnabled`` …).
    full_scale : dict, optional
        ``{"acc": m/s², "gyr": rad/s}`` saturation limits for the ``saturated`` flag.

    Returns
    -------
    FusionResult

    Raises
    ------
    InputError
        Wrong units, missing instruments, an accelerometer that does not read gravity
        (a unit slip such as g for m/s²), no valid sample.
    """
    from vqf import VQF, offlineVQF

    if mode not in MODES:
        raise InputError(f"fusion mode {mode!r}: expected one of {MODES}")
    where = str(rec.source.get("path", "recording"))
    if rec.acc is None or rec.gyr is None:
        raise InputError(f"{where}: fusion needs accelerometer and gyroscope data")
    _check_units(rec, mode, where)
    n, s = rec.n_samples, len(rec.sensor_ids)
    use_mag = mode == "9d"
    fs = full_scale or {}
    params = dict(params or {})
    Ts = 1.0 / rec.rate_hz
    # Per-sensor outputs are stacked at the end (a view for one sensor): copying
    # VQF's arrays into preallocated (N, S, ...) buffers costs more than the checks.
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("quat", "mag_dist", "rest", "bias", "invalid", "saturated",
                                                         "pending")}
    for j in range(s):
        gyr, acc, mag, gbad, abad, mbad = prepare_block(rec.gyr[:, j], rec.acc[:, j], rec.mag[:, j] if use_mag else None)
        if gbad.all():
            raise InputError(f"{where}: sensor {rec.sensor_ids[j]!r}: no finite gyroscope sample")
        # A unit slip (g or LSB for m/s²) would give a confident wrong inclination.
        # (Subsample before selecting: a boolean index copies the whole array.)
        step = max(1, n // 2000)
        sub = acc[::step][~abad[::step]]  # gap rows are zeros now: leave them out
        g_med = float(np.median(np.linalg.norm(sub, axis=1))) if len(sub) else np.nan
        if not 7.0 < g_med < 12.5:
            raise InputError(
                f"{where}: sensor {rec.sensor_ids[j]!r}: median |acc| is {g_med:.3g}, not gravity (9.81 m/s^2): wrong unit "
                "or uncalibrated data"
            )
        # Gaps were zeroed by prepare_block: a zero rate holds the orientation, and VQF
        # skips all-zero accelerometer / magnetometer samples.
        if offline:
            out = offlineVQF(gyr, acc, mag, Ts, params)
        else:
            out = VQF(Ts, **params).updateBatch(gyr, acc, mag)
        q = out["quat9D"] if use_mag else out["quat6D"]
        if gbad.any():
            q[gbad] = np.nan
        cols["quat"].append(q)
        flag = np.asarray(out["magDistDetected"], bool) if use_mag else np.zeros(n, bool)
        # Until the online filter accepts its first reference field its flag is its initial
        # True ("no reference yet"), not a disturbance: the first False marks the acceptance.
        ok = np.flatnonzero(~flag)
        pending = np.zeros(n, bool)
        if use_mag and not offline:
            pending[: ok[0] if ok.size else n] = True
        cols["mag_dist"].append(flag & ~pending)
        cols["pending"].append(pending)
        cols["rest"].append(out["restDetected"])
        cols["bias"].append(out["bias"])
        cols["invalid"].append(gbad | abad | mbad)
        cols["saturated"].append(_saturated(gyr, fs.get("gyr"), min_ratio=4.0) | _saturated(acc, fs.get("acc"), min_ratio=1.5))
    st = {k: (v[0][:, None] if s == 1 else np.stack(v, axis=1)) for k, v in cols.items()}
    quat, mag_dist, rest, bias, invalid, saturated, pending = (st[k] for k in cols)
    source = dict(rec.source)
    source["ecs"] = "ENU" if use_mag else "VQF6D"  # 6D: z up, heading of the first samples
    # 9D: every sensor fused against gravity and magnetic north, the frame the vqf9d
    # heading methods make; 6D: each sensor's own gyroscope heading (not shared).
    earth = EarthFrame("vqf9d_offline" if offline else "vqf9d", "ENU") if use_mag else EarthFrame("sensor", "ENU")
    source["fusion"] = {"filter": "vqf", "mode": mode, "offline": offline, "params": params,
                        "n_invalid": int(invalid.sum()), "n_saturated": int(saturated.sum()),
                        "mag_disturbed_fraction": float(mag_dist.mean()) if use_mag else None,
                        "mag_reference_pending_fraction": float(pending.mean()) if use_mag else None}
    return FusionResult(replace(rec, quat=quat, source=source, earth=earth), mag_dist, rest, bias, invalid, saturated,
                        pending)
