"""Segment inertial parameters from body mass and the body model's geometry.

Three tables (copies in ``ergocap/data``, sources and confidence tags in
``shared/reference/anthropometry/README.md``):

- ``"winter"``: Winter (2009) Table 4.1 (Dempster via Miller & Nelson): mass fractions,
  centre of mass (CoM) from the proximal end, one radius of gyration about the CoM. This
  is the thesis's choice (3.4.2: masses "Drillis & Contini" = Dempster/Winter fractions,
  radii of gyration from Winter [82]).
- ``"deleva_male"``, ``"deleva_female"``: de Leva (1996) Table 4 (adjusted
  Zatsiorsky-Seluyanov): mass %, CoM % from the *origin* landmark and three radii
  (sagittal, transverse, longitudinal).

Every fraction is applied to the segment length **of the body model** (Drillis & Contini
by default, or de Leva, or measured lengths), between the landmarks named in
:data:`SEGMENT_SPECS`, so that the CoM lies on the same segment the kinematics moves. The
places where a table's landmarks differ from the body model's are stated there and in
``docs/inertia.md``.

Frames: every quantity is in the segment's BCS in the neutral pose (x anterior, y left,
z up), CoM relative to the segment origin (its proximal joint), inertia about the CoM.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

from ..data import read_csv
from .model import SEGMENTS, BodyModel, _vectors

__all__ = ["INERTIA_MODELS", "SegmentInertia", "SegmentSpec", "SEGMENT_SPECS", "segment_inertia"]

INERTIA_MODELS = ("winter", "deleva_male", "deleva_female")

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SegmentInertia:
    """Inertial parameters of one segment.

    Attributes
    ----------
    segment : str
    mass_kg : float
    com_m : numpy.ndarray, shape (3,)
        CoM relative to the segment origin, neutral BCS.
    inertia_kgm2 : numpy.ndarray, shape (3, 3)
        Inertia tensor about the CoM, BCS axes.
    radii_m : numpy.ndarray, shape (3,)
        Radii of gyration about the CoM along the principal axes ``(w, y, u)``: ``u`` is
        the segment's long axis (landmark A to B), ``y`` the BCS y axis, ``w = y × u``.
    length_m : float
        Landmark-to-landmark length the table's fractions were applied to.
    landmarks : tuple of str
        ``(A, B)``: the CoM is at ``A + com_frac (B - A)``.
    source : str
        Table row(s) used, and any borrowing between tables.
    """

    segment: str
    mass_kg: float
    com_m: Array
    inertia_kgm2: Array
    radii_m: Array
    length_m: float
    landmarks: tuple[str, str]
    source: str


@dataclass(frozen=True)
class SegmentSpec:
    """How a segment kind maps onto the tables.

    Attributes
    ----------
    deleva : tuple of str
        de Leva rows (several rows are combined with the parallel-axis theorem).
    winter : str or None
        Winter row; ``None`` = the segment has no mass in that table.
    landmarks : tuple of str
        Names of the landmarks A (CoM origin) and B for both tables.
    note : str
        Differences between the table's landmarks and the body model's points.
    """

    deleva: tuple[str, ...]
    winter: str | None
    landmarks: tuple[str, str]
    note: str


#: Segment kind → table rows. De Leva's CoM % is from its *origin* landmark, Winter's
#: ``com_prox`` from the proximal end; for every row used here both are landmark A.
SEGMENT_SPECS: dict[str, SegmentSpec] = {
    "upper_arm": SegmentSpec(("upper_arm",), "upper_arm", ("shoulder (SJC)", "elbow (EJC)"),
                             "de Leva SJC-EJC; Winter glenohumeral axis-elbow axis: the body model's own points."),
    "forearm": SegmentSpec(("forearm",), "forearm", ("elbow (EJC)", "wrist (WJC)"),
                           "de Leva EJC-WJC (main row); Winter elbow axis-ulnar styloid, taken as the wrist point."),
    "hand": SegmentSpec(("hand_2",), "hand", ("wrist (WJC)", "fingertip (DAC3)"),
                        "de Leva alt row WJC-DAC3 (wrist to fingertip, as the body model's hand). Winter's hand ends at "
                        "'knuckle II middle finger', read as the 3rd metacarpal head: its length is the wrist-fingertip "
                        "length times de Leva's MET3/DAC3 ratio (86.2/187.9 male)."),
    "thigh": SegmentSpec(("thigh",), "thigh", ("hip (HJC)", "knee (KJC)"),
                         "Winter greater trochanter-femoral condyles taken as hip-knee."),
    "shank": SegmentSpec(("shank",), "leg", ("knee (KJC)", "ankle (LMAL)"),
                         "de Leva main row KJC-LMAL (lateral malleolus ≈ the ankle point); Winter femoral condyles-"
                         "medial malleolus."),
    "foot": SegmentSpec(("foot",), "foot", ("heel (HEEL)", "toe (TTIP)"),
                        "Heel = 0.25 foot length behind the ankle on the floor, toe = the body model's toe point. "
                        "Winter's foot (lateral malleolus-2nd metatarsal head) is applied heel-toe as well, CoM 0.50."),
    "shoulder": SegmentSpec((), None, ("sternoclavicular", "shoulder (SJC)"),
                            "Neither table gives the shoulder girdle a mass of its own (it is in the trunk): massless."),
    "head": SegmentSpec(("head",), "head_neck", ("vertex (VERT)", "chin (MIDG)"),
                        "de Leva VERT-MIDG on the vertex-chin length (Drillis head height). Winter head_neck "
                        "(C7-T1 to ear canal, CoM at the ear canal) is placed on A = neck point, B = eye level "
                        "(0.936 H); see the Winter note in docs/inertia.md."),
    "chest": SegmentSpec(("upper_trunk", "middle_trunk"), "thorax_abdomen", ("neck (SUPR)", "lumbar (OMPH)"),
                         "de Leva upper + middle trunk (SUPR-XYPH-OMPH) combined; landmark heights above mid-hip "
                         "scaled so that MIDS-MIDH equals the body model's trunk. Winter thorax+abdomen (C7-T1 to "
                         "L4-L5) on neck-lumbar."),
    "pelvis": SegmentSpec(("lower_trunk",), "pelvis", ("lumbar (OMPH)", "mid-hip (MIDH)"),
                          "de Leva lower trunk OMPH-MIDH; Winter pelvis L4-L5 to greater trochanter on lumbar-mid-hip."),
}

_DELEVA_MIDS_MIDH = "trunk_3"


@lru_cache(maxsize=None)
def _rows(name: str) -> dict[str, dict[str, str]]:
    return {r["segment"]: r for r in read_csv(name)}


def _dl(row: str, col: str, sex: str) -> float:
    return float(_rows("deleva1996_table4.csv")[row][f"{col}_{sex}"])


def _w(row: str, col: str) -> float:
    v = _rows("winter2009_table4_1.csv")[row][col]
    return float(v)


def _principal(u: Array) -> Array:
    """Columns (w, y, u): the long axis u, the BCS y axis, and w = y × u."""
    u = u / np.linalg.norm(u)
    y = np.array([0.0, 1.0, 0.0])
    y = y - u * (y @ u)
    y = y / np.linalg.norm(y)
    return np.stack([np.cross(y, u), y, u], axis=1)


def _tensor(mass: float, radii: Array, E: Array) -> Array:
    return E @ np.diag(mass * radii**2) @ E.T


def _landmarks(kind: str, seg: str, vec: Mapping[str, tuple[Array, Array]], L, H: float, sex: str) -> dict[str, Array]:
    """Landmark positions (neutral BCS, from the segment origin) of the de Leva rows of a kind."""
    _, end = vec[seg]
    zero = np.zeros(3)
    if kind in ("upper_arm", "forearm", "thigh", "shank"):
        return {"A": zero, "B": end}
    if kind == "hand":
        return {"A": zero, "B": end}
    if kind == "foot":
        heel = np.array([-0.25 * L.foot, 0.0, end[2]])
        return {"A": heel, "B": end}
    if kind == "head":
        top = end
        return {"A": top, "B": top - np.array([0.0, 0.0, L.head])}
    # Trunk: de Leva landmark heights above MIDH, scaled to the body model's trunk length.
    s = L.trunk / _dl(_DELEVA_MIDS_MIDH, "len_mm", sex)
    h_omph = _dl("lower_trunk", "len_mm", sex) * s
    h_xyph = h_omph + _dl("middle_trunk", "len_mm", sex) * s
    h_supr = _dl("trunk", "len_mm", sex) * s
    base = vec["pelvis"][1][2] if kind == "chest" else 0.0  # the chest origin is the lumbar point
    z = lambda h: np.array([0.0, 0.0, h - base])  # noqa: E731
    return {"SUPR": z(h_supr), "XYPH": z(h_xyph), "OMPH": z(h_omph), "MIDH": z(0.0)}


def _deleva(kind: str, seg: str, vec, L, H: float, mass_kg: float, sex: str) -> SegmentInertia:
    spec = SEGMENT_SPECS[kind]
    lm = _landmarks(kind, seg, vec, L, H, sex)
    ends = {"upper_trunk": ("SUPR", "XYPH"), "middle_trunk": ("XYPH", "OMPH"), "lower_trunk": ("OMPH", "MIDH")}
    parts = []
    for row in spec.deleva:
        a, b = (lm[ends[row][0]], lm[ends[row][1]]) if row in ends else (lm["A"], lm["B"])
        length = float(np.linalg.norm(b - a))
        m = _dl(row, "mass_pct", sex) / 100.0 * mass_kg
        c = a + _dl(row, "cm_pct", sex) / 100.0 * (b - a)
        r = np.array([_dl(row, k, sex) for k in ("r_sag_pct", "r_trans_pct", "r_long_pct")]) / 100.0 * length
        E = _principal(b - a)
        parts.append((m, c, _tensor(m, r, E), length, E))
    m = sum(p[0] for p in parts)
    c = sum(p[0] * p[1] for p in parts) / m
    I = np.zeros((3, 3))
    for mi, ci, Ii, _, _ in parts:  # parallel-axis theorem onto the combined CoM
        d = ci - c
        I += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    E = parts[0][4]
    radii = np.sqrt(np.maximum(np.diag(E.T @ I @ E), 0.0) / m)
    length = sum(p[3] for p in parts)
    label = ("SUPR", "OMPH") if kind == "chest" else ("OMPH", "MIDH") if kind == "pelvis" else spec.landmarks
    return SegmentInertia(seg, m, c, I, radii, length, tuple(label),
                          f"de Leva 1996 Table 4 ({'male' if sex == 'M' else 'female'}): {' + '.join(spec.deleva)}")


def _winter(kind: str, seg: str, vec, L, H: float, mass_kg: float) -> SegmentInertia:
    spec = SEGMENT_SPECS[kind]
    row = spec.winter
    _, end = vec[seg]
    zero = np.zeros(3)
    borrowed = ""
    if kind in ("upper_arm", "forearm", "thigh", "shank"):
        a, b = zero, end
    elif kind == "hand":
        a, b = zero, end * (_dl("hand", "len_mm", "M") / _dl("hand_2", "len_mm", "M"))
    elif kind == "foot":
        a, b = np.array([-0.25 * L.foot, 0.0, end[2]]), end
    elif kind == "head":
        a, b = zero, np.array([0.0, 0.0, (0.936 - 0.818) * H])
    elif kind == "chest":
        a, b = end, zero  # C7-T1 (top) to L4-L5 (the chest origin, lumbar)
    else:  # pelvis: L4-L5 (its end, lumbar) to greater trochanter (mid-hip, its origin)
        a, b = end, zero
    length = float(np.linalg.norm(b - a))
    m = _w(row, "mass_frac") * mass_kg
    c = a + _w(row, "com_prox") * (b - a)
    E = _principal(b - a)
    # Winter gives one radius about the CoM (transverse axes). Its longitudinal radius, and
    # every radius of the trunk rows (blank in Table 4.1), are borrowed from de Leva (male)
    # as fractions of the same length: stated in ``source``.
    dl_row = SEGMENT_SPECS[kind].deleva[0]
    if kind in ("chest", "pelvis"):
        # The de Leva trunk pieces have other lengths than Winter's rows: borrow the radii in
        # metres (de Leva male on this body), not as fractions.
        r = _deleva(kind, seg, vec, L, H, mass_kg, "M").radii_m
        borrowed = f"; radii (m) borrowed from de Leva male {'+'.join(SEGMENT_SPECS[kind].deleva)} (Winter Table 4.1 has none)"
    else:
        rg = _w(row, "rg_com") * length
        r = np.array([rg, rg, _dl(dl_row, "r_long_pct", "M") / 100.0 * length])
        borrowed = f"; longitudinal radius borrowed from de Leva male {dl_row}"
    return SegmentInertia(seg, m, c, _tensor(m, r, E), r, length, spec.landmarks if kind not in ("chest", "pelvis")
                          else ("C7-T1", "L4-L5") if kind == "chest" else ("L4-L5", "greater trochanter"),
                          f"Winter 2009 Table 4.1: {row}{borrowed}")


def segment_inertia(body: BodyModel, mass_kg: float, model: str = "winter") -> dict[str, SegmentInertia]:
    """Mass, CoM and inertia tensor of every segment of a body model.

    Parameters
    ----------
    body : BodyModel
        Supplies the stature and the segment lengths (after measured overrides).
    mass_kg : float
        Body mass (20-250 kg).
    model : {"winter", "deleva_male", "deleva_female"}
        Inertia table. ``"winter"`` is the thesis's choice (3.4.2).

    Returns
    -------
    dict of str to SegmentInertia
        Keyed by segment name, for every segment of ``body``.

    Notes
    -----
    Segments absent from the body (no IMU) are not returned: their mass is not carried
    by any present segment. For the arm chain this matters only when the hand has no
    IMU; the loads stage refuses such limbs.
    """
    if model not in INERTIA_MODELS:
        raise ValueError(f"unknown inertia model {model!r}; expected one of {INERTIA_MODELS}")
    if not 20.0 <= float(mass_kg) <= 250.0:
        raise ValueError(f"mass_kg = {mass_kg}: expected a body mass in kg between 20 and 250")
    L = body.lengths
    H = L.height_m
    vec = _vectors(L, dict(body.overrides_m))
    out: dict[str, SegmentInertia] = {}
    for seg in body.segments:
        kind = SEGMENTS[seg].kind
        spec = SEGMENT_SPECS[kind]
        if (model == "winter" and spec.winter is None) or (model != "winter" and not spec.deleva):
            z = np.zeros(3)
            out[seg] = SegmentInertia(seg, 0.0, z, np.zeros((3, 3)), z, float(np.linalg.norm(vec[seg][1])),
                                      spec.landmarks, "massless: " + spec.note)
        elif model == "winter":
            out[seg] = _winter(kind, seg, vec, L, H, float(mass_kg))
        else:
            out[seg] = _deleva(kind, seg, vec, L, H, float(mass_kg), "M" if model == "deleva_male" else "F")
    return out
