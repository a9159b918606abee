"""Misalignment between the automatic frames of a knee MRI and the standard frames (thesis 5.3).

On full bones, the standard frames (Tables 3-4) are computed on the whole bones and the
automatic frames (Tables 1-2) on the same bones cut to the part a knee MRI holds. Their
difference is a rotation and an offset, written in the automatic frame:

* ``q_AUTO_STD`` — the orientation of the standard frame in the automatic one (ergocap
  notation: maps standard-frame vectors to automatic-frame vectors), scalar first, w ≥ 0;
* ``p_AUTO_STD`` — the standard origin in automatic-frame coordinates.

Over several legs the mean misalignment is the Markley quaternion mean and the mean
offset (Table 5); applied to a new partial knee, ``standard = automatic ∘ mean``
(:func:`apply_misalignment`). :func:`stability` is Fig. 2: the platonic distance (Eq. 1)
between the two frames as the cut grows, for slices starting at the distal-most point,
30 mm and 50 mm above it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..rotations import as_matrix, as_rotvec, canonical, from_matrix, markley_mean
from .frame import Frame, platonic_distance
from .full_frames import FullBoneConfig, femur_standard_frame, tibia_standard_frame
from .partial_frames import PartialFrameConfig, femur_partial_frame, tibia_partial_frame
from .mesh_io import split_tibia_fibula
from .slicing import cut_mesh, extent_along

__all__ = ["Misalignment", "LegMisalignment", "misalignment", "leg_misalignment", "mean_misalignment",
           "apply_misalignment", "invert_misalignment", "stability", "MisalignmentConfig"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MisalignmentConfig:
    """The cut and the weighting of Eq. 1 (metres)."""

    partial_m: float = 0.100  # the knee MRI's share of each bone ("cut almost at 100 mm")
    radius_m: float = 0.050  # Eq. 1's R: a sphere about the size of the knee
    full: FullBoneConfig = field(default_factory=FullBoneConfig)


@dataclass(frozen=True)
class Misalignment:
    """Pose of a standard frame in an automatic one (see the module)."""

    q_AUTO_STD: Array
    p_AUTO_STD_m: Array

    @property
    def angle_rad(self) -> float:
        return float(2.0 * np.arctan2(np.linalg.norm(self.q_AUTO_STD[1:]), abs(self.q_AUTO_STD[0])))

    @property
    def rotvec_rad(self) -> Array:
        """Axis × angle (Fig. 3), in automatic-frame coordinates."""
        return as_rotvec(self.q_AUTO_STD)

    def to_dict(self) -> dict:
        return {"q_AUTO_STD": self.q_AUTO_STD.tolist(), "p_AUTO_STD_m": self.p_AUTO_STD_m.tolist(),
                "angle_deg": float(np.degrees(self.angle_rad)), "rotvec_deg": np.degrees(self.rotvec_rad).tolist()}


def misalignment(auto: Frame, std: Frame) -> Misalignment:
    """The standard frame ``std`` seen from the automatic frame ``auto`` (same handedness)."""
    if auto.handedness != std.handedness:
        raise InputError("misalignment between a right- and a left-handed frame")
    R, p = std.pose_in(auto)
    return Misalignment(canonical(from_matrix(R)), p)


def apply_misalignment(auto: Frame, m: Misalignment) -> Frame:
    """The standard frame estimated from an automatic frame and a (mean) misalignment."""
    R = as_matrix(m.q_AUTO_STD)
    return Frame(auto.parent(m.p_AUTO_STD_m), auto.axes @ R)


def invert_misalignment(std: Frame, m: Misalignment) -> Frame:
    """The automatic frame expected where a standard (or marker) frame is: the inverse of
    :func:`apply_misalignment` (thesis 5.4 step 2, correcting the marker tibia frame)."""
    R = as_matrix(m.q_AUTO_STD)
    axes = std.axes @ R.T
    return Frame(std.origin - axes @ m.p_AUTO_STD_m, axes)


@dataclass(frozen=True)
class LegMisalignment:
    """Both bones of one leg: the frames and their misalignments."""

    name: str
    side: str
    femur_auto: Frame
    femur_std: Frame
    tibia_auto: Frame
    tibia_std: Frame
    femur: Misalignment
    tibia: Misalignment
    femur_dp_m: float  # Eq. 1 between the two frames
    tibia_dp_m: float
    lateral_malleolus_from: str
    details: dict = field(default_factory=dict, compare=False)


def _cut(mesh, axis: Array, bone: str, length_m: float):
    lo, hi = extent_along(mesh.vertices, axis)
    if bone == "femur":
        return cut_mesh(mesh, axis, axis * (lo + length_m), keep="below")
    return cut_mesh(mesh, axis, axis * (hi - length_m), keep="above")


def leg_misalignment(name: str, femur, tibia, side: str, fibula=None, proximal_hint: ArrayLike = (0.0, 0.0, 1.0),
                     config: MisalignmentConfig | None = None) -> LegMisalignment:
    """Standard frames on the full bones, automatic frames on their knee ends, and the difference.

    Parameters
    ----------
    name : str
    femur, tibia : trimesh.Trimesh
        Full bones in one (scanner) frame, metres.
    side : {"right", "left"}
    fibula : trimesh.Trimesh, optional
    proximal_hint : array_like, shape (3,)
    config : MisalignmentConfig, optional

    Returns
    -------
    LegMisalignment
    """
    cfg = config or MisalignmentConfig()
    tibia, fib_part = split_tibia_fibula(tibia)
    fibula = fibula if fibula is not None else fib_part
    fs = femur_standard_frame(femur, side, proximal_hint, cfg.full)
    ts = tibia_standard_frame(tibia, side, proximal_hint, fibula, fs.frame.origin, cfg.full)
    fa = femur_partial_frame(_cut(femur, fs.long_axis, "femur", cfg.partial_m), side, cfg.full.frames, fs.long_axis)
    ta = tibia_partial_frame(_cut(tibia, ts.long_axis, "tibia", cfg.partial_m), side, cfg.full.frames, ts.long_axis,
                             femur_origin=fa.frame.origin)
    return LegMisalignment(name, side, fa.frame, fs.frame, ta.frame, ts.frame, misalignment(fa.frame, fs.frame),
                           misalignment(ta.frame, ts.frame), platonic_distance(fa.frame, fs.frame, cfg.radius_m),
                           platonic_distance(ta.frame, ts.frame, cfg.radius_m), ts.lateral_malleolus_from,
                           {"femur_standard": fs, "tibia_standard": ts, "femur_auto": fa, "tibia_auto": ta})


def mean_misalignment(ms: list[Misalignment]) -> Misalignment:
    """Markley mean of the rotations, arithmetic mean of the offsets (Table 5)."""
    if not ms:
        raise InputError("mean misalignment of no legs")
    q = markley_mean(np.stack([m.q_AUTO_STD for m in ms]))
    return Misalignment(canonical(q), np.mean([m.p_AUTO_STD_m for m in ms], axis=0))


def stability(mesh, bone: str, std: Frame, side: str, axis: ArrayLike, cut_lengths_m: ArrayLike,
              starts_m: ArrayLike = (0.0, 0.030, 0.050), radius_m: float = 0.050,
              femur_origin: ArrayLike | None = None, config: PartialFrameConfig | None = None) -> Array:
    """Fig. 2: Eq. 1 distance between the automatic frame of the cut bone and ``std``.

    For each slice start (from the distal-most point of the femur, the proximal-most of
    the tibia) and each cut length, every 2 mm slice between the start and the cut is
    used (no 40-slice cap), as in the thesis's sensitivity study.

    Returns
    -------
    numpy.ndarray, shape (len(starts_m), len(cut_lengths_m))
        Metres; NaN where the cut leaves too few slices above the start.
    """
    base = config or PartialFrameConfig()
    ax = np.asarray(axis, float)
    out = np.full((len(starts_m), len(cut_lengths_m)), np.nan)
    for j, c in enumerate(cut_lengths_m):
        part = _cut(mesh, ax, bone, float(c))
        for i, s in enumerate(starts_m):
            key = "femur_slice_start_m" if bone == "femur" else "tibia_slice_start_m"
            cfg = replace(base, n_slices=None, **{key: float(s)})
            try:
                if bone == "femur":
                    f = femur_partial_frame(part, side, cfg, ax).frame
                else:
                    f = tibia_partial_frame(part, side, cfg, ax, femur_origin=femur_origin).frame
            except InputError:
                continue
            out[i, j] = platonic_distance(f, std, radius_m)
    return out
