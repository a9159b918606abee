"""Sensor error model of a tri-axial accelerometer, gyroscope or magnetometer (thesis 1.4).

The thesis (Eq. 3, 4 and 10) models every instrument with nine parameters: three
scale factors ``k``, three biases ``b`` and three non-orthogonality angles
``θyz, θzy, θzx`` collected in the upper-triangular matrix of Eq. 3::

    T⁻¹ = [[1, -θyz,  θzy],
           [0,    1, -θzx],
           [0,    0,    1]]

    a⁰ = K T (aˢ - b)          (Eq. 10)    aˢ = (K T)⁻¹ a⁰ + b   (Eq. 4)

Units. The thesis's scale factors are *sensitivities*: Eq. 12 defines
``k_i = (a_up - a_down) / 2g`` (raw units per physical unit, e.g. 470 LSB per m/s² in
Table 4). For Eq. 4 and 10 to be dimensionally right the ``K`` written there must be
``diag(1 / k_i)``; ergocap keeps the sensitivity ``k`` of Eq. 12 as the stored
parameter (:attr:`SensorErrorModel.scale`) and builds::

    M = R · diag(1/k) · T          physical = M @ (raw - bias)
    raw = M⁻¹ @ physical + bias    (the simulator's direction, Eq. 4)

``R`` (:attr:`SensorErrorModel.rotation`) is identity in the thesis's model, whose
orthogonal frame has its x axis on the sensor's x axis and its y axis in the sensor's
x-y plane (Fig. 5). A general calibration (for example the Ferraris method, whose
misalignment matrix has nine entries) also rotates the orthogonalised axes onto the
case frame; :meth:`SensorErrorModel.from_matrix` splits such a matrix by a QR
decomposition into that rotation and the thesis's six scale / angle parameters, so
every 3×3 map with positive determinant is represented exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["SensorErrorModel", "T_inverse", "T_matrix"]

Array = NDArray[np.float64]


def T_inverse(theta_yz: float, theta_zy: float, theta_zx: float) -> Array:
    """The non-orthogonality matrix ``T⁻¹`` of thesis Eq. 3.

    Parameters
    ----------
    theta_yz, theta_zy, theta_zx : float
        Non-orthogonality angles in radians (``θij``: rotation of the i-th
        non-orthogonal axis about the j-th orthogonal axis).

    Returns
    -------
    numpy.ndarray, shape (3, 3)
    """
    return np.array([[1.0, -theta_yz, theta_zy], [0.0, 1.0, -theta_zx], [0.0, 0.0, 1.0]])


def T_matrix(theta_yz: float, theta_zy: float, theta_zx: float) -> Array:
    """``T``, the inverse of :func:`T_inverse` (closed form, unit upper triangular)."""
    a, b, c = -theta_yz, theta_zy, -theta_zx
    return np.array([[1.0, -a, a * c - b], [0.0, 1.0, -c], [0.0, 0.0, 1.0]])


def _vec3(v: ArrayLike, name: str) -> Array:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"{name} must have 3 components, got shape {np.shape(v)}")
    return a


@dataclass
class SensorErrorModel:
    """Scale, bias and non-orthogonality of one tri-axial instrument (thesis Eq. 3-4, 10).

    Attributes
    ----------
    scale : numpy.ndarray, shape (3,)
        Sensitivities ``k_x, k_y, k_z`` in raw units per physical unit (thesis Eq. 12).
    bias : numpy.ndarray, shape (3,)
        Biases ``b_x, b_y, b_z`` in raw units (thesis Eq. 13).
    theta_yz, theta_zy, theta_zx : float
        Non-orthogonality angles in radians (thesis Eq. 3).
    rotation : numpy.ndarray, shape (3, 3)
        Rotation from the orthogonalised sensor axes to the case frame TRF; identity
        in the thesis's model.
    unit : str
        Unit of the physical side (``"m/s^2"``, ``"rad/s"``, ``"uT"``).
    raw_unit : str
        Unit of the raw side (``"LSB"``, ``"deg/s"``, ``"m/s^2"`` …).
    scale_u, bias_u, theta_u : numpy.ndarray, shape (3,), optional
        Standard uncertainties of ``scale``, ``bias`` and ``(θyz, θzy, θzx)`` where the
        method gives them, in the parameters' own units; None when unknown.
    """

    scale: Array
    bias: Array
    theta_yz: float = 0.0
    theta_zy: float = 0.0
    theta_zx: float = 0.0
    rotation: Array = field(default_factory=lambda: np.eye(3))
    unit: str = ""
    raw_unit: str = ""
    scale_u: Array | None = None
    bias_u: Array | None = None
    theta_u: Array | None = None

    def __post_init__(self) -> None:
        self.scale = _vec3(self.scale, "scale")
        self.bias = _vec3(self.bias, "bias")
        if not np.all(np.isfinite(self.scale)) or np.any(self.scale == 0):
            raise ValueError(f"scale factors must be finite and non-zero, got {self.scale}")
        if not np.all(np.isfinite(self.bias)):
            raise ValueError(f"biases must be finite, got {self.bias}")
        self.theta_yz, self.theta_zy, self.theta_zx = (float(self.theta_yz), float(self.theta_zy), float(self.theta_zx))
        if not np.all(np.isfinite(self.thetas)):
            raise ValueError(f"non-orthogonality angles must be finite, got {self.thetas}")
        R = np.asarray(self.rotation, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) <= 0:
            raise ValueError("rotation must be a proper 3x3 rotation matrix")
        self.rotation = R
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            if not np.all(np.isfinite(self.matrix())):
                raise ValueError(f"scale factors {self.scale} give a non-finite calibration matrix")
        for name in ("scale_u", "bias_u", "theta_u"):
            v = getattr(self, name)
            if v is not None:
                setattr(self, name, _vec3(v, name))

    # -- parameters ---------------------------------------------------------------
    @property
    def thetas(self) -> Array:
        """``(θyz, θzy, θzx)`` in radians."""
        return np.array([self.theta_yz, self.theta_zy, self.theta_zx])

    @classmethod
    def identity(cls, unit: str = "", raw_unit: str = "", factor: float = 1.0) -> "SensorErrorModel":
        """The model that only converts units: ``physical = raw / factor``.

        Parameters
        ----------
        factor : float
            Raw units per physical unit (e.g. ``180/π`` for deg/s → rad/s).
        """
        return cls(scale=np.full(3, float(factor)), bias=np.zeros(3), unit=unit, raw_unit=raw_unit)

    # -- the affine map -----------------------------------------------------------
    def matrix(self) -> Array:
        """The 3×3 ``M`` with ``physical = M @ (raw - bias)``: ``R · diag(1/k) · T``."""
        return self.rotation @ (np.diag(1.0 / self.scale) @ T_matrix(*self.thetas))

    def apply(self, raw: ArrayLike) -> Array:
        """Physical values from raw samples.

        Parameters
        ----------
        raw : array_like, shape (..., 3)
            Raw readings, last axis x, y, z; NaN stays NaN.

        Returns
        -------
        numpy.ndarray, shape (..., 3)
        """
        raw = np.asarray(raw, dtype=float)
        if raw.shape[-1] != 3:
            raise ValueError(f"raw samples need a last axis of length 3, got shape {raw.shape}")
        return (raw - self.bias) @ self.matrix().T

    def raw_from_physical(self, physical: ArrayLike) -> Array:
        """Raw readings that a sensor with this error would give (thesis Eq. 4), for simulators.

        Parameters
        ----------
        physical : array_like, shape (..., 3)
            True values in the case frame, physical unit.

        Returns
        -------
        numpy.ndarray, shape (..., 3)
            Unquantised raw values (round and clip them to mimic an ADC).
        """
        p = np.asarray(physical, dtype=float)
        if p.shape[-1] != 3:
            raise ValueError(f"physical samples need a last axis of length 3, got shape {p.shape}")
        # raw - b = T⁻¹ diag(k) Rᵀ p
        Minv = T_inverse(*self.thetas) @ np.diag(self.scale) @ self.rotation.T
        return p @ Minv.T + self.bias

    @classmethod
    def from_matrix(cls, M: ArrayLike, bias: ArrayLike, unit: str = "", raw_unit: str = "") -> "SensorErrorModel":
        """The model whose :meth:`matrix` is ``M`` (exactly, for ``det M > 0``).

        ``M = Q U`` (QR decomposition, diagonal of ``U`` made positive), then
        ``U = diag(1/k) T``: ``k`` from the diagonal, the angles from ``T``'s upper
        triangle and ``rotation = Q``.

        Parameters
        ----------
        M : array_like, shape (3, 3)
            ``physical = M @ (raw - bias)``.
        bias : array_like, shape (3,)
            In raw units.

        Raises
        ------
        ValueError
            If ``M`` is singular or mirrors (``det M <= 0``: a swapped or inverted axis
            is a wiring or axis-mapping error, not a calibration).
        """
        M = np.asarray(M, dtype=float)
        if M.shape != (3, 3) or not np.all(np.isfinite(M)):
            raise ValueError(f"M must be a finite 3x3 matrix, got shape {M.shape}")
        d = np.linalg.det(M)
        if not d > 0:
            raise ValueError(f"M must have a positive determinant (got {d:.3g}); a mirrored axis is not a calibration")
        Q, U = np.linalg.qr(M)
        s = np.sign(np.diag(U))
        Q, U = Q * s, s[:, None] * U
        inv_k = np.diag(U).copy()
        T = U / inv_k[:, None]
        # T = [[1, θyz, θyz θzx - θzy], [0, 1, θzx], [0, 0, 1]] (inverse of Eq. 3)
        theta_yz, theta_zx = T[0, 1], T[1, 2]
        theta_zy = theta_yz * theta_zx - T[0, 2]
        return cls(scale=1.0 / inv_k, bias=bias, theta_yz=theta_yz, theta_zy=theta_zy, theta_zx=theta_zx,
                   rotation=Q, unit=unit, raw_unit=raw_unit)

    # -- serialisation ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready parameters with units, uncertainties and the equivalent affine map."""
        def p(value: Any, unit: str, u: Any) -> dict[str, Any]:
            out: dict[str, Any] = {"value": _plain(value), "unit": unit}
            out["uncertainty"] = None if u is None else _plain(u)
            return out

        ru, pu = self.raw_unit or "raw", self.unit or "physical"
        tu = [None, None, None] if self.theta_u is None else list(self.theta_u)
        return {
            "matrix": [[float(x) for x in row] for row in self.matrix()],
            "bias": [float(x) for x in self.bias],
            "unit": self.unit,
            "raw_unit": self.raw_unit,
            "parameters": {
                "scale": p(self.scale, f"{ru} per {pu}", self.scale_u),
                "bias": p(self.bias, ru, self.bias_u),
                "theta_yz": p(self.theta_yz, "rad", tu[0]),
                "theta_zy": p(self.theta_zy, "rad", tu[1]),
                "theta_zx": p(self.theta_zx, "rad", tu[2]),
                "rotation": {"value": [[float(x) for x in row] for row in self.rotation],
                             "unit": "rotation matrix, orthogonalised sensor axes -> case frame"},
            },
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "instrument") -> "SensorErrorModel":
        """Parse :meth:`to_dict` output, or a bare ``{"matrix", "bias", "unit"}`` affine map.

        Raises
        ------
        ValueError
            Naming ``where`` and the field when something is missing or malformed.
        """
        if not isinstance(d, dict):
            raise ValueError(f"{where}: expected an object, got {type(d).__name__}")
        try:
            par = d.get("parameters")
            unit, raw_unit = d.get("unit", ""), d.get("raw_unit", "")
            if not isinstance(unit, str) or not isinstance(raw_unit, str):
                raise ValueError("'unit' and 'raw_unit' must be strings")
            if par is not None and not isinstance(par, dict):
                raise ValueError("'parameters' must be an object")
            if par:
                def entry(k: str) -> dict[str, Any]:
                    e = par[k]
                    if not isinstance(e, dict):
                        raise ValueError(f"parameters.{k} must be an object with 'value'")
                    return e

                def val(k: str) -> Any:
                    return _numeric(entry(k)["value"], f"parameters.{k}.value")

                def unc(k: str) -> Any:
                    u = entry(k).get("uncertainty")
                    return None if u is None else _numeric(u, f"parameters.{k}.uncertainty")

                tu = [unc(k) for k in ("theta_yz", "theta_zy", "theta_zx")]
                m = cls(
                    scale=val("scale"), bias=val("bias"), theta_yz=val("theta_yz"), theta_zy=val("theta_zy"),
                    theta_zx=val("theta_zx"),
                    rotation=np.asarray(_numeric(entry("rotation")["value"], "parameters.rotation.value")
                                        if "rotation" in par else np.eye(3), dtype=float),
                    unit=unit, raw_unit=raw_unit, scale_u=unc("scale"), bias_u=unc("bias"),
                    theta_u=None if any(t is None for t in tu) else tu,
                )
                if "matrix" in d and not np.allclose(m.matrix(), np.asarray(_numeric(d["matrix"], "matrix"), float),
                                                     rtol=1e-9, atol=1e-12):
                    raise ValueError("'matrix' disagrees with 'parameters' (edited by hand?)")
                return m
            return cls.from_matrix(np.asarray(_numeric(d["matrix"], "matrix"), float),
                                   np.asarray(_numeric(d["bias"], "bias"), float), unit, raw_unit)
        except KeyError as e:
            raise ValueError(f"{where}: missing field {e.args[0]!r}") from None
        except (TypeError, ValueError, AttributeError, np.linalg.LinAlgError) as e:
            raise ValueError(f"{where}: {e}") from None


def _numeric(v: Any, name: str) -> Any:
    """``v`` if it is a number or a (nested) list of numbers of one shape, else ValueError naming ``name``."""
    if isinstance(v, bool):
        raise ValueError(f"{name}: expected numbers, got {v!r}")
    if isinstance(v, (int, float)):
        return v
    if isinstance(v, list) and len(v) <= 16:
        items = [_numeric(x, name) for x in v]
        shapes = {np.shape(x) for x in items}
        if len(shapes) > 1:
            raise ValueError(f"{name}: rows of different lengths")
        return items
    raise ValueError(f"{name}: expected numbers, got {str(v)[:60]!r}")


def _plain(v: Any) -> Any:
    a = np.asarray(v, dtype=float)
    return float(a) if a.ndim == 0 else [float(x) for x in a.reshape(-1)]
