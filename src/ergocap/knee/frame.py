"""Bone reference frames, the side of a leg, and the platonic pose distance (thesis Eq. 1).

A :class:`Frame` is an origin and three unit axes written in the parent (mesh, lab)
coordinates: ``x`` anterior, ``y`` proximal, ``z`` lateral, as in Tables 1-7 of the
thesis. Because ``z`` points laterally on *both* legs (which "normalises the difference
between right and left knee"), a left-leg frame is left-handed (``det(axes) = -1``); a
relative rotation between two frames of one leg is still a proper rotation, so
misalignments are quaternions either way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError, UsageError

__all__ = ["SIDES", "Frame", "check_side", "frame_y_first", "frame_z_first", "lateral_direction", "platonic_distance", "unit"]

Array = NDArray[np.float64]

SIDES = ("right", "left")


def check_side(side: str) -> str:
    """Return ``side`` if it is ``"right"`` or ``"left"``; raise :class:`UsageError` otherwise."""
    if side not in SIDES:
        raise UsageError(f"side {side!r}: expected 'right' or 'left'")
    return side


def unit(v: ArrayLike, what: str = "vector") -> Array:
    """``v / |v|``; a zero vector is an :class:`InputError` (a degenerate bone geometry)."""
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if not n > 1e-12:
        raise InputError(f"{what} is degenerate (zero length)")
    return v / n


def lateral_direction(anterior: ArrayLike, proximal: ArrayLike, side: str) -> Array:
    """The lateral unit vector of a leg from its anterior and proximal directions.

    For a right leg lateral is the subject's right, ``anterior × proximal`` (ISB: x
    anterior, y up, z right); for a left leg the opposite.
    """
    a, p = unit(anterior, "anterior direction"), unit(proximal, "proximal direction")
    lat = np.cross(a, p) if check_side(side) == "right" else np.cross(p, a)
    return unit(lat, "lateral direction (anterior parallel to proximal)")


@dataclass(frozen=True)
class Frame:
    """An anatomical frame: ``origin`` (m) and ``axes`` (columns x, y, z) in parent coordinates.

    ``axes`` maps frame coordinates to parent ones (``R_P_F`` in ergocap's notation).
    """

    origin: Array
    axes: Array

    @property
    def handedness(self) -> int:
        """+1 for a right-handed triad, -1 for a left-handed one (left legs)."""
        return 1 if np.linalg.det(self.axes) > 0 else -1

    def local(self, p: ArrayLike) -> Array:
        """Coordinates in this frame of parent points ``p`` (shape (..., 3))."""
        return (np.asarray(p, dtype=float) - self.origin) @ self.axes

    def parent(self, p_local: ArrayLike) -> Array:
        """Parent coordinates of points given in this frame."""
        return self.origin + np.asarray(p_local, dtype=float) @ self.axes.T

    def moved(self, R: ArrayLike, t: ArrayLike) -> "Frame":
        """This frame after the rigid motion ``p -> R p + t`` of its parent coordinates."""
        R = np.asarray(R, dtype=float)
        return Frame(R @ self.origin + np.asarray(t, dtype=float), R @ self.axes)

    def pose_in(self, other: "Frame") -> tuple[Array, Array]:
        """This frame seen from ``other``: rotation ``other.axesᵀ self.axes`` and origin in ``other``."""
        return other.axes.T @ self.axes, other.local(self.origin)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: origin and axes in metres / unit vectors of the parent frame."""
        return {"origin_m": self.origin.tolist(), "x": self.axes[:, 0].tolist(), "y": self.axes[:, 1].tolist(),
                "z": self.axes[:, 2].tolist(), "handedness": self.handedness}

    @staticmethod
    def from_axes(origin: ArrayLike, x: ArrayLike, y: ArrayLike, z: ArrayLike) -> "Frame":
        """A frame from three axes (normalised; they must already be nearly orthogonal)."""
        A = np.column_stack([unit(x, "x axis"), unit(y, "y axis"), unit(z, "z axis")])
        if np.abs(A.T @ A - np.eye(3)).max() > 1e-6:
            raise InputError("frame axes are not orthogonal")
        return Frame(np.asarray(origin, dtype=float).copy(), A)


def platonic_distance(a: Frame, b: Frame, radius_m: float) -> float:
    """Distance between two poses (thesis Eq. 1, Mazzotti et al. 2016).

    ``d_p = sqrt(|o|² + 2 R² (1 - tr(R_ab) / 3))``: the RMS distance between the vertices
    of a platonic solid of circumradius ``R`` carried by each frame (equivalently any
    evenly spread points on that sphere).

    Parameters
    ----------
    a, b : Frame
        Frames of the same handedness.
    radius_m : float
        Circumradius weighting rotation against translation (the thesis: a sphere that
        envelops the knee).

    Returns
    -------
    float
        Metres.
    """
    if a.handedness != b.handedness:
        raise UsageError("platonic distance between a right- and a left-handed frame")
    R = a.axes.T @ b.axes
    o = b.origin - a.origin
    return float(np.sqrt(o @ o + 2.0 * radius_m**2 * max(0.0, 1.0 - np.trace(R) / 3.0)))


def _plane_normal_anterior(lateral_dir: Array, up_dir: Array, side: str) -> Array:
    """The unit normal of the plane spanned by a lateral and an upward vector that points anteriorly."""
    x = np.cross(up_dir, lateral_dir) if check_side(side) == "right" else np.cross(lateral_dir, up_dir)
    return unit(x, "plane normal (the three points are collinear)")


def frame_z_first(origin: ArrayLike, lateral_pt: ArrayLike, medial_pt: ArrayLike, up_pt: ArrayLike, side: str) -> Frame:
    """Tables 3 and 6: ``Z`` medial → lateral point, ``X`` normal to the plane of the three
    points pointing anteriorly, ``Y = Z ∧ X`` (right leg) / ``X ∧ Z`` (left leg).

    Parameters
    ----------
    origin : array_like, shape (3,)
    lateral_pt, medial_pt : array_like, shape (3,)
        Lateral and medial epicondyle (or knee markers).
    up_pt : array_like, shape (3,)
        The proximal point of the plane (greater trochanter).
    side : {"right", "left"}
    """
    lat, med, up = (np.asarray(p, float) for p in (lateral_pt, medial_pt, up_pt))
    Z = unit(lat - med, "medial → lateral")
    X = _plane_normal_anterior(Z, up - 0.5 * (lat + med), side)
    Y = np.cross(Z, X) if side == "right" else np.cross(X, Z)
    return Frame.from_axes(origin, X, Y, Z)


def frame_y_first(origin: ArrayLike, lateral_pt: ArrayLike, medial_pt: ArrayLike, top_pt: ArrayLike, side: str) -> Frame:
    """Tables 4 and 7: ``Y`` from the midpoint of the lateral and medial (malleolus) points
    to the top point, ``X`` normal to the plane of the three points pointing anteriorly,
    ``Z = X ∧ Y`` (right leg) / ``Y ∧ X`` (left leg).
    """
    lat, med, top = (np.asarray(p, float) for p in (lateral_pt, medial_pt, top_pt))
    Y = unit(top - 0.5 * (lat + med), "malleoli → top")
    X = _plane_normal_anterior(lat - med, Y, side)
    Z = np.cross(X, Y) if side == "right" else np.cross(Y, X)
    return Frame.from_axes(origin, X, Y, Z)
