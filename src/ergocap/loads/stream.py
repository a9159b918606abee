"""Joint loads as a stage: the derivative window and the Newton-Euler kernel over blocks of frames.

Inverse dynamics needs angular velocity and acceleration of every segment and the
acceleration of every CoM, i.e. derivatives of the kinematics. They come from one
quintic Savitzky-Golay filter (:func:`savgol_window` sets its length from the cut-off):
**centred** for every frame with a full window on both sides, and the same polynomial
evaluated off-centre for the first and last half-windows of the stream (scipy's
``mode="interp"``). A frame's moments are therefore known half a window (0.17 s at
100-120 Hz) after the frame itself.

:class:`LoadsStream` is that filter with explicit state: :meth:`~LoadsStream.update`
takes the next block of frames and returns the moments of every frame whose window is
now complete, :meth:`~LoadsStream.finish` those of the last half-window. The batch path
(:func:`ergocap.loads.compute_loads`) is one update over the whole take plus finish; the
live pipeline calls the same update on each frame as it arrives. A NaN input (a sensor
gap, a lost frame) spreads over its window: the moments near it are unset, never
extrapolated.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.signal import savgol_coeffs

from ..rotations import conjugate, multiply

__all__ = ["POLYORDER", "savgol_window", "LoadsStream", "LoadsRows"]

Array = NDArray[np.float64]

# Quintic, not cubic: a cubic fit's second derivative is only second-order accurate (a
# 0.5 Hz swing at 120 Hz lost 1.2 % of its angular acceleration); a quintic keeps it to
# < 0.1 % with the window still set by the -3 dB frequency.
POLYORDER = 5


def savgol_window(rate_hz: float, cutoff_hz: float, polyorder: int = POLYORDER) -> int:
    """Odd window length of a Savitzky-Golay filter with a given -3 dB frequency.

    Uses Schafer's (2011, IEEE Signal Proc. Mag. 28:111) approximation
    ``f_c / f_nyquist ≈ (p + 1) / (3.2 M - 4.6)`` for window ``2M + 1``: 6 Hz at 120 Hz
    gives 41 samples (0.34 s) for the quintic used here.
    """
    m = ((polyorder + 1) * (0.5 * rate_hz) / cutoff_hz + 4.6) / 3.2
    return int(2 * max(int(round(m)), (polyorder + 2) // 2) + 1)


class LoadsRows:
    """Moments of a run of consecutive frames: rows ``start .. start + len - 1`` of the stream.

    ``external_Nm`` is the part of ``torques_Nm`` due to the external wrench alone
    (zeros without a wrench; NaN wherever ``torques_Nm`` is)."""

    __slots__ = ("start", "torques_Nm", "forces_N", "external_Nm")

    def __init__(self, start: int, torques_Nm: Array, forces_N: Array, external_Nm: Array | None = None) -> None:
        self.start = start
        self.torques_Nm = torques_Nm
        self.forces_N = forces_N
        self.external_Nm = np.zeros_like(torques_Nm) if external_Nm is None else external_Nm

    def __len__(self) -> int:
        return int(self.torques_Nm.shape[0])


class LoadsStream:
    """Joint moments of one worker's frames, block by block (see the module docstring).

    Parameters
    ----------
    model : LoadsModel
        From :func:`ergocap.loads.build_loads_model`.
    rate_hz : float
        Frame rate (the filter's time step).
    cutoff_hz : float
        -3 dB frequency of the derivative filter.
    use_gyr : bool
        Angular velocity from the gyroscopes (rotated into each BCS, passed to
        :meth:`update`) instead of the differentiated orientations.
    with_wrench : bool
        Frames carry an external wrench (a NaN one is a gap); False: no external load.
    """

    def __init__(self, model, rate_hz: float, cutoff_hz: float, use_gyr: bool = False, with_wrench: bool = True) -> None:
        self.model = model
        self.dt = 1.0 / float(rate_hz)
        self.window = savgol_window(rate_hz, cutoff_hz)
        self.half = self.window // 2
        self.use_gyr = use_gyr
        self.with_wrench = with_wrench
        k = len(model.segments)
        # Buffered input rows (the whole stream until it has a full window, then the last
        # window rows: what the next centred fits and the end fits need).
        self._q = np.zeros((0, k, 4))
        self._com = np.zeros((0, k, 3))
        self._gyr = np.zeros((0, k, 3))
        self._wrench = np.zeros((0, 6))
        self.rows_in = 0  # frames pushed
        self.rows_out = 0  # frames whose moments were returned
        # Hemisphere continuity state: the last raw quaternion and the running sign flip.
        self._last_raw: Array | None = None
        self._parity = np.zeros(k, dtype=bool)
        self._coeffs: dict[tuple[int, int, int], Array] = {}
        self._external = None  # the massless model (external wrench part), built on first use

    def _c(self, window: int, deriv: int, pos: int | None) -> Array:
        key = (window, deriv, -1 if pos is None else pos)
        c = self._coeffs.get(key)
        if c is None:
            c = savgol_coeffs(window, POLYORDER, deriv=deriv, delta=self.dt, pos=pos, use="dot")
            self._coeffs[key] = c
        return c

    def _continuous(self, q: Array) -> Array:
        """Flip signs so consecutive quaternions stay in one hemisphere (q and -q are one rotation).

        A sign change between consecutive raw samples toggles the segment's flip; a gap
        (a non-finite neighbour) leaves it as it was. This is the whole take's cumulative
        rule, so the result does not depend on how the take is split into blocks."""
        prev = q[:-1] if self._last_raw is None else np.concatenate([self._last_raw[None], q[:-1]])
        d = np.sum(q[1:] * q[:-1], axis=-1) if self._last_raw is None else np.sum(q * prev, axis=-1)
        neg = np.where(np.isfinite(d), d < 0, False)
        if self._last_raw is None:
            neg = np.concatenate([np.zeros((1,) + neg.shape[1:], bool), neg])
        flips = (np.cumsum(neg, axis=0) + self._parity) % 2 == 1
        self._parity = flips[-1]
        self._last_raw = q[-1].copy()
        return np.where(flips[..., None], -q, q)

    def _fit(self, X: Array, window: int, deriv: int, pos: int | None) -> Array:
        """The filter on rows of ``X`` (R, ...): centred over every full window (pos None,
        R - window + 1 outputs) or at one window position of ``X[:window]`` (one output)."""
        flat = X.reshape(X.shape[0], -1)
        if pos is None:
            out = np.lib.stride_tricks.sliding_window_view(flat, window, axis=0) @ self._c(window, deriv, None)
        else:
            out = (self._c(window, deriv, pos) @ flat[:window])[None]
        return out.reshape((out.shape[0],) + X.shape[1:])

    def _moments(self, Q: Array, C: Array, G: Array, W: Array, rows: Array, window: int, pos: int | None) -> tuple[
            Array, Array, Array]:
        """Moments, forces and the external wrench's part of the moments of buffer rows
        ``rows`` from the buffer slices that hold their fits."""
        from .newton_euler import external_model, solve  # the kernel (imported late: newton_euler imports this module)

        if self.use_gyr:
            omega, alpha = self._fit(G, window, 0, pos), self._fit(G, window, 1, pos)
        else:
            qs = conjugate(Q[rows])
            omega = 2.0 * multiply(qs, self._fit(Q, window, 1, pos))[..., 1:]
            alpha = 2.0 * multiply(qs, self._fit(Q, window, 2, pos))[..., 1:]
        acc = self._fit(C, window, 2, pos)
        wr = W[rows] if self.with_wrench else None
        tq, fq = solve(self.model, Q[rows], omega, alpha, acc, wr)
        if wr is None:
            ext = np.where(np.isnan(tq), np.nan, 0.0)
        else:
            # The same kernel on massless segments: the wrench carried to each joint (the
            # same inputs, so its gaps are the total's).
            if self._external is None:
                self._external = external_model(self.model)
            ext = solve(self._external, Q[rows], omega, alpha, acc, wr)[0]
        return tq, fq, ext

    def update(self, q_VCS_BCS: Array, com_VCS: Array, gyr_BCS: Array | None = None,
               wrench: Array | None = None) -> LoadsRows:
        """Push the next frames; return the moments of the frames whose window is complete.

        Parameters
        ----------
        q_VCS_BCS : numpy.ndarray, shape (B, K, 4)
        com_VCS : numpy.ndarray, shape (B, K, 3)
            CoM positions (each origin's kinematics position + the rotated CoM offset).
        gyr_BCS : numpy.ndarray, shape (B, K, 3), optional
            Gyroscope rates in each BCS (used when ``use_gyr``; NaN when missing).
        wrench : numpy.ndarray, shape (B, 6), optional
            External wrench at the sensor, in the sensor frame (used when ``with_wrench``;
            NaN when missing).

        Returns
        -------
        LoadsRows
            Possibly empty; ``start`` is the stream row of its first frame.
        """
        q = np.asarray(q_VCS_BCS, dtype=float)
        b = q.shape[0]
        start = self.rows_out
        if b == 0:
            return self._rows(start, [])
        nan3 = np.full(q.shape[:2] + (3,), np.nan)
        self._q = np.concatenate([self._q, self._continuous(q)])
        self._com = np.concatenate([self._com, np.asarray(com_VCS, dtype=float)])
        self._gyr = np.concatenate([self._gyr, nan3 if gyr_BCS is None else np.asarray(gyr_BCS, dtype=float)])
        self._wrench = np.concatenate([self._wrench, np.full((b, 6), np.nan) if wrench is None
                                       else np.asarray(wrench, dtype=float).reshape(b, 6)])
        self.rows_in += b
        w, h = self.window, self.half
        Q, C, G, W = self._q, self._com, self._gyr, self._wrench
        base = self.rows_in - Q.shape[0]  # stream row of buffer row 0
        out = []
        if self.rows_out == 0 and self.rows_in >= w:
            # The stream's first half-window: the polynomial off-centre on its first window.
            for p in range(h):
                out.append(self._moments(Q, C, G, W, np.array([p]), w, p))
            self.rows_out = h
        last = self.rows_in - 1 - h  # newest frame with a full centred window
        if self.rows_out >= h and last >= self.rows_out:
            lo, hi = self.rows_out - base, last - base  # buffer rows to compute
            sl = slice(lo - h, hi + h + 1)
            out.append(self._moments(Q[sl], C[sl], G[sl], W[sl], np.arange(h, h + hi - lo + 1), w, None))
            self.rows_out = last + 1
        if self.rows_out:
            keep = min(Q.shape[0], w)
            self._q, self._com, self._gyr, self._wrench = Q[-keep:], C[-keep:], G[-keep:], W[-keep:]
        return self._rows(start, out)

    def finish(self) -> LoadsRows:
        """End of stream: the moments of the frames still waiting — the last half-window
        off-centre; a take shorter than the window uses a window as long as the take
        (odd), and one of fewer than ``POLYORDER + 2`` frames has no moments (NaN)."""
        start, n = self.rows_out, self.rows_in
        if n == start:
            return self._rows(start, [])
        Q, C, G, W = self._q, self._com, self._gyr, self._wrench
        w = self.window if n >= self.window else (n if n % 2 else n - 1)
        if n < POLYORDER + 2 or w <= POLYORDER:
            self.rows_out = n
            nan = np.full((n - start, len(self.model.names)), np.nan)
            return LoadsRows(start, nan, np.full((n - start, len(self.model.force_names)), np.nan), nan.copy())
        out = []
        h = w // 2
        if n < self.window:  # nothing went out yet: the whole short take, as the batch filter does
            for p in range(h):
                out.append(self._moments(Q[:w], C[:w], G[:w], W[:w], np.array([p]), w, p))
            if n - h > h:
                out.append(self._moments(Q, C, G, W, np.arange(h, n - h), w, None))
            start_tail = n - h
        else:
            start_tail = start
        tail = slice(Q.shape[0] - w, Q.shape[0])
        for r in range(start_tail, n):
            p = r - (n - w)
            out.append(self._moments(Q[tail], C[tail], G[tail], W[tail], np.array([p]), w, p))
        self.rows_out = n
        return self._rows(start, out)

    def _rows(self, start: int, parts: list[tuple[Array, Array, Array]]) -> LoadsRows:
        if not parts:
            return LoadsRows(start, np.zeros((0, len(self.model.names))), np.zeros((0, len(self.model.force_names))))
        return LoadsRows(start, np.concatenate([t for t, _, _ in parts]), np.concatenate([f for _, f, _ in parts]),
                         np.concatenate([e for _, _, e in parts]))
