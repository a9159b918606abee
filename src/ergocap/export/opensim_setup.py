"""The virtual markers on an OpenSim model: its marker set, scale and IK setups.

OpenSim's marker workflow is: put the experimental markers on the model (a
``MarkerSet``), scale the model to the subject and move the markers onto the static
trial (``ScaleTool``: ``ModelScaler`` + ``MarkerPlacer``), then run inverse kinematics
on the motion (``InverseKinematicsTool``). :func:`write_opensim_setup` writes all of it
for ergocap's virtual markers, so that

    python -c "import opensim as o; o.ScaleTool('scale_setup.xml').run(); o.InverseKinematicsTool('ik_setup.xml').run()"

(or ``opensim-cmd run-tool`` on each file) gives the model's coordinates of the take.

- **Where the markers go on the model.** ergocap's joint centres have counterparts in the
  model (the first joint of each chain between two driven bodies: hip, knee, ankle,
  lumbar, shoulder, elbow, wrist). Each driven body gets the markers of its segment by a
  per-axis similarity that maps ergocap's neutral joint centres of the segment onto the
  model's in its N-pose; a segment with one joint centre takes the scale of its parent.
- **Scale factors** (``ModelScaler``, manual scaling, per body axis): the inverse of that
  similarity, so the scaled model's joint centres are at ergocap's distances (stature,
  Drillis-Contini or measured lengths) and its markers at ergocap's offsets. Bodies no
  segment drives take the mean factor of their nearest driven ancestor.
- **Static trial** (``<stem>_static.trc``): half a second of ergocap's skeleton in the
  N-pose; the ``MarkerPlacer`` holds the model at its N-pose coordinates
  (``<stem>_npose.mot``, coordinate tasks of weight 1000) and moves each marker onto its
  virtual marker, absorbing what the similarity could not (joint centres that are not
  where ergocap's straight segments put them).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import BodyModel
from ..errors import UsageError
from ..io import write_mot
from ..rotations import identity
from ..segments import SEGMENTS
from .markers import MARKERS, MarkerDef, MarkerSkeleton, VirtualMarkers, ergocap_skeleton, virtual_markers, write_trc
from .model_motion import R_G_VCS, ModelMotion, MotionMapping
from .osim_model import GROUND
from .skeleton import neutral_origins

__all__ = ["ModelMarkers", "place_markers", "model_skeleton", "model_markers", "write_opensim_setup", "OpenSimSetup"]

Array = NDArray[np.float64]
_MIN_SPREAD_M = 0.01  # an axis along which the joint centres spread less than this gets the other axes' scale


@dataclass
class ModelMarkers:
    """The virtual markers placed on a model, and the scale factors that fit it to ergocap's body.

    Attributes
    ----------
    locations : dict of str to (str, numpy.ndarray)
        Marker → (model body, location in that body, m) on the unscaled model.
    scale : dict of str to numpy.ndarray
        Body → per-axis scale factors (ergocap / model).
    carriers : dict of str to str
        Marker → the driven segment it was placed by.
    correspondences : dict of str to list of str
        Segment → the joint centres that placed it.
    """

    locations: dict[str, tuple[str, Array]]
    scale: dict[str, Array]
    carriers: dict[str, str] = field(default_factory=dict)
    correspondences: dict[str, list[str]] = field(default_factory=dict)


def _joint_centres(mapping: MotionMapping, body: BodyModel) -> dict[str, tuple[Array, Array, list[str]]]:
    """Per driven segment: ergocap's neutral joint centres (VCS), the model's (ground), their names."""
    o_ergo = neutral_origins(body)
    T = mapping.model.transforms(mapping.npose)
    out: dict[str, tuple[list, list, list[str]]] = {}
    for ch in mapping.chains:
        if ch.parent_segment is None:
            continue
        j = ch.joints[0]
        R, p = T[j.child]
        centre = p + R @ j.p_C_M
        name = SEGMENTS[ch.child_segment].origin_joint
        for s in (ch.parent_segment, ch.child_segment):
            e = out.setdefault(s, ([], [], []))
            e[0].append(o_ergo[ch.child_segment])
            e[1].append(centre)
            e[2].append(name)
    return {s: (np.array(a), np.array(b), n) for s, (a, b, n) in out.items()}


def place_markers(mapping: MotionMapping, body: BodyModel, defs: Sequence[MarkerDef] = MARKERS) -> ModelMarkers:
    """Put the markers ``body`` carries on the model driven by ``mapping``.

    Returns
    -------
    ModelMarkers
    """
    model = mapping.model
    seg_to_body = {ch.child_segment: ch.child_body for ch in mapping.chains}
    centres = _joint_centres(mapping, body)
    T = model.transforms(mapping.npose)
    o_ergo = neutral_origins(body)
    sim: dict[str, tuple[Array, Array, Array]] = {}  # segment -> (ergocap centroid, model centroid, per-axis scale in body axes)
    for s in body.segments:  # parents first: a one-point segment inherits its parent's scale
        if s not in seg_to_body:
            continue
        b = seg_to_body[s]
        R_G_b = T[b][0]
        if s in centres:
            e, mdl, _ = centres[s]
        else:  # no joint centre: the body's origin stands for ergocap's segment origin
            e, mdl = o_ergo[s][None], T[b][1][None]
        e_b = (R_G_b.T @ R_G_VCS @ (e - e.mean(0)).T).T  # ergocap's centres in the body's axes
        m_b = (R_G_b.T @ (mdl - mdl.mean(0)).T).T
        se, sm = np.ptp(e_b, axis=0) if len(e_b) > 1 else np.zeros(3), np.ptp(m_b, axis=0) if len(m_b) > 1 else np.zeros(3)
        ok = (se > _MIN_SPREAD_M) & (sm > _MIN_SPREAD_M)
        if ok.any():
            k = np.where(ok, se / np.where(ok, sm, 1.0), 0.0)
            mean = float(np.exp(np.mean(np.log(k[ok]))))
            scale = np.where(ok, k, mean)
        else:
            anc = SEGMENTS[s].parent
            while anc is not None and anc not in sim:
                anc = SEGMENTS[anc].parent
            scale = np.full(3, float(np.exp(np.mean(np.log(sim[anc][2]))))) if anc is not None else np.ones(3)
        sim[s] = (e.mean(0), mdl.mean(0), scale)
    locations: dict[str, tuple[str, Array]] = {}
    carriers: dict[str, str] = {}
    for d, carrier, P in ergocap_skeleton(body, defs).layout:
        seg = carrier
        while seg is not None and seg not in sim:
            seg = SEGMENTS[seg].parent
        if seg is None:
            continue
        b = seg_to_body[seg]
        R_G_b, p_G_b = T[b]
        ce, cm, scale = sim[seg]
        d_b = R_G_b.T @ R_G_VCS @ (P - ce)  # from the segment's joint centres, in the body's axes
        P_model = cm + R_G_b @ (d_b / scale)
        locations[d.name] = (b, R_G_b.T @ (P_model - p_G_b))
        carriers[d.name] = seg
    scale_of: dict[str, Array] = {seg_to_body[s]: v[2] for s, v in sim.items()}
    for b in model.bodies:
        if b in scale_of:
            continue
        anc = model.parent(b)
        while anc is not None and anc != GROUND and anc not in scale_of:
            anc = model.parent(anc)
        scale_of[b] = (np.full(3, float(np.exp(np.mean(np.log(scale_of[anc])))))
                       if anc is not None and anc != GROUND else np.ones(3))
    return ModelMarkers(locations, {b: scale_of[b] for b in model.bodies}, carriers,
                        {s: centres[s][2] for s in centres})


def model_skeleton(mapping: MotionMapping, body: BodyModel, placed: ModelMarkers,
                   defs: Sequence[MarkerDef] = MARKERS) -> MarkerSkeleton:
    """The skeleton of the *scaled model* in its N-pose, as ergocap's segments carry it.

    Segment origins are the scaled model's joint centres (the first joint of each chain;
    the pelvis at the middle of the hip centres), markers where :func:`place_markers` put
    them. Virtual markers on this skeleton carry ergocap's segment orientations and the
    model's geometry, so OpenSim's IK on the scaled model has only the joint structure left
    to reconcile. Segments that drive no body keep ergocap's offset from their parent.
    """
    scaled = mapping.model.scaled(placed.scale)
    T = scaled.transforms(mapping.npose)
    first: dict[str, Array] = {}  # segment -> model joint centre (ground) of its origin
    for ch in mapping.chains:
        if ch.parent_segment is not None:
            j = ch.joints[0]
            R, p = T[j.child]
            first[ch.child_segment] = p + R @ j.p_C_M
    seg_to_body = {ch.child_segment: ch.child_body for ch in mapping.chains}
    root = body.root
    if root in seg_to_body and root not in first:
        hips = [first[s] for s in body.segments if body.parents[s] == root and SEGMENTS[s].kind == "thigh" and s in first]
        if len(hips) == 2:
            first[root] = 0.5 * (hips[0] + hips[1])
        else:
            ch = next(c for c in mapping.chains if c.child_segment == root)
            j = ch.joints[-1]
            R, p = T[j.child]
            first[root] = p + R @ j.p_C_M
    o_ergo = neutral_origins(body)
    base = first.get(root, T[seg_to_body[root]][1] if root in seg_to_body else np.zeros(3))
    origins: dict[str, Array] = {}
    for s in body.segments:
        par = body.parents[s]
        if s in first:
            origins[s] = R_G_VCS.T @ (first[s] - base)
        elif par is None:
            origins[s] = np.zeros(3)
        else:
            origins[s] = origins[par] + (o_ergo[s] - o_ergo[par])
    lay = []
    for d in defs:
        if d.name not in placed.locations:
            continue
        b, loc = placed.locations[d.name]
        R, p = T[b]
        lay.append((d, placed.carriers[d.name], R_G_VCS.T @ (p + R @ (loc * placed.scale[b]) - base)))
    return MarkerSkeleton(mapping.model.name, dict(body.parents), origins, tuple(lay), R_G_VCS.T @ base)


def model_markers(mapping: MotionMapping, placed: ModelMarkers, skeleton: MarkerSkeleton,
                  motion: ModelMotion) -> VirtualMarkers:
    """The placed markers moved by the scaled model's own kinematics at ``motion``'s coordinates
    (joint translations, coupled splines and all): what OpenSim's IK should give back."""
    scaled = mapping.model.scaled(placed.scale)
    T = scaled.transforms(motion.values)
    names, pos, carriers, defs = [], [], [], []
    for d, carrier, _ in skeleton.layout:
        b, loc = placed.locations[d.name]
        R, p = T[b]
        pos.append((p + np.einsum("nij,j->ni", R, loc * placed.scale[b])) @ R_G_VCS)  # ground -> VCS axes
        names.append(d.name)
        carriers.append(carrier)
        defs.append(d)
    return VirtualMarkers(motion.time_s, tuple(names), np.stack(pos, axis=1), tuple(carriers), tuple(defs))


@dataclass
class OpenSimSetup:
    """Files written by :func:`write_opensim_setup` (all in one folder), the markers and their skeleton."""

    trc: Path
    marker_set: Path
    static_trc: Path
    npose_mot: Path
    scale_setup: Path
    ik_setup: Path
    scaled_model: Path
    ik_motion: Path
    placed: ModelMarkers
    markers: VirtualMarkers
    skeleton: MarkerSkeleton


def _sub(parent: ET.Element, tag: str, text: object | None = None, **attrib: str) -> ET.Element:
    el = ET.SubElement(parent, tag, attrib)
    if text is not None:
        el.text = str(text)
    return el


def _vec(v: Array) -> str:
    return " ".join(f"{x:.8g}" for x in v)


def _pinnable(model, coordinates) -> list[str]:
    """The coordinates a coordinate task can hold: unlocked, independent, rotational or coupled."""
    dep = model.dependent()
    return [c for c in coordinates if not model.coordinates[c].locked and c not in dep
            and model.coordinates[c].motion_type != "translational"]


def _ik_tasks(tool: ET.Element, markers: Sequence[str], pinned: Sequence[str], value_type: str) -> None:
    """An ``IKTaskSet``: every marker at weight 1, each pinned coordinate at weight 1000."""
    tasks = _sub(_sub(tool, "IKTaskSet"), "objects")
    for n in markers:
        t = _sub(tasks, "IKMarkerTask", name=n)
        _sub(t, "apply", "true")
        _sub(t, "weight", "1")
    for c in pinned:
        t = _sub(tasks, "IKCoordinateTask", name=c)
        _sub(t, "apply", "true")
        _sub(t, "weight", "1000")
        _sub(t, "value_type", value_type)


def _write_xml(path: Path, root: ET.Element) -> None:
    ET.indent(root, space="\t")
    path.write_text('<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(root, encoding="unicode") + "\n")


def write_opensim_setup(out_dir: str | Path, stem: str, mapping: MotionMapping, body: BodyModel,
                        q_VCS_BCS: Array, time_s: Array, mass_kg: float | None = None,
                        defs: Sequence[MarkerDef] = MARKERS, follow: str = "model",
                        motion: ModelMotion | None = None) -> OpenSimSetup:
    """Write the model-shaped virtual markers of a take with everything OpenSim needs to run IK on them.

    Files (in ``out_dir``, paths inside them relative to it; run the tools from there):
    ``<stem>_<model>.trc`` (the take's markers on the scaled model's skeleton, OpenSim
    axes), ``<stem>_static.trc`` and ``<stem>_npose.mot`` (the N-pose), the marker set
    ``<stem>_markers_<model>.xml``, ``<stem>_scale_setup.xml`` (writes
    ``<stem>_scaled_<model>.osim``) and ``<stem>_ik_setup.xml`` (writes ``<stem>_ik.mot``).

    Parameters
    ----------
    out_dir : str or Path
    stem : str
        Prefix of the file names.
    mapping : MotionMapping
        The model and its segment map (its :attr:`~MotionMapping.segments` order is that of
        ``q_VCS_BCS``).
    body : BodyModel
    q_VCS_BCS : numpy.ndarray, shape (N, K, 4)
    time_s : numpy.ndarray, shape (N,)
    mass_kg : float, optional
        Written into the scale setup (OpenSim scales the masses to it); default: keep the model's.
    defs : sequence of MarkerDef
    follow : {"model", "measured"}
        ``"model"`` (default): the markers move with the scaled model at the take's
        coordinates (ergocap's angles on the model, its joint translations and couplings
        included), so OpenSim's IK gives the ``.mot`` back; ``"measured"``: the model-shaped
        skeleton turned by ergocap's segment orientations as measured, and the IK spreads
        what the model's joints cannot follow (a 1-DoF knee's missing rotation) over the chain.
    motion : ModelMotion, optional
        The take's motion for this mapping, if already solved.

    Returns
    -------
    OpenSimSetup
    """
    if follow not in ("model", "measured"):
        raise UsageError(f"follow = {follow!r}: expected 'model' or 'measured'")
    q_VCS_BCS = np.asarray(q_VCS_BCS, dtype=float)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = mapping.model
    mm = place_markers(mapping, body, defs)
    skeleton = model_skeleton(mapping, body, mm, defs)
    segs = list(mapping.segments)
    if follow == "model":
        motion = motion or mapping.solve(q_VCS_BCS, time_s)
        markers = model_markers(mapping, mm, skeleton, motion)
    else:
        markers = virtual_markers(skeleton, segs, q_VCS_BCS, time_s)
    trc = out / f"{stem}_{model.name}.trc"
    write_trc(trc, markers, axes="opensim")
    names = [n for n in markers.names if n in mm.locations]
    rel = lambda p: os.path.relpath(Path(p).resolve(), out.resolve())  # noqa: E731

    doc = ET.Element("OpenSimDocument", Version="40000")
    ms = _sub(doc, "MarkerSet", name="ergocap_virtual_markers")
    objs = _sub(ms, "objects")
    for n in names:
        b, loc = mm.locations[n]
        mk = _sub(objs, "Marker", name=n)
        _sub(mk, "socket_parent_frame", f"/bodyset/{b}")
        _sub(mk, "location", _vec(loc))
        _sub(mk, "fixed", "false")
    _sub(ms, "groups")
    marker_set = out / f"{stem}_markers_{model.name}.xml"
    _write_xml(marker_set, doc)

    # The static trial: the skeleton in the N-pose, half a second at the take's rate.
    rate = markers.rate_hz
    n_static = max(10, int(round(0.5 * rate)))  # OpenSim smooths the coordinate file: at least 6 rows
    t_static = np.arange(n_static) / rate
    static = virtual_markers(skeleton, segs, identity((n_static, len(segs))), t_static)
    static_trc = out / f"{stem}_static.trc"
    write_trc(static_trc, static, axes="opensim")
    npose_mot = out / f"{stem}_npose.mot"
    cols = {c: (np.degrees(v) if model.coordinates[c].motion_type == "rotational" else v) * np.ones(n_static)
            for c, v in mapping.npose.items()}
    write_mot(npose_mot, t_static, cols)

    scaled_model = out / f"{stem}_scaled_{model.name}.osim"
    doc = ET.Element("OpenSimDocument", Version="40000")
    st = _sub(doc, "ScaleTool", name=f"{stem}_scaled")
    _sub(st, "mass", f"{mass_kg:g}" if mass_kg is not None else "-1")
    _sub(st, "height", f"{body.lengths.height_m * 1000:g}")
    _sub(st, "age", "-1")
    gm = _sub(st, "GenericModelMaker")
    _sub(gm, "model_file", rel(model.path))
    _sub(gm, "marker_set_file", rel(marker_set))
    sc = _sub(st, "ModelScaler")
    _sub(sc, "apply", "true")
    _sub(sc, "scaling_order", " manualScale")
    ss = _sub(_sub(sc, "ScaleSet"), "objects")
    for b, f in mm.scale.items():
        s = _sub(ss, "Scale")
        _sub(s, "scales", _vec(f))
        _sub(s, "segment", b)
        _sub(s, "apply", "true")
    _sub(sc, "marker_file", "Unassigned")
    _sub(sc, "preserve_mass_distribution", "true" if mass_kg is not None else "false")
    mp = _sub(st, "MarkerPlacer")
    _sub(mp, "apply", "true")
    # Every rotational coordinate held at the N-pose; translations stay free (the static markers
    # decide where the model stands).
    _ik_tasks(mp, names, _pinnable(model, model.coordinates), "from_file")
    _sub(mp, "marker_file", rel(static_trc))
    _sub(mp, "coordinate_file", rel(npose_mot))
    _sub(mp, "time_range", f"{t_static[0]:g} {t_static[-1]:g}")
    _sub(mp, "output_model_file", rel(scaled_model))
    _sub(mp, "max_marker_movement", "-1")
    scale_setup = out / f"{stem}_scale_setup.xml"
    _write_xml(scale_setup, doc)

    ik_motion = out / f"{stem}_ik.mot"
    doc = ET.Element("OpenSimDocument", Version="40000")
    ik = _sub(doc, "InverseKinematicsTool", name=f"{stem}_ik")
    _sub(ik, "model_file", rel(scaled_model))
    _sub(ik, "constraint_weight", "Inf")
    _sub(ik, "accuracy", "1e-06")
    # What ergocap does not drive stays put (a trunk-rooted suit has no pelvis markers: without
    # this the pelvis and lumbar joints would share the trunk's rotation arbitrarily).
    _ik_tasks(ik, names, _pinnable(model, mapping.held), "default_value")
    _sub(ik, "marker_file", rel(trc))
    _sub(ik, "coordinate_file", "Unassigned")
    ok = np.isfinite(markers.time_s)
    _sub(ik, "time_range", f"{markers.time_s[ok][0]:.6f} {markers.time_s[ok][-1]:.6f}")
    _sub(ik, "report_errors", "true")
    _sub(ik, "output_motion_file", rel(ik_motion))
    _sub(ik, "report_marker_locations", "false")
    ik_setup = out / f"{stem}_ik_setup.xml"
    _write_xml(ik_setup, doc)
    return OpenSimSetup(trc, marker_set, static_trc, npose_mot, scale_setup, ik_setup, scaled_model, ik_motion, mm,
                        markers, skeleton)
