"""Skin markers over bony landmarks: the marker sets, the skin model, placement, CSV files.

What is simulated (``place_markers``), for a landmark vertex ``p`` with outward unit
normal ``n`` on the bone:

    marker = p + (tissue + r_marker + δt) n + palpation + noise

* ``tissue`` — the nominal soft-tissue thickness over that landmark (per marker, in the
  marker set), ``r_marker`` the marker's radius: the marker centre sits on the skin, off
  the bone along its normal. Training and ``--from-mesh`` use exactly this, with
  ``δt = 0`` and no noise.
* ``δt ~ N(0, tissue_sd_m)`` — how much thicker or thinner the tissue is on this subject
  (the sum is kept ≥ 0).
* ``palpation ~ N(0, palpation_sd_m)`` in each direction of the tangent plane — where the
  examiner puts the marker around the true prominence.
* ``noise ~ N(0, noise_sd_m)`` per coordinate — the motion-capture reconstruction, and the
  soft-tissue artefact of a static trial.

All lengths in metres; marker CSV files are in millimetres (``x_mm`` columns) or metres
(``x_m``), said by the header.
"""

from __future__ import annotations

import csv
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError, InputError

__all__ = ["Marker", "MARKER_SETS", "marker_set", "SkinModel", "place_markers", "read_markers_csv",
           "write_markers_csv"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Marker:
    """A skin marker: its name, the bone and landmark it sits over, and the tissue under it."""

    name: str
    bone: str
    landmark: str
    tissue_m: float


#: Marker sets over the landmarks of ``ergocap.knee.landmarks``. ``thesis4`` is the
#: thesis's minimal set (5.5.1: the two epicondyles and two proximal shank markers);
#: ``knee6`` adds the tibial condyle rims at the joint line, palpable on every knee.
#: Tissue thicknesses are nominal adult values: thin over the epicondyles, the
#: tuberosity and the condyles, the calf under the posterior shank marker.
MARKER_SETS: dict[str, tuple[Marker, ...]] = {
    "thesis4": (
        Marker("KNL", "femur", "lateral_epicondyle", 0.006),
        Marker("KNM", "femur", "medial_epicondyle", 0.008),
        Marker("SHPA", "tibia", "tibial_tuberosity", 0.004),
        Marker("SHPP", "tibia", "posterior_shank", 0.025),
    ),
}
MARKER_SETS["knee6"] = MARKER_SETS["thesis4"] + (
    Marker("TCL", "tibia", "lateral_tibial_condyle", 0.006),
    Marker("TCM", "tibia", "medial_tibial_condyle", 0.008),
)


def marker_set(name: str) -> tuple[Marker, ...]:
    """The markers of a named set (:data:`MARKER_SETS`); :class:`ConfigError` if unknown."""
    try:
        return MARKER_SETS[name]
    except KeyError:
        raise ConfigError(f"marker set {name!r}: expected one of {', '.join(MARKER_SETS)}") from None


@dataclass(frozen=True)
class SkinModel:
    """How far skin markers are from the bone and how they scatter (metres); see the module."""

    marker_radius_m: float = 0.007
    tissue_sd_m: float = 0.0
    palpation_sd_m: float = 0.0
    noise_sd_m: float = 0.0

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"skin model {k} = {v}: expected a non-negative length in metres")

    @property
    def is_exact(self) -> bool:
        """True when markers land exactly at their nominal place (training, ``--from-mesh``)."""
        return self.tissue_sd_m == 0 and self.palpation_sd_m == 0 and self.noise_sd_m == 0

    def equivalent_noise_sd_m(self, floor_m: float = 0.0001) -> float:
        """The per-coordinate SD the scatter amounts to (the noise to tell a prediction):
        ``sqrt(noise² + (tissue² + 2 palpation²) / 3)``, at least ``floor_m``."""
        v = self.noise_sd_m**2 + (self.tissue_sd_m**2 + 2.0 * self.palpation_sd_m**2) / 3.0
        return float(max(np.sqrt(v), floor_m))

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def place_markers(points: ArrayLike, normals: ArrayLike, tissue_m: ArrayLike, skin: SkinModel | None = None,
                  rng: np.random.Generator | None = None) -> Array:
    """Marker centres over landmark points (see the module for the model).

    Parameters
    ----------
    points, normals : array_like, shape (..., M, 3)
        Landmark points on the bone and their outward unit normals.
    tissue_m : array_like, shape (M,)
        Nominal tissue thickness over each landmark.
    skin : SkinModel, optional
        Exact placement (no scatter) by default.
    rng : numpy.random.Generator, optional
        Needed when the skin model scatters.

    Returns
    -------
    numpy.ndarray, shape (..., M, 3)
    """
    skin = skin or SkinModel()
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    t = np.broadcast_to(np.asarray(tissue_m, float), p.shape[:-1]) + skin.marker_radius_m
    if skin.is_exact:
        return p + t[..., None] * n
    if rng is None:
        raise ConfigError("a scattering skin model needs a random generator (rng)")
    t = np.maximum(t + rng.normal(0.0, skin.tissue_sd_m, t.shape), 0.0) if skin.tissue_sd_m else t
    out = p + t[..., None] * n
    if skin.palpation_sd_m:
        # Two tangent directions per normal: any vector not parallel to n, then cross products.
        a = np.where(np.abs(n[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
        e1 = np.cross(n, a)
        e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
        e2 = np.cross(n, e1)
        g = rng.normal(0.0, skin.palpation_sd_m, p.shape[:-1] + (2,))
        out = out + g[..., :1] * e1 + g[..., 1:] * e2
    if skin.noise_sd_m:
        out = out + rng.normal(0.0, skin.noise_sd_m, out.shape)
    return out


_UNITS = {"mm": 1e-3, "m": 1.0}


def read_markers_csv(path: str | Path) -> dict[str, Array]:
    """Read marker positions: a header ``marker,x_mm,y_mm,z_mm`` (or ``x_m``…), one marker a row.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        Marker name → position (3,) in metres, in the file's frame.

    Raises
    ------
    InputError
        Missing file, a header without units, a non-numeric cell, a repeated marker.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise InputError(f"marker file {p} does not exist") from None
    except OSError as e:
        raise InputError(f"marker file {p}: cannot read: {e.strerror}") from None
    rows = [r for r in csv.reader(text.splitlines()) if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise InputError(f"marker file {p}: empty")
    head = [c.strip().lower() for c in rows[0]]
    unit = None
    for u in _UNITS:
        if head[1:4] == [f"x_{u}", f"y_{u}", f"z_{u}"]:
            unit = _UNITS[u]
    if len(head) < 4 or head[0] not in ("marker", "name") or unit is None:
        raise InputError(f"marker file {p} line 1: expected the header 'marker,x_mm,y_mm,z_mm' "
                         f"(or x_m,y_m,z_m), got {','.join(rows[0])!r}")
    out: dict[str, Array] = {}
    for i, r in enumerate(rows[1:], start=2):
        if len(r) < 4:
            raise InputError(f"marker file {p} line {i}: expected a name and three coordinates")
        name = r[0].strip()
        try:
            xyz = np.array([float(c) for c in r[1:4]]) * unit
        except ValueError:
            raise InputError(f"marker file {p} line {i}: coordinates {r[1:4]} are not numbers") from None
        if not np.all(np.isfinite(xyz)):
            raise InputError(f"marker file {p} line {i}: marker {name} has a missing (NaN) coordinate")
        if name.upper() in (k.upper() for k in out):
            raise InputError(f"marker file {p} line {i}: marker {name} appears twice")
        out[name] = xyz
    return out


def write_markers_csv(path: str | Path, markers: dict[str, ArrayLike], comment: str | None = None) -> None:
    """Write markers (metres in) as ``marker,x_mm,y_mm,z_mm``."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {comment}"] if comment else []
    lines.append("marker,x_mm,y_mm,z_mm")
    for k, v in markers.items():
        x = np.asarray(v, float) * 1e3
        lines.append(f"{k},{x[0]:.4f},{x[1]:.4f},{x[2]:.4f}")
    p.write_text("\n".join(lines) + "\n")

