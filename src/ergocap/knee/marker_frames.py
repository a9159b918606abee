"""Marker frames of the femur and tibia (thesis 5.4, Tables 6-7) and the alignment of a
partial knee (an MRI's femur and tibia) into them.

Markers (skin, over landmarks): GT greater trochanter, KNL/KNM lateral/medial femoral
epicondyles, ANL/ANM lateral/medial malleoli. On full bones :func:`virtual_leg_markers`
places them with the skin model of :mod:`ergocap.knee.markers`.

Alignment (:func:`align_knee`), the thesis's three steps:

1. the automatic femur frame, corrected by the mean femoral misalignment, is made to
   coincide with the femur marker frame (a rigid motion of the MRI);
2. the tibia marker frame is corrected by the mean tibial misalignment (the automatic
   frame expected there);
3. the MRI tibia moves through its range of motion and the pose minimising the platonic
   distance (Eq. 1) to that corrected frame is kept. The thesis moves it along the
   coupled motion of a congruence-based knee model [29], which ergocap does not have: here
   the range of motion is a hinge about the femur's condyle axis (``Z_f`` through
   ``O_f``), flexion from ``-10°`` to ``130°``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import CalibrationError
from ..rotations import as_matrix, from_axis_angle
from .frame import Frame, frame_y_first, frame_z_first, platonic_distance, unit
from .markers import SkinModel, place_markers
from .mesh_io import patch_faces, patch_normal
from .misalignment import Misalignment, apply_misalignment, invert_misalignment

__all__ = ["LEG_MARKERS", "femur_marker_frame", "tibia_marker_frame", "virtual_leg_markers", "KneeAlignment",
           "align_knee", "hinge_motion", "flexed_leg_markers"]

Array = NDArray[np.float64]

#: Leg markers of Tables 6-7 and the nominal tissue under each (m).
LEG_MARKERS: dict[str, float] = {"GT": 0.015, "KNL": 0.006, "KNM": 0.008, "ANL": 0.004, "ANM": 0.004}


def _need(markers: dict[str, ArrayLike], names: tuple[str, ...]) -> list[Array]:
    miss = [n for n in names if n not in markers]
    if miss:
        raise CalibrationError(f"marker frame: missing markers {', '.join(miss)} (needs {', '.join(names)})")
    return [np.asarray(markers[n], float) for n in names]


def femur_marker_frame(markers: dict[str, ArrayLike], side: str) -> Frame:
    """Table 6: ``Z`` KNM → KNL, ``X`` normal to the plane (GT, KNM, KNL) anterior, origin mid-knee."""
    gt, knl, knm = _need(markers, ("GT", "KNL", "KNM"))
    return frame_z_first(0.5 * (knl + knm), knl, knm, gt, side)


def tibia_marker_frame(markers: dict[str, ArrayLike], side: str) -> Frame:
    """Table 7: ``Y`` from the malleoli's midpoint to ``O_Mf``, ``X`` normal to the plane
    (``O_Mf``, ANL, ANM) anterior, origin ``O_Mf`` (the femur marker origin)."""
    knl, knm, anl, anm = _need(markers, ("KNL", "KNM", "ANL", "ANM"))
    o = 0.5 * (knl + knm)
    return frame_y_first(o, anl, anm, o, side)


def virtual_leg_markers(femur, tibia, landmarks: dict[str, tuple[str, ArrayLike]], skin: SkinModel | None = None,
                        rng: np.random.Generator | None = None, marker_radius_m: float = 0.007,
                        patch_radius_m: float = 0.010, fibula=None) -> dict[str, Array]:
    """Skin markers over landmarks of full bones.

    Parameters
    ----------
    femur, tibia : trimesh.Trimesh
    landmarks : dict
        Marker name → (bone, point): bone is ``"femur"``, ``"tibia"`` or ``"fibula"``; the
        point is moved to the nearest vertex of that bone.
    skin : SkinModel, optional
        Scatter (exact by default); nominal tissue from :data:`LEG_MARKERS`.
    rng : numpy.random.Generator, optional
    marker_radius_m, patch_radius_m : float
        As in :class:`ergocap.knee.model.KneeModelConfig`.
    fibula : trimesh.Trimesh, optional

    Returns
    -------
    dict
        Marker name → position (m).
    """
    meshes = {"femur": femur, "tibia": tibia, "fibula": fibula}
    pts, nrm, tis, names = [], [], [], []
    for name, (bone, p) in landmarks.items():
        m = meshes.get(bone)
        if m is None:
            raise CalibrationError(f"marker {name}: no {bone} mesh given")
        V = np.asarray(m.vertices)
        i = int(np.argmin(np.linalg.norm(V - np.asarray(p, float), axis=1)))
        pts.append(V[i])
        nrm.append(patch_normal(V, m.faces, patch_faces(V, m.faces, i, patch_radius_m)))
        tis.append(LEG_MARKERS.get(name, 0.005))
        names.append(name)
    s = SkinModel(marker_radius_m, *(skin.tissue_sd_m, skin.palpation_sd_m, skin.noise_sd_m) if skin else (0.0, 0.0, 0.0))
    out = place_markers(np.array(pts), np.array(nrm), np.array(tis), s, rng)
    return dict(zip(names, out))


def hinge_motion(axis_point: ArrayLike, axis: ArrayLike, angle_rad: float) -> tuple[Array, Array]:
    """Rigid motion ``p → R p + t`` rotating by ``angle_rad`` about the line (point, axis)."""
    R = as_matrix(from_axis_angle(unit(axis, "hinge axis"), angle_rad))
    c = np.asarray(axis_point, float)
    return R, c - R @ c


@dataclass(frozen=True)
class KneeAlignment:
    """Where the MRI's femur and tibia go in the marker (lab) frame.

    ``femur_R, femur_t`` and ``tibia_R, tibia_t`` map MRI coordinates to lab ones;
    ``flexion_deg`` is the hinge angle of step 3 (positive: the tibia's distal end moved
    posteriorly); ``tibia_dp_m`` the Eq. 1 residual at that angle.
    """

    femur_R: Array
    femur_t: Array
    tibia_R: Array
    tibia_t: Array
    flexion_deg: float
    tibia_dp_m: float
    femur_marker_frame: Frame = field(repr=False)
    tibia_marker_frame: Frame = field(repr=False)


def align_knee(femur_auto: Frame, tibia_auto: Frame, markers: dict[str, ArrayLike], side: str,
               femur_misalignment: Misalignment, tibia_misalignment: Misalignment, radius_m: float = 0.050,
               flexion_range_deg: tuple[float, float] = (-10.0, 130.0)) -> KneeAlignment:
    """The three steps of thesis 5.4 (see the module).

    Parameters
    ----------
    femur_auto, tibia_auto : Frame
        Automatic frames of the MRI's partial femur and tibia, in MRI coordinates.
    markers : dict
        GT, KNL, KNM, ANL, ANM in the lab (m).
    side : {"right", "left"}
    femur_misalignment, tibia_misalignment : Misalignment
        Mean misalignments (Table 5).
    radius_m : float
        Eq. 1's R.
    flexion_range_deg : tuple
        The hinge's range searched.

    Returns
    -------
    KneeAlignment
    """
    from scipy.optimize import minimize_scalar

    mf = femur_marker_frame(markers, side)
    mt = tibia_marker_frame(markers, side)
    # Step 1: the femur's estimated standard frame onto the femur marker frame.
    sf = apply_misalignment(femur_auto, femur_misalignment)
    Rf = mf.axes @ sf.axes.T
    tf = mf.origin - Rf @ sf.origin
    # Step 2: the automatic tibia frame expected where the marker tibia frame is.
    target = invert_misalignment(mt, tibia_misalignment)
    # Step 3: the tibia follows the femur, then flexes about the femur's condyle axis.
    fa_lab = femur_auto.moved(Rf, tf)
    hinge_axis = np.cross(fa_lab.axes[:, 0], fa_lab.axes[:, 1])  # the subject's right on either leg

    def placed(theta_rad: float) -> tuple[Array, Array]:
        Rh, th = hinge_motion(fa_lab.origin, hinge_axis, -theta_rad)
        return Rh @ Rf, Rh @ tf + th

    def cost(theta_rad: float) -> float:
        R, t = placed(theta_rad)
        return platonic_distance(tibia_auto.moved(R, t), target, radius_m)

    lo, hi = np.radians(flexion_range_deg)
    grid = np.linspace(lo, hi, 57)
    k = int(np.argmin([cost(g) for g in grid]))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(cost, bounds=(a, b), method="bounded", options={"xatol": 1e-6})
    Rt, tt = placed(float(res.x))
    return KneeAlignment(Rf, tf, Rt, tt, float(np.degrees(res.x)), float(res.fun), mf, mt)


def flexed_leg_markers(leg, femur, tibia, flexion_deg: float, skin: SkinModel | None = None,
                       rng: np.random.Generator | None = None):
    """Skin markers on a full leg whose tibia (and fibula) is flexed about the femur's condyle axis.

    The test case of :func:`align_knee` with a known answer: the hinge is the one the
    alignment searches (``Z_f`` through ``O_f`` of the automatic femur frame).

    Parameters
    ----------
    leg : ergocap.knee.misalignment.LegMisalignment
        The leg's frames and landmarks (its ``details`` hold the standard frames).
    femur, tibia : trimesh.Trimesh
        The full bones (the tibia file with its fibula).
    flexion_deg : float
    skin : SkinModel, optional
    rng : numpy.random.Generator, optional

    Returns
    -------
    markers : dict
        GT, KNL, KNM, ANL, ANM (m).
    R, t : rigid motion of the tibia (MRI → flexed)
    tibia_only : trimesh.Trimesh
        The tibia without its fibula, unmoved.
    """
    import trimesh

    from .mesh_io import split_tibia_fibula

    fs, ts = leg.details["femur_standard"], leg.details["tibia_standard"]
    t_only, fib = split_tibia_fibula(tibia)
    fa = leg.femur_auto
    R, t = hinge_motion(fa.origin, np.cross(fa.axes[:, 0], fa.axes[:, 1]), -np.radians(flexion_deg))
    tib_f = trimesh.Trimesh(t_only.vertices @ R.T + t, t_only.faces, process=False)
    fib_f = trimesh.Trimesh(fib.vertices @ R.T + t, fib.faces, process=False) if fib is not None else None
    lm = {"GT": ("femur", fs.greater_trochanter), "KNL": ("femur", fs.lateral_epicondyle),
          "KNM": ("femur", fs.medial_epicondyle),
          "ANL": ("fibula" if fib_f is not None else "tibia", R @ ts.lateral_malleolus + t),
          "ANM": ("tibia", R @ ts.medial_malleolus + t)}
    return virtual_leg_markers(femur, tib_f, lm, skin, rng, fibula=fib_f), R, t, t_only
