"""Biovision BVH motion files: a segment tree with per-frame joint rotations.

Written as the thesis's AnyBody import expects (3.3.2): every joint carries
``Zrotation Yrotation Xrotation`` in degrees, the intrinsic ZYX decomposition of its
**local** rotation ``q_parent* ⊗ q_child`` (``q_VCS_BCS`` of parent and child; for the
root, its ``q_VCS_BCS`` itself); the root also carries ``Xposition Yposition
Zposition``. BVH's rest pose has every local rotation at identity, which is ergocap's
neutral pose (every BCS parallel to VCS), so each ``OFFSET`` is the segment origin
relative to its parent's, in VCS axes (x anterior, y left, **z up** — not the y-up of
many animation tools; tell the importer). Lengths are written in centimetres by
default (``length_unit="m"`` for metres); BVH itself does not record the unit.
Gaps (NaN) are written as ``nan``; a gap of a parent makes its children's local
rotations NaN too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..rotations import as_euler, conjugate, from_axis_angle, identity, multiply
from ._text import is_float as _is_float
from ._text import read_lines
from .recording import InputError, check_rate

__all__ = ["write_bvh", "read_bvh", "BvhMotion"]

Array = NDArray[np.float64]
_SCALE = {"cm": 100.0, "m": 1.0}
#: Limits of a hierarchy: a body has tens of joints (deep nesting would exhaust the parser).
MAX_JOINTS = 1000
MAX_JOINT_DEPTH = 100
_AXIS = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}


@dataclass
class BvhMotion:
    """Contents of a BVH file.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    segments : tuple of str
        Joint names (K) in file order (parents before children).
    parents : tuple of (str or None)
        Parent of each segment, None for the root.
    offsets_m : numpy.ndarray, shape (K, 3)
        ``OFFSET`` of each joint, metres.
    q_VCS_BCS : numpy.ndarray, shape (N, K, 4)
        Orientation of every segment in the file's root frame (composed down the tree).
    root_position_m : numpy.ndarray, shape (N, 3)
    rate_hz : float
    end_offsets_m : dict of str to numpy.ndarray
        ``End Site`` offsets by the name of the joint they end.
    """

    time_s: Array
    segments: tuple[str, ...]
    parents: tuple[str | None, ...]
    offsets_m: Array
    q_VCS_BCS: Array
    root_position_m: Array
    rate_hz: float
    end_offsets_m: dict[str, Array] = field(default_factory=dict)


def _parent_index(segments: Sequence[str], parents: Sequence[str | int | None]) -> list[int]:
    if len(parents) != len(segments):
        raise InputError(f"parents: expected one entry per segment ({len(segments)}), got {len(parents)}")
    if len(set(segments)) != len(segments):
        raise InputError(f"segments: names must be unique, got {list(segments)}")
    out = []
    for s, p in zip(segments, parents):
        if p is None or p == -1 or p == "":
            out.append(-1)
        elif isinstance(p, (int, np.integer)):
            if not 0 <= p < len(segments):
                raise InputError(f"parents[{s!r}] = {p}: not a segment index")
            out.append(int(p))
        elif p in segments:
            out.append(list(segments).index(p))
        else:
            raise InputError(f"parents[{s!r}] = {p!r}: not one of the segments {list(segments)}")
    roots = [s for s, p in zip(segments, out) if p < 0]
    if len(roots) != 1:
        raise InputError(f"parents: a BVH tree needs exactly one root (parent None), got {roots}")
    # Walk up from every segment: a cycle would never reach the root.
    for k in range(len(segments)):
        seen, j = set(), k
        while j >= 0:
            if j in seen:
                raise InputError(f"parents: cycle through segment {segments[k]!r}")
            seen.add(j)
            j = out[j]
    return out


def _num(x: float) -> str:
    return "nan" if not np.isfinite(x) else f"{x:.10g}"


def write_bvh(
    path: str | Path,
    time_s: ArrayLike,
    segments: Sequence[str],
    parents: Sequence[str | int | None],
    offsets_m: ArrayLike | Mapping[str, ArrayLike],
    q_VCS_BCS: ArrayLike,
    root_position_m: ArrayLike | None = None,
    *,
    length_unit: Literal["cm", "m"] = "cm",
    end_offsets_m: Mapping[str, ArrayLike] | None = None,
) -> None:
    """Write segment orientations as a BVH motion.

    Parameters
    ----------
    path : str or Path
    time_s : array_like, shape (N,)
        Uniformly spaced frame times (``Frame Time`` is their spacing).
    segments : sequence of str
        Segment (joint) names, K.
    parents : sequence of str, int or None
        Parent of each segment by name or index; None (or -1) for the single root.
    offsets_m : array_like, shape (K, 3), or mapping of name to 3-vector
        Each segment's origin relative to its parent's origin in the neutral pose, in
        VCS axes, metres (the root's is usually zero).
    q_VCS_BCS : array_like, shape (N, K, 4)
        Orientation of every segment in the virtual frame.
    root_position_m : array_like, shape (N, 3), optional
        Root origin in VCS per frame; zeros if omitted.
    length_unit : {"cm", "m"}
        Unit of ``OFFSET`` and root position in the file.
    end_offsets_m : mapping of str to 3-vector, optional
        ``End Site`` offset of leaf segments (e.g. the hand's length); zero if omitted.
    """
    if length_unit not in _SCALE:
        raise InputError(f"length_unit = {length_unit!r}: expected 'cm' or 'm'")
    scale = _SCALE[length_unit]
    segments = [str(s) for s in segments]
    par = _parent_index(segments, parents)
    k = len(segments)
    t = np.asarray(time_s, dtype=float)
    q = np.asarray(q_VCS_BCS, dtype=float)
    if q.shape != (t.shape[0], k, 4):
        raise InputError(f"q_VCS_BCS: expected shape (N={t.shape[0]}, K={k}, 4), got {q.shape}")
    if isinstance(offsets_m, Mapping):
        missing = [s for s in segments if s not in offsets_m]
        if missing:
            raise InputError(f"offsets_m: no offset for {missing}")
        off = np.array([np.asarray(offsets_m[s], dtype=float) for s in segments])
    else:
        off = np.asarray(offsets_m, dtype=float)
    if off.shape != (k, 3):
        raise InputError(f"offsets_m: expected shape (K={k}, 3), got {off.shape}")
    root_pos = np.zeros((t.shape[0], 3)) if root_position_m is None else np.asarray(root_position_m, dtype=float)
    if root_pos.shape != (t.shape[0], 3):
        raise InputError(f"root_position_m: expected shape (N={t.shape[0]}, 3), got {root_pos.shape}")
    if t.shape[0] >= 2:
        dt = np.diff(t)
        if np.any(dt <= 0) or np.ptp(dt) > 1e-6 * np.mean(dt):
            raise InputError("time_s: BVH needs uniformly spaced, increasing frame times")
        frame_time = float(t[-1] - t[0]) / (t.shape[0] - 1)
    elif t.shape[0] == 1:
        frame_time = 1.0
    else:
        raise InputError("time_s: BVH needs at least one frame")

    children = {j: [i for i in range(k) if par[i] == j] for j in range(k)}
    order: list[int] = []
    ends = dict(end_offsets_m or {})
    out: list[str] = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        pad = "\t" * depth
        order.append(j)
        kind = "ROOT" if par[j] < 0 else "JOINT"
        out.append(f"{pad}{kind} {segments[j]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET " + " ".join(_num(v) for v in off[j] * scale))
        chans = "Zrotation Yrotation Xrotation"
        out.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {chans}" if par[j] < 0 else f"{pad}\tCHANNELS 3 {chans}")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            e = np.asarray(ends.get(segments[j], np.zeros(3)), dtype=float) * scale
            out.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET " + " ".join(_num(v) for v in e), f"{pad}\t}}"])
        out.append(f"{pad}}}")

    emit(par.index(-1), 0)
    parent_q = np.stack([q[:, p] if p >= 0 else identity(t.shape[0]) for p in par], axis=1)
    local = multiply(conjugate(parent_q), q)
    zyx = np.degrees(as_euler(local, "ZYX"))  # (N, K, 3): z, y, x
    out += ["MOTION", f"Frames: {t.shape[0]}", f"Frame Time: {frame_time!r}"]
    for i in range(t.shape[0]):
        vals = [*(root_pos[i] * scale)]
        for j in order:
            vals += list(zyx[i, j])
        out.append(" ".join(_num(v) for v in vals))
    Path(path).write_text("\n".join(out) + "\n")


def read_bvh(path: str | Path, length_unit: Literal["cm", "m"] = "cm") -> BvhMotion:
    """Read a BVH file (any rotation channel order; position channels on the root only).

    Parameters
    ----------
    path : str or Path
    length_unit : {"cm", "m"}
        Unit the file's lengths are in.

    Returns
    -------
    BvhMotion
        Orientations composed down the tree from the local rotations (each the intrinsic
        product of its rotation channels in the listed order).

    Raises
    ------
    InputError
        On a malformed hierarchy or motion block, naming the file and line.
    """
    if length_unit not in _SCALE:
        raise InputError(f"length_unit = {length_unit!r}: expected 'cm' or 'm'")
    scale = _SCALE[length_unit]
    where = str(path)
    lines = read_lines(path)
    tokens: list[tuple[str, int]] = [(tok, i + 1) for i, ln in enumerate(lines) for tok in ln.split()]
    pos = 0

    def take(expect: str | None = None) -> tuple[str, int]:
        nonlocal pos
        if pos >= len(tokens):
            raise InputError(f"{where}: unexpected end of file" + (f"; expected {expect!r}" if expect else ""))
        tok, ln = tokens[pos]
        pos += 1
        if expect is not None and tok != expect:
            raise InputError(f"{where}: line {ln}: expected {expect!r}, got {tok!r}")
        return tok, ln

    def number() -> float:
        tok, ln = take()
        try:
            v = float(tok)
        except ValueError:
            raise InputError(f"{where}: line {ln}: expected a number, got {tok!r}") from None
        if not np.isfinite(v):
            raise InputError(f"{where}: line {ln}: expected a finite number, got {tok!r}")
        return v

    def count(tok: str, ln: int, what: str) -> int:
        if not (tok.isascii() and tok.isdigit()) or len(tok) > 9:
            raise InputError(f"{where}: line {ln}: {what}: expected a count, got {tok!r}")
        return int(tok)

    names: list[str] = []
    parents: list[str | None] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    ends: dict[str, Array] = {}

    def joint(parent: str | None, depth: int = 0) -> None:
        name, ln = take()
        if depth > MAX_JOINT_DEPTH or len(names) >= MAX_JOINTS:
            raise InputError(f"{where}: line {ln}: more than {MAX_JOINTS} joints or a chain deeper than "
                             f"{MAX_JOINT_DEPTH}; not a body hierarchy")
        if name in names:
            raise InputError(f"{where}: line {ln}: joint name {name!r} used twice; expected unique names")
        take("{")
        names.append(name)
        parents.append(parent)
        take("OFFSET")
        offsets.append([number() for _ in range(3)])
        take("CHANNELS")
        tok, ln = take()
        n_ch = count(tok, ln, "CHANNELS")
        if n_ch > 6:
            raise InputError(f"{where}: line {ln}: CHANNELS {n_ch}: at most 6 (3 positions, 3 rotations)")
        ch = [take()[0] for _ in range(n_ch)]
        for c in ch:
            if c not in ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"):
                raise InputError(f"{where}: line {ln}: unknown channel {c!r}")
            if parent is not None and c.endswith("position"):
                raise InputError(f"{where}: line {ln}: position channel {c} on non-root joint {name!r} is not supported")
        channels.append(ch)
        while True:
            tok, ln = take()
            if tok == "}":
                return
            if tok == "JOINT":
                joint(name, depth + 1)
            elif tok == "End":
                take("Site")
                take("{")
                take("OFFSET")
                ends[name] = np.array([number() for _ in range(3)]) / scale
                take("}")
            else:
                raise InputError(f"{where}: line {ln}: expected JOINT, End Site or '}}', got {tok!r}")

    take("HIERARCHY")
    take("ROOT")
    joint(None)
    take("MOTION")
    take("Frames:")
    tok, ln = take()
    n = count(tok, ln, "Frames")
    take("Frame")
    take("Time:")
    frame_time = number()
    if not frame_time > 0:
        raise InputError(f"{where}: Frame Time: expected a positive number, got {frame_time}")
    rate = check_rate(1.0 / frame_time, f"{where}: Frame Time {frame_time}")
    width = sum(len(c) for c in channels)
    first_line = tokens[pos][1] if pos < len(tokens) else len(lines) + 1
    data_lines = [(i + 1, lines[i].split()) for i in range(first_line - 1, len(lines)) if lines[i].strip()]
    if len(data_lines) != n:
        raise InputError(f"{where}: line {first_line}: Frames: {n} but {len(data_lines)} motion lines follow")
    vals = np.empty((n, width))
    for r, (ln, parts) in enumerate(data_lines):
        if len(parts) != width:
            raise InputError(f"{where}: line {ln}: expected {width} channel values, got {len(parts)}")
        try:
            vals[r] = [float(x) for x in parts]
        except ValueError:
            bad = next(x for x in parts if not _is_float(x))
            raise InputError(f"{where}: line {ln}: expected a number, got {bad!r}") from None
        if np.isinf(vals[r]).any():
            raise InputError(f"{where}: line {ln}: an infinite channel value; expected numbers (nan for a gap)")

    k = len(names)
    q = np.empty((n, k, 4))
    root_pos = np.zeros((n, 3))
    col = 0
    for j, ch in enumerate(channels):
        local = identity(n)
        for c in ch:
            v = vals[:, col]
            col += 1
            if c.endswith("position"):
                root_pos[:, "XYZ".index(c[0])] = v / scale
            else:
                local = multiply(local, from_axis_angle(_AXIS[c[0]], np.radians(v)))
        p = parents[j]
        q[:, j] = local if p is None else multiply(q[:, names.index(p)], local)
    return BvhMotion(
        time_s=np.arange(n) * frame_time,
        segments=tuple(names),
        parents=tuple(parents),
        offsets_m=np.array(offsets) / scale,
        q_VCS_BCS=q,
        root_position_m=root_pos,
        rate_hz=rate,
        end_offsets_m=ends,
    )

