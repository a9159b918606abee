"""OpenSim ``Function`` elements, evaluated with numpy (no OpenSim install needed).

A CustomJoint's ``TransformAxis`` and a ``CoordinateCouplerConstraint`` map coordinate
values through one of these. The ones OpenSim models use in practice are here:
``Constant``, ``LinearFunction``, ``PolynomialFunction``, ``SimmSpline``,
``NaturalCubicSpline``, ``PiecewiseLinearFunction``, ``PiecewiseConstantFunction`` and
``MultiplierFunction``. ``SimmSpline`` is OpenSim's default spline: the cubic spline of
Forsythe, Malcolm & Moler (*Computer Methods for Mathematical Computations*, 1977), whose
end conditions match the third derivative of the cubic through the four end knots, with
linear extrapolation outside the knots; it is checked against OpenSim's own in
``tests/export/test_osim_model.py``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["OsimFunction", "parse_function", "FUNCTION_TAGS"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class OsimFunction:
    """One scalar function of one coordinate value.

    Attributes
    ----------
    kind : str
        The OpenSim element name (``"LinearFunction"``, ``"SimmSpline"`` …).
    x, y : numpy.ndarray
        Knots (splines, piecewise functions); empty otherwise.
    coefficients : numpy.ndarray
        ``LinearFunction`` (slope, intercept), ``PolynomialFunction`` (highest order first),
        ``Constant`` (its value); spline coefficients ``(b, c, d)`` stacked for splines.
    inner : OsimFunction or None
        The wrapped function of a ``MultiplierFunction``.
    scale : float
        The ``MultiplierFunction`` scale (1 otherwise).
    """

    kind: str
    x: Array
    y: Array
    coefficients: Array
    inner: "OsimFunction | None" = None
    scale: float = 1.0

    def __call__(self, value: ArrayLike) -> Array:
        """The function at ``value`` (any shape)."""
        v = np.asarray(value, dtype=float)
        k = self.kind
        if k == "Constant":
            return np.full_like(v, self.coefficients[0])
        if k == "LinearFunction":
            return self.coefficients[0] * v + self.coefficients[1]
        if k == "PolynomialFunction":
            return np.polyval(self.coefficients, v)
        if k == "MultiplierFunction":
            return self.scale * self.inner(v)  # type: ignore[misc]
        if k == "PiecewiseLinearFunction":
            # OpenSim extrapolates with the end segments' slopes.
            out = np.interp(v, self.x, self.y)
            if self.x.size >= 2:
                lo, hi = v < self.x[0], v > self.x[-1]
                s0 = (self.y[1] - self.y[0]) / (self.x[1] - self.x[0])
                s1 = (self.y[-1] - self.y[-2]) / (self.x[-1] - self.x[-2])
                out = np.where(lo, self.y[0] + s0 * (v - self.x[0]), out)
                out = np.where(hi, self.y[-1] + s1 * (v - self.x[-1]), out)
            return out
        if k == "PiecewiseConstantFunction":
            i = np.clip(np.searchsorted(self.x, v, side="right") - 1, 0, self.x.size - 1)
            return self.y[i]
        # Cubic splines: y_i + b_i dx + c_i dx^2 + d_i dx^3 on each interval, linear outside.
        b, c, d = self.coefficients
        x, y = self.x, self.y
        i = np.clip(np.searchsorted(x, v, side="right") - 1, 0, x.size - 2)
        dx = v - x[i]
        out = y[i] + dx * (b[i] + dx * (c[i] + dx * d[i]))
        out = np.where(v < x[0], y[0] + b[0] * (v - x[0]), out)
        return np.where(v > x[-1], y[-1] + b[-1] * (v - x[-1]), out)


def _fmm_spline(x: Array, y: Array) -> Array:
    """Coefficients ``(b, c, d)`` of the Forsythe-Malcolm-Moler cubic spline (OpenSim's SimmSpline)."""
    n = x.size
    b, c, d = np.zeros(n), np.zeros(n), np.zeros(n)
    if n == 2:
        b[:] = (y[1] - y[0]) / (x[1] - x[0])
        return np.stack([b, c, d])
    nm1 = n - 1
    d[0] = x[1] - x[0]
    c[1] = (y[1] - y[0]) / d[0]
    for i in range(1, nm1):
        d[i] = x[i + 1] - x[i]
        b[i] = 2.0 * (d[i - 1] + d[i])
        c[i + 1] = (y[i + 1] - y[i]) / d[i]
        c[i] = c[i + 1] - c[i]
    # End conditions: third derivatives at the ends from divided differences (n >= 4).
    b[0] = -d[0]
    b[nm1] = -d[n - 2]
    c[0] = 0.0
    c[nm1] = 0.0
    if n > 3:
        c[0] = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0])
        c[nm1] = c[n - 2] / (x[nm1] - x[n - 3]) - c[n - 3] / (x[n - 2] - x[n - 4])
        c[0] = c[0] * d[0] * d[0] / (x[3] - x[0])
        c[nm1] = -c[nm1] * d[n - 2] * d[n - 2] / (x[nm1] - x[n - 4])
    for i in range(1, n):  # forward elimination
        t = d[i - 1] / b[i - 1]
        b[i] -= t * d[i - 1]
        c[i] -= t * c[i - 1]
    c[nm1] /= b[nm1]  # back substitution
    for i in range(n - 2, -1, -1):
        c[i] = (c[i] - d[i] * c[i + 1]) / b[i]
    b[nm1] = (y[nm1] - y[n - 2]) / d[n - 2] + d[n - 2] * (c[n - 2] + 2.0 * c[nm1])
    for i in range(nm1):
        b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i])
        d[i] = (c[i + 1] - c[i]) / d[i]
        c[i] = 3.0 * c[i]
    c[nm1] = 3.0 * c[nm1]
    d[nm1] = d[n - 2]
    return np.stack([b, c, d])


def _natural_spline(x: Array, y: Array) -> Array:
    """Coefficients ``(b, c, d)`` of the natural cubic spline (zero second derivative at the ends)."""
    from scipy.interpolate import CubicSpline

    cs = CubicSpline(x, y, bc_type="natural")
    d3, c2, b1, _ = cs.c  # scipy: highest power first, per interval
    b = np.append(b1, cs(x[-1], 1))
    c = np.append(c2, 0.0)
    d = np.append(d3, 0.0)
    return np.stack([b, c, d])


def _numbers(el: ET.Element, tag: str, where: str) -> Array:
    txt = el.findtext(tag)
    if txt is None:
        raise InputError(f"{where}: <{el.tag}> has no <{tag}>")
    try:
        return np.array([float(t) for t in txt.split()], dtype=float)
    except ValueError:
        raise InputError(f"{where}: <{el.tag}><{tag}>: expected numbers, got {txt.strip()[:60]!r}") from None


FUNCTION_TAGS = ("Constant", "LinearFunction", "PolynomialFunction", "SimmSpline", "NaturalCubicSpline",
                 "PiecewiseLinearFunction", "PiecewiseConstantFunction", "MultiplierFunction")


def parse_function(el: ET.Element, where: str) -> OsimFunction:
    """An :class:`OsimFunction` from its XML element (``<LinearFunction>`` …).

    Raises
    ------
    InputError
        An unsupported function type or malformed numbers, naming ``where``.
    """
    k = el.tag
    empty = np.zeros(0)
    if k == "Constant":
        return OsimFunction(k, empty, empty, _numbers(el, "value", where)[:1])
    if k == "LinearFunction":
        co = _numbers(el, "coefficients", where)
        if co.size != 2:
            raise InputError(f"{where}: LinearFunction: expected 2 coefficients (slope, intercept), got {co.size}")
        return OsimFunction(k, empty, empty, co)
    if k == "PolynomialFunction":
        return OsimFunction(k, empty, empty, _numbers(el, "coefficients", where))
    if k == "MultiplierFunction":
        inner_el = el.find("function")
        inner = None
        if inner_el is not None and len(inner_el):
            inner = parse_function(inner_el[0], where)
        else:
            inner = next((parse_function(c, where) for c in el if c.tag in FUNCTION_TAGS), None)
        if inner is None:
            raise InputError(f"{where}: MultiplierFunction without an inner function")
        scale = float(el.findtext("scale", "1"))
        return OsimFunction(k, empty, empty, empty, inner, scale)
    if k in ("SimmSpline", "NaturalCubicSpline", "PiecewiseLinearFunction", "PiecewiseConstantFunction"):
        x, y = _numbers(el, "x", where), _numbers(el, "y", where)
        if x.size != y.size or x.size < 2 or np.any(np.diff(x) <= 0):
            raise InputError(f"{where}: {k}: expected as many x as y values (at least 2), x increasing; "
                             f"got {x.size} x and {y.size} y")
        if k == "SimmSpline":
            return OsimFunction(k, x, y, _fmm_spline(x, y))
        if k == "NaturalCubicSpline":
            return OsimFunction(k, x, y, _natural_spline(x, y))
        return OsimFunction(k, x, y, empty)
    raise InputError(f"{where}: unsupported OpenSim function <{k}>; supported: {', '.join(FUNCTION_TAGS)}")
