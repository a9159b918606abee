"""VQF as a stage: one online update over a block of samples, with explicit per-sensor state.

:func:`ergocap.fusion.fuse` (online) is :class:`FusionStream` over the whole recording,
and the live pipeline calls the same :meth:`FusionStream.update` on each block of
frames as it arrives, so batch and live orientations are the same numbers by
construction (``vqf.VQF.updateBatch`` is the filter's per-sample update in a loop; a
split stream resumes exactly where it stopped: ``tests/imu_calibration/test_fusion.py``).

A sample with a non-finite gyroscope reading is a gap: the filter is fed a zero rate
(it holds its orientation) and the output is NaN. Non-finite accelerometer or
magnetometer readings are fed as zeros, which VQF skips for that correction only.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["FusionStream", "prepare_block"]

Array = NDArray[np.float64]


def _zero_bad(x: Array) -> tuple[Array, NDArray[np.bool_]]:
    """``(x with non-finite rows set to 0, bad-row mask)``; no copy when every row is finite."""
    if np.isfinite(np.sum(x)):
        return x, np.zeros(x.shape[0], bool)
    bad = ~np.isfinite(x).all(axis=1)
    x = x.copy()
    x[bad] = 0.0
    return x, bad


def prepare_block(gyr: Array, acc: Array, mag: Array | None) -> tuple[Array, Array, Array | None, NDArray[np.bool_],
                                                                    NDArray[np.bool_], NDArray[np.bool_]]:
    """One sensor's ``(B, 3)`` samples as VQF takes them, and the rows that were not finite.

    Returns ``(gyr, acc, mag, gyr_bad, acc_bad, mag_bad)``: non-finite rows zeroed (a zero
    rate holds the orientation; VQF skips all-zero accelerometer and magnetometer
    vectors), C-contiguous float64. The batch :func:`~ergocap.fusion.fuse` and
    :class:`FusionStream` both go through here, so a gap means the same in both.
    """
    g, gbad = _zero_bad(np.ascontiguousarray(gyr, dtype=float))
    a, abad = _zero_bad(np.ascontiguousarray(acc, dtype=float))
    if mag is None:
        return g, a, None, gbad, abad, np.zeros(g.shape[0], bool)
    m, mbad = _zero_bad(np.ascontiguousarray(mag, dtype=float))
    return g, a, m, gbad, abad, mbad


class FusionStream:
    """Online VQF for the S sensors of one suit.

    Parameters
    ----------
    sensor_ids : sequence of str
        Names for messages, one per column of the blocks.
    rate_hz : float
        Sample rate of the stream (VQF's ``Ts = 1 / rate_hz``).
    mode : {"9d", "6d"}
    params : dict, optional
        VQF parameters (``tauAcc``, ``tauMag``, …).
    """

    def __init__(self, sensor_ids: Sequence[str], rate_hz: float, mode: str = "9d",
                 params: dict[str, Any] | None = None) -> None:
        from vqf import VQF

        if mode not in ("9d", "6d"):
            raise InputError(f"fusion mode {mode!r}: expected 9d or 6d")
        if not (rate_hz > 0 and np.isfinite(rate_hz)):
            raise InputError(f"fusion needs a positive sample rate, got {rate_hz!r}")
        self.sensor_ids = tuple(sensor_ids)
        self.rate_hz = float(rate_hz)
        self.mode = mode
        self.params = dict(params or {})
        self._filters = [VQF(1.0 / self.rate_hz, **self.params) for _ in self.sensor_ids]
        self.samples = 0
        #: Per sensor, samples the filter flagged as magnetically disturbed so far.
        self.mag_disturbed = np.zeros(len(self.sensor_ids), dtype=np.int64)

    def update(self, gyr_rad_s: Array, acc_m_s2: Array, mag: Array | None = None) -> Array:
        """Fuse one block of samples.

        Parameters
        ----------
        gyr_rad_s, acc_m_s2 : numpy.ndarray, shape (B, S, 3)
        mag : numpy.ndarray, shape (B, S, 3), optional
            Required in 9D (any unit: VQF uses directions and relative norms).

        Returns
        -------
        numpy.ndarray, shape (B, S, 4)
            ``q_ECS_TRF`` (ECS = East-North-Up in 9D; z up with the first samples'
            heading in 6D); NaN where the gyroscope sample is missing.
        """
        g = np.asarray(gyr_rad_s, dtype=float)
        a = np.asarray(acc_m_s2, dtype=float)
        s = len(self.sensor_ids)
        if g.ndim != 3 or g.shape[1:] != (s, 3) or a.shape != g.shape:
            raise InputError(f"fusion block: expected gyr and acc of shape (B, {s}, 3), got {g.shape} and {a.shape}")
        use_mag = self.mode == "9d"
        if use_mag:
            if mag is None:
                raise InputError("9D fusion needs magnetometer samples with every block")
            m = np.asarray(mag, dtype=float)
            if m.shape != g.shape:
                raise InputError(f"fusion block: mag has shape {m.shape}, expected {g.shape}")
        out = np.empty(g.shape[:2] + (4,))
        key = "quat9D" if use_mag else "quat6D"
        for j, f in enumerate(self._filters):
            gj, aj, mj, gbad, _, _ = prepare_block(g[:, j], a[:, j], m[:, j] if use_mag else None)
            r = f.updateBatch(gj, aj, mj)
            q = r[key]
            if gbad.any():
                q[gbad] = np.nan
            out[:, j] = q
            if use_mag:
                self.mag_disturbed[j] += int(np.count_nonzero(r["magDistDetected"]))
        self.samples += g.shape[0]
        return out
