"""ergocap's skeleton for the exporters: segment origins, the standing height, and segment
orientations rebuilt from a joint-angle table.

A kinematics CSV/Parquet (``ergocap kinematics -o``) holds joint angles, not segment
orientations. :func:`orientations_from_angles` composes them back down the tree
(``q_VCS_child = q_VCS_parent ⊗ q_joint``, the inverse of ``docs/conventions.md``'s
decomposition), with two things the table does not hold: the root segment's orientation
in VCS (taken as the neutral one, so the root does not turn) and the angle a joint does
not report (the elbow's and the wrist's middle/third Euler angle, taken as zero). Every
angle the table holds is reproduced exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import BodyModel, build_body_model
from ..errors import InputError
from ..io import write_bvh
from ..kinematics.angles import JOINTS, joint_for_child, vector_map
from ..rotations import from_euler, identity, multiply, rotate
from ..segments import FULL_SUIT, SEGMENTS

__all__ = ["neutral_origins", "segment_origins", "standing_height_m", "write_skeleton_bvh", "AngleTake",
           "orientations_from_angles"]

Array = NDArray[np.float64]


def neutral_origins(body: BodyModel) -> dict[str, Array]:
    """Each segment's origin in VCS in the neutral pose (the root's at the VCS origin)."""
    out: dict[str, Array] = {}
    for s in body.segments:
        p = body.parents[s]
        out[s] = np.zeros(3) if p is None else out[p] + np.asarray(body.origin_offset_m[s], dtype=float)
    return out


def segment_origins(body: BodyModel, segments: Sequence[str], q_VCS_BCS: Array) -> Array:
    """Segment origins ``(N, K, 3)`` in VCS (Eq. 16) for orientations in ``segments`` order."""
    q = np.asarray(q_VCS_BCS, dtype=float)
    idx = {s: i for i, s in enumerate(segments)}
    out = np.zeros(q.shape[:2] + (3,))
    for s in body.segments:
        if s not in idx:
            continue
        p = body.parents[s]
        if p is None or p not in idx:
            continue
        out[:, idx[s]] = out[:, idx[p]] + rotate(q[:, idx[p]], np.asarray(body.origin_offset_m[s], dtype=float))
    return out


def standing_height_m(body: BodyModel) -> float:
    """Height of the root segment's origin above the floor in the neutral pose.

    From the whole body of the same anthropometry (the feet need not carry IMUs): the
    lowest neutral point of a full body, under the root's origin.
    """
    full = build_body_model(FULL_SUIT, body.lengths.height_m, body.lengths.model, dict(body.overrides_m))
    o = neutral_origins(full)
    lowest = min(float(o[p.segment][2] + p.offset_m[2]) for p in full.points)
    return float(o[body.root][2] - lowest)


def write_skeleton_bvh(path, body: BodyModel, segments: Sequence[str], time_s: Array, q_VCS_BCS: Array) -> None:
    """Write ergocap's skeleton as a BVH: the one writer of ``ergocap kinematics --bvh`` and ``ergocap export --bvh``.

    Joints are the ``segments`` (offsets from the body's neutral geometry), and each leaf
    segment ends at its end point (an ``End Site``: the toe for a foot, the neck for a
    chest without a head), so a viewer draws the leaf's length too.
    """
    segs = list(segments)
    leaves = [s for s in segs if not any(body.parents[c] == s for c in segs)]
    ends = {p.segment: p.offset_m for p in body.points if p.segment in leaves and np.any(p.offset_m)}
    write_bvh(path, time_s, segs, [body.parents[s] for s in segs],
              np.stack([body.origin_offset_m[s] for s in segs]), q_VCS_BCS, end_offsets_m=ends)


@dataclass
class AngleTake:
    """Segment orientations rebuilt from a joint-angle table.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    segments : tuple of str
        Segments the table's joints connect, in tree order.
    q_VCS_BCS : numpy.ndarray, shape (N, K, 4)
    notes : list of str
        What the table could not give (the root's orientation, unreported angles).
    """

    time_s: Array
    segments: tuple[str, ...]
    q_VCS_BCS: Array
    notes: list[str]


def _joint_parent(child: str, present: Sequence[str]) -> str | None:
    d = SEGMENTS[child]
    jd = joint_for_child(d.kind)
    if jd is None:
        return None
    return next((p for p in present if SEGMENTS[p].kind == jd.parent_kind and SEGMENTS[p].side in (d.side, "")), None)


def orientations_from_angles(table: Mapping[str, Array], where: str = "the table") -> AngleTake:
    """Rebuild ``q_VCS_BCS`` from an angle table (``time_s`` and ``<side>_<joint>_<dof>_deg`` columns).

    Raises
    ------
    InputError
        No ``time_s`` column or no joint with all of its angle columns.
    """
    if "time_s" not in table:
        raise InputError(f"{where}: no 'time_s' column; expected ergocap's joint-angle table (ergocap kinematics -o)")
    t = np.asarray(table["time_s"], dtype=float)
    n = t.size
    joints: dict[str, tuple[str, str]] = {}  # child segment -> (joint, side)
    for seg, d in SEGMENTS.items():
        jd = joint_for_child(d.kind)
        if jd is None:
            continue
        prefix = f"{d.side}_" if d.side else ""
        cols = [f"{prefix}{jd.name}_{dof}_deg" for dof, _, _ in jd.dofs]
        if all(c in table for c in cols):
            joints[seg] = (jd.name, d.side)
    if not joints:
        raise InputError(f"{where}: no complete joint (e.g. right_elbow_flexion_deg and right_elbow_pronation_deg); "
                         "expected the columns of ergocap kinematics -o")
    present: list[str] = []
    for seg in SEGMENTS:  # tree order
        if seg in joints:
            jd = JOINTS[joints[seg][0]]
            parent_kind, side = jd.parent_kind, SEGMENTS[seg].side
            parent = next((p for p in SEGMENTS if SEGMENTS[p].kind == parent_kind and SEGMENTS[p].side in (side, "")), None)
            for s in (parent, seg):
                if s is not None and s not in present:
                    present.append(s)
    present = [s for s in SEGMENTS if s in present]
    q = np.empty((n, len(present), 4))
    root = present[0]
    notes = [f"{where}: the root segment ({root}) has no orientation in a joint-angle table: held at neutral"]
    missing_dofs = []
    for k, seg in enumerate(present):
        if seg not in joints:
            if k == 0:
                q[:, k] = identity(n)
                continue
            raise InputError(f"{where}: no angles for the joint above {seg}")
        jname, side = joints[seg]
        jd = JOINTS[jname]
        prefix = f"{side}_" if side else ""
        eul = np.zeros((n, 3))
        for dof, i, sign in jd.dofs:
            eul[:, i] = sign * np.radians(np.asarray(table[f"{prefix}{jname}_{dof}_deg"], dtype=float))
        used = {i for _, i, _ in jd.dofs}
        if len(used) < 3:
            missing_dofs.append(f"{prefix}{jname}")
        qj = from_euler(jd.sequence, eul)
        B = vector_map(jname, side)
        q_joint = np.concatenate([qj[:, :1], qj[:, 1:] @ B], axis=-1)  # inverse of the change of axes (B orthogonal)
        parent = _joint_parent(seg, present)
        q[:, k] = multiply(q[:, present.index(parent)], q_joint)
    if missing_dofs:
        notes.append(f"{where}: {', '.join(missing_dofs)} report two of their three Euler angles; the third is taken as 0")
    return AngleTake(t, tuple(present), q, notes)
