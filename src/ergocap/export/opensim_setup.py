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
- **What the markers carry** (``follow``): ``"model"``, the scaled model moved by the
  take's coordinates (the anatomical set; IK gives the ``.mot`` back); ``"joints"``, each
  segment turned from its parent *as the model places it* by ergocap's measured joint
  rotation (all three degrees of freedom), so what a joint cannot follow stays on that
  segment's markers and does not travel down the chain; ``"measured"``, ergocap's measured
  segment orientations in the ground as they are (a distal segment's markers then also
  carry what the joints above it could not follow). The last two use the IK clusters below.
- **IK clusters** (:func:`ik_clusters`, for ``"joints"`` and ``"measured"``): per segment
  whose chain has a free coordinate, technical markers at ±5 % of the stature from its
  joint centre along its axes — six (an isotropic cluster: its marker error is the
  chordal distance of the rotation, the measure the mapping fits) or, where the mapping
  sets the child's axial twist aside (a joint with no axial degree of freedom), two on the
  long axis (the twist moves neither). A segment whose joint has no free coordinate (a
  locked wrist) carries none: its misfit could only pull its parent.
- **IK weights**: a cluster weighs :data:`IK_WEIGHT_RATIO` times its child segment's, so
  the IK settles the joints from the root down, as the mapping fits them joint by joint
  (with equal weights a distal misfit — the knee's axial rotation — is traded into the
  proximal coordinates: the hip's rotation); OpenSim's IK accuracy is tightened to
  :data:`IK_ACCURACY` so the lightest clusters still converge.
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
from ..rotations import identity, multiply, relative
from ..segments import SEGMENTS
from .markers import MARKERS, MarkerDef, MarkerSkeleton, VirtualMarkers, ergocap_skeleton, virtual_markers, write_trc
from .model_motion import R_G_VCS, ModelMotion, MotionMapping
from .osim_model import GROUND
from .skeleton import neutral_origins

__all__ = ["ModelMarkers", "place_markers", "model_skeleton", "model_markers", "ik_clusters", "joint_orientations",
           "ik_weights", "write_opensim_setup", "OpenSimSetup", "FOLLOW", "IK_WEIGHT_RATIO", "IK_ACCURACY"]

Array = NDArray[np.float64]
_MIN_SPREAD_M = 0.01  # an axis along which the joint centres spread less than this gets the other axes' scale
#: What the markers of ``write_opensim_setup`` can carry.
FOLLOW = ("model", "joints", "measured")
CLUSTER_RADIUS = 0.05  # IK cluster markers from the joint centre, fraction of stature (87 mm at 1.75 m)
#: Weight of a segment's IK cluster over its child's: the IK settles the joints from the root down.
IK_WEIGHT_RATIO = 30.0
#: OpenSim IK accuracy with the weighted clusters (1e-6, OpenSim's usual, leaves the lightest
#: clusters short of convergence: walking ankle 2.1° RMS off at a ratio of 10, 0.14° at 1e-8).
IK_ACCURACY = 1e-8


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


def ik_clusters(mapping: MotionMapping, body: BodyModel) -> tuple[MarkerDef, ...]:
    """The technical markers that pin each fitted coordinate (see the module docstring).

    Per segment of ``body`` whose chain has a free coordinate: markers at
    ±:data:`CLUSTER_RADIUS` × stature from its joint centre (its origin) along its neutral
    axes, named ``<segment>_<axis><p|m>`` (``right_shank_zp``): all three axes, or only the
    long axis (z) where the chain has no coordinate for the child's axial rotation.
    """
    chain_of = {ch.child_segment: ch for ch in mapping.chains}
    out = []
    for seg in body.segments:
        ch = chain_of.get(seg)
        if ch is None or not ch.free:
            continue
        axes = "z" if ch.twist_axis is not None else "xyz"
        for a in axes:
            for sign, tag in ((1.0, "p"), (-1.0, "m")):
                off = sign * CLUSTER_RADIUS * np.eye(3)["xyz".index(a)]
                out.append(MarkerDef(f"{seg}_{a}{tag}", seg, SEGMENTS[seg].origin_joint, (off[0], off[1], off[2]),
                                     f"IK cluster of {seg}, {'+' if sign > 0 else '-'}{a} from its joint centre"))
    return tuple(out)


def joint_orientations(mapping: MotionMapping, body: BodyModel, q_VCS_BCS: Array, motion: ModelMotion) -> Array:
    """Each segment turned from its parent as the model places that parent by ergocap's measured
    joint rotation: ``q_child = q_parent,model ⊗ (q_parent* ⊗ q_child)``, parents first.

    The root keeps its measured orientation; a parent that drives no body keeps the orientation
    this function gave it. Where the model's joint has ergocap's three degrees of freedom the
    segment keeps its own orientation (the model places it there).
    """
    q = np.asarray(q_VCS_BCS, dtype=float)
    segs = list(mapping.segments)
    on_model = motion.segment_orientations()
    out = q.copy()
    for s in body.segments:
        p = body.parents[s]
        if p is None or s not in segs or p not in segs:
            continue
        i, j = segs.index(s), segs.index(p)
        base = np.where(np.all(np.isfinite(on_model[:, j]), axis=-1, keepdims=True), on_model[:, j], out[:, j])
        out[:, i] = multiply(base, relative(q[:, j], q[:, i]))
    return out


def ik_weights(body: BodyModel, carriers: dict[str, str], ratio: float = IK_WEIGHT_RATIO) -> dict[str, float]:
    """Marker → IK weight: ``ratio ** (D − d)`` for a marker on a segment at depth ``d`` of the
    body's tree among the carrying segments (``D`` the deepest), the deepest at 1."""
    depth: dict[str, int] = {}
    for s in body.segments:  # parents first
        p = body.parents[s]
        depth[s] = 0 if p is None else depth[p] + 1
    used = {depth[c] for c in carriers.values()}
    D = max(used) if used else 0
    return {m: float(ratio ** (D - depth[c])) for m, c in carriers.items()}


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
    follow: str = "model"
    weights: dict[str, float] | None = None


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


def _ik_tasks(tool: ET.Element, markers: Sequence[str], pinned: Sequence[str], value_type: str,
              weights: dict[str, float] | None = None) -> None:
    """An ``IKTaskSet``: every marker at its weight (default 1), each pinned coordinate at weight 1000."""
    tasks = _sub(_sub(tool, "IKTaskSet"), "objects")
    for n in markers:
        t = _sub(tasks, "IKMarkerTask", name=n)
        _sub(t, "apply", "true")
        _sub(t, "weight", f"{(weights or {}).get(n, 1.0):g}")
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
                        defs: Sequence[MarkerDef] | None = None, follow: str = "model",
                        motion: ModelMotion | None = None, weighted: bool | None = None) -> OpenSimSetup:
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
    defs : sequence of MarkerDef, optional
        The markers; default: the anatomical set :data:`~ergocap.export.markers.MARKERS` for
        ``follow="model"``, the :func:`ik_clusters` otherwise.
    follow : {"model", "joints", "measured"}
        ``"model"`` (default): the markers move with the scaled model at the take's
        coordinates (ergocap's angles on the model, its joint translations and couplings
        included), so OpenSim's IK gives the ``.mot`` back; ``"joints"``: the model-shaped
        skeleton, each segment turned from its parent as the model places it by ergocap's
        measured joint rotation (:func:`joint_orientations`): the IK returns each joint's
        measured rotation projected on the model's coordinates, and what a joint cannot
        follow stays in its segment's marker error; ``"measured"``: the skeleton turned by
        ergocap's segment orientations as measured (a segment's markers then also carry the
        rotation the joints above it could not follow). ``"joints"`` and ``"measured"`` are
        solved with the clusters weighted from the root down (:func:`ik_weights`).
    motion : ModelMotion, optional
        The take's motion for this mapping, if already solved.
    weighted : bool, optional
        Weight the markers from the root down (:func:`ik_weights`) with OpenSim's IK accuracy
        at :data:`IK_ACCURACY`; default: for ``"joints"`` and ``"measured"``. False: every
        marker at weight 1 and OpenSim's usual accuracy (1e-6).

    Returns
    -------
    OpenSimSetup
    """
    if follow not in FOLLOW:
        raise UsageError(f"--markers-follow (follow) = {follow!r}: expected one of {', '.join(FOLLOW)}")
    q_VCS_BCS = np.asarray(q_VCS_BCS, dtype=float)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = mapping.model
    if defs is None:
        defs = MARKERS if follow == "model" else ik_clusters(mapping, body)
    mm = place_markers(mapping, body, defs)
    skeleton = model_skeleton(mapping, body, mm, defs)
    segs = list(mapping.segments)
    if follow != "measured":
        motion = motion or mapping.solve(q_VCS_BCS, time_s)
    if follow == "model":
        markers = model_markers(mapping, mm, skeleton, motion)
    elif follow == "joints":
        markers = virtual_markers(skeleton, segs, joint_orientations(mapping, body, q_VCS_BCS, motion), time_s)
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
    if weighted is None:
        weighted = follow != "model"
    _sub(ik, "accuracy", f"{IK_ACCURACY:g}" if weighted else "1e-06")
    # What ergocap does not drive stays put (a trunk-rooted suit has no pelvis markers: without
    # this the pelvis and lumbar joints would share the trunk's rotation arbitrarily).
    weights = ik_weights(body, {n: mm.carriers[n] for n in names}) if weighted else None
    _ik_tasks(ik, names, _pinnable(model, mapping.held), "default_value", weights)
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
                        markers, skeleton, follow, weights)
