"""An OpenSim model (``.osim``, format 4.x) read as XML: bodies, joints, coordinates, kinematics.

No OpenSim install is needed. What is read is what a motion needs: the body tree, each
joint's frames and spatial transform, each coordinate's name, order, default value,
range, clamped and locked flags, and the coordinate couplers (``CoordinateCouplerConstraint``).
Forward kinematics (:meth:`OsimModel.transforms`) follows OpenSim's conventions, checked
against OpenSim 4.6 itself in ``tests/export/test_osim_model.py``:

- a ``PhysicalOffsetFrame``'s ``orientation`` is a body-fixed X-Y-Z rotation sequence,
  its ``translation`` is in its parent frame;
- a joint moves its child frame M relative to its parent frame F; the child body then
  sits at ``X_P_F · X_F_M(q) · X_C_M⁻¹``;
- a ``CustomJoint``'s three rotations are body-fixed, in order (each axis expressed in
  the frame after the previous rotations), its translations are along axes of F;
- ``PinJoint`` turns about z; ``UniversalJoint`` about x then y; ``GimbalJoint`` and
  ``BallJoint`` body-fixed x, y, z; ``FreeJoint`` body-fixed x, y, z then translations in
  F; ``SliderJoint`` along x; ``PlanarJoint`` about z and along x, y; ``WeldJoint`` none.

Rotation matrices follow the project's naming (``R_A_B @ v_B = v_A``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .osim_functions import OsimFunction, parse_function

__all__ = ["OsimModel", "OsimJoint", "OsimCoordinate", "TransformAxis", "Coupler", "read_osim", "axis_rotation",
           "xyz_body_fixed"]

Array = NDArray[np.float64]
GROUND = "ground"
_LINEAR = OsimFunction("LinearFunction", np.zeros(0), np.zeros(0), np.array([1.0, 0.0]))


def axis_rotation(axis: ArrayLike, angle_rad: ArrayLike) -> Array:
    """Rotation matrices ``(..., 3, 3)`` about a unit ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    t = np.asarray(angle_rad, dtype=float)[..., None, None]
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1.0 - np.cos(t)) * (K @ K)


def xyz_body_fixed(angles_rad: ArrayLike) -> Array:
    """``Rx(a) @ Ry(b) @ Rz(c)``: OpenSim's frame ``orientation`` (body-fixed X-Y-Z)."""
    a = np.asarray(angles_rad, dtype=float)
    return axis_rotation([1, 0, 0], a[..., 0]) @ axis_rotation([0, 1, 0], a[..., 1]) @ axis_rotation([0, 0, 1], a[..., 2])


@dataclass(frozen=True)
class TransformAxis:
    """One rotation or translation of a joint: ``function(coordinate)`` about/along ``axis`` (in F).

    ``coordinate`` is None for a constant axis (its function has no argument).
    """

    kind: str  # "rotation" | "translation"
    axis: Array
    coordinate: str | None
    function: OsimFunction


@dataclass(frozen=True)
class OsimCoordinate:
    """A generalized coordinate as the model declares it.

    Attributes
    ----------
    name, joint : str
    default : float
        ``default_value`` (rad or m).
    range : tuple of float
        ``(min, max)`` in rad or m.
    clamped, locked : bool
    motion_type : str
        ``"rotational"``, ``"translational"`` or ``"coupled"`` (drives both), as OpenSim 4
        derives it from the joint's axes.
    """

    name: str
    joint: str
    default: float
    range: tuple[float, float]
    clamped: bool
    locked: bool
    motion_type: str


@dataclass(frozen=True)
class Coupler:
    """``dependent = scale · function(independent)`` (a CoordinateCouplerConstraint)."""

    name: str
    dependent: str
    independent: str
    function: OsimFunction
    scale: float


@dataclass(frozen=True)
class OsimJoint:
    """A joint with its frames resolved onto bodies.

    Attributes
    ----------
    name, type : str
    parent, child : str
        Body names (``"ground"`` for the ground).
    R_P_F, p_P_F : numpy.ndarray
        The parent joint frame F in the parent body.
    R_C_M, p_C_M : numpy.ndarray
        The child joint frame M in the child body.
    axes : tuple of TransformAxis
        Rotations in order, then translations.
    coordinates : tuple of str
    """

    name: str
    type: str
    parent: str
    child: str
    R_P_F: Array
    p_P_F: Array
    R_C_M: Array
    p_C_M: Array
    axes: tuple[TransformAxis, ...]
    coordinates: tuple[str, ...]

    def rotation_axes(self) -> tuple[TransformAxis, ...]:
        return tuple(a for a in self.axes if a.kind == "rotation")


@dataclass
class OsimModel:
    """An OpenSim model's kinematic structure (read by :func:`read_osim`).

    Attributes
    ----------
    name : str
    path : str
    bodies : tuple of str
        Body names, parents before children (``"ground"`` is implicit).
    joints : dict of str to OsimJoint
        By child body name.
    coordinates : dict of str to OsimCoordinate
        In the model's order (joint order, then each joint's order).
    couplers : tuple of Coupler
    markers : dict of str to (body, location)
        The model's own marker set, if any.
    length_units : str
    """

    name: str
    path: str
    bodies: tuple[str, ...]
    joints: dict[str, OsimJoint]
    coordinates: dict[str, OsimCoordinate]
    couplers: tuple[Coupler, ...] = ()
    markers: dict[str, tuple[str, Array]] = field(default_factory=dict)
    length_units: str = "meters"

    # -- structure ------------------------------------------------------------------------------
    def parent(self, body: str) -> str | None:
        """The parent body of ``body`` (None for the ground)."""
        return None if body == GROUND else self.joints[body].parent

    def path_to_root(self, body: str) -> list[str]:
        """``body`` and its ancestors up to the ground (inclusive)."""
        out = [body]
        while out[-1] != GROUND:
            out.append(self.joints[out[-1]].parent)
        return out

    def chain(self, ancestor: str, body: str) -> list[OsimJoint]:
        """Joints from ``ancestor`` down to ``body`` (``ancestor`` must be an ancestor)."""
        up = self.path_to_root(body)
        if ancestor not in up:
            raise InputError(f"{self.path}: body {ancestor!r} is not an ancestor of {body!r}")
        return [self.joints[b] for b in reversed(up[: up.index(ancestor)])]

    def dependent(self) -> dict[str, Coupler]:
        """Coordinates set by a coupler, by name."""
        return {c.dependent: c for c in self.couplers}

    def default_values(self) -> dict[str, float]:
        """``{coordinate: default_value}`` with coupled coordinates computed from theirs."""
        vals = {n: c.default for n, c in self.coordinates.items()}
        return self.apply_couplers(vals)

    def apply_couplers(self, values: Mapping[str, ArrayLike]) -> dict[str, Array]:
        """``values`` with every dependent coordinate recomputed from its independent one."""
        out = {k: np.asarray(v, dtype=float) for k, v in values.items()}
        for c in self.couplers:
            if c.independent in out:
                out[c.dependent] = c.scale * c.function(out[c.independent])
        return out

    def scaled(self, factors: Mapping[str, ArrayLike]) -> "OsimModel":
        """A copy scaled per body axis as OpenSim's ModelScaler does: joint frame locations
        in each body, and translation functions by the parent body's factor along their axis.

        ``factors`` maps body names to 3 factors (missing bodies: 1).
        """
        import dataclasses

        f = {b: np.asarray(factors.get(b, np.ones(3)), dtype=float) for b in self.bodies}
        f[GROUND] = np.ones(3)
        joints = {}
        for b, j in self.joints.items():
            Sp, Sc = f[j.parent], f[j.child]
            axes = []
            for a in j.axes:
                if a.kind == "translation":
                    k = float(np.linalg.norm(Sp * (j.R_P_F @ a.axis)))
                    a = TransformAxis(a.kind, a.axis, a.coordinate,
                                      OsimFunction("MultiplierFunction", np.zeros(0), np.zeros(0), np.zeros(0), a.function, k))
                axes.append(a)
            joints[b] = dataclasses.replace(j, p_P_F=j.p_P_F * Sp, p_C_M=j.p_C_M * Sc, axes=tuple(axes))
        markers = {n: (b, loc * f.get(b, np.ones(3))) for n, (b, loc) in self.markers.items()}
        return dataclasses.replace(self, joints=joints, markers=markers)

    # -- kinematics -----------------------------------------------------------------------------
    def joint_transform(self, joint: OsimJoint, values: Mapping[str, ArrayLike]) -> tuple[Array, Array]:
        """``(R_P_C, p_P_C)``: the child body in the parent body, for coordinate ``values``.

        ``values`` maps coordinate names to arrays of one shape ``(...)`` (missing ones
        take their default); the result has shape ``(..., 3, 3)`` and ``(..., 3)``.
        """
        shape = np.shape(next(iter(values.values()))) if values else ()
        R = np.broadcast_to(np.eye(3), shape + (3, 3)).copy()
        p = np.zeros(shape + (3,))
        for ax in joint.axes:
            q = values.get(ax.coordinate, self.coordinates[ax.coordinate].default) if ax.coordinate else 0.0
            f = ax.function(np.broadcast_to(np.asarray(q, dtype=float), shape))
            if ax.kind == "rotation":
                R = R @ axis_rotation(ax.axis, f)
            else:
                p = p + f[..., None] * ax.axis
        # X_P_C = X_P_F · X_F_M · X_C_M^-1
        R_F_C = R @ joint.R_C_M.T
        p_F_C = p - R_F_C @ joint.p_C_M
        return joint.R_P_F @ R_F_C, joint.p_P_F + p_F_C @ joint.R_P_F.T

    def transforms(self, values: Mapping[str, ArrayLike] | None = None) -> dict[str, tuple[Array, Array]]:
        """Every body's ``(R_G_B, p_G_B)`` in the ground for coordinate ``values`` (default pose if None).

        Dependent coordinates are recomputed from their couplers.
        """
        vals = dict(self.default_values())
        if values:
            vals.update({k: np.asarray(v, dtype=float) for k, v in values.items()})
        vals = self.apply_couplers(vals)
        shape = np.broadcast_shapes(*[np.shape(v) for v in vals.values()]) if vals else ()
        vals = {k: np.broadcast_to(v, shape) for k, v in vals.items()}
        out: dict[str, tuple[Array, Array]] = {GROUND: (np.broadcast_to(np.eye(3), shape + (3, 3)), np.zeros(shape + (3,)))}
        for b in self.bodies:
            j = self.joints[b]
            Rp, pp = out[j.parent]
            Rj, pj = self.joint_transform(j, vals)
            out[b] = (Rp @ Rj, pp + (Rp @ pj[..., None])[..., 0])
        return out

    def joint_centre(self, joint: OsimJoint, values: Mapping[str, ArrayLike] | None = None) -> Array:
        """The joint's child frame origin in the ground (its centre) for ``values``."""
        R, p = self.transforms(values)[joint.child]
        return p + np.einsum("...ij,j->...i", R, joint.p_C_M)


# -- reading ------------------------------------------------------------------------------------
def _vec(el: ET.Element | None, tag: str, where: str, default: tuple[float, ...] = (0.0, 0.0, 0.0)) -> Array:
    if el is None:
        return np.array(default, dtype=float)
    txt = el.findtext(tag)
    if txt is None:
        return np.array(default, dtype=float)
    try:
        v = np.array([float(t) for t in txt.split()], dtype=float)
    except ValueError:
        raise InputError(f"{where}: <{tag}>: expected numbers, got {txt.strip()[:60]!r}") from None
    if v.size != len(default):
        raise InputError(f"{where}: <{tag}>: expected {len(default)} numbers, got {v.size}")
    return v


def _bool(txt: str | None) -> bool:
    return (txt or "false").strip().lower() in ("true", "1")


def _frame_path_target(ref: str) -> list[str]:
    """Path parts of a socket reference, without leading ``/`` and ``..``."""
    return [p for p in ref.strip().split("/") if p not in ("", "..", ".")]


def read_osim(path: str | Path) -> OsimModel:
    """Read an OpenSim 4 model file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    OsimModel

    Raises
    ------
    InputError
        Not an OpenSim 4 model, or a joint, frame or function this reader does not
        support (named with the file and element).
    """
    where = str(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise InputError(f"{where}: not an XML file ({e})") from None
    except OSError as e:
        raise InputError(f"{where}: cannot read ({e.strerror or e})") from None
    if root.tag != "OpenSimDocument" or root.find("Model") is None:
        raise InputError(f"{where}: not an OpenSim model (expected <OpenSimDocument><Model>)")
    version = int(float(root.get("Version", "0")))
    if version < 40000:
        raise InputError(f"{where}: OpenSim model format {version} (3.x); open and save it in OpenSim 4 to convert it")
    m = root.find("Model")
    assert m is not None
    name = m.get("name", Path(path).stem)
    bodies_el = m.findall("BodySet/objects/Body")
    body_names = [b.get("name", "") for b in bodies_el]
    joints_el = list(m.find("JointSet/objects") or [])

    def resolve(ref: str, local: dict[str, ET.Element], jw: str, depth: int = 0) -> tuple[str, Array, Array]:
        """(body, R_body_frame, p_body_frame) of a socket reference."""
        if depth > 20:
            raise InputError(f"{jw}: frame references loop at {ref!r}")
        parts = _frame_path_target(ref)
        if len(parts) == 1 and parts[0] in local:
            fr = local[parts[0]]
            fw = f"{jw} frame {parts[0]!r}"
            parent = fr.findtext("socket_parent")
            if parent is None:
                raise InputError(f"{fw}: no <socket_parent>")
            b, R0, p0 = resolve(parent, local, jw, depth + 1)
            R = xyz_body_fixed(_vec(fr, "orientation", fw))
            p = _vec(fr, "translation", fw)
            return b, R0 @ R, p0 + R0 @ p
        if parts == [GROUND] or parts == ["ground"]:
            return GROUND, np.eye(3), np.zeros(3)
        if len(parts) >= 2 and parts[0] == "bodyset" and parts[1] in body_names:
            if len(parts) == 2:
                return parts[1], np.eye(3), np.zeros(3)
        if len(parts) == 1 and parts[0] in body_names:  # 4.0 short form
            return parts[0], np.eye(3), np.zeros(3)
        if len(parts) == 3 and parts[0] == "jointset":
            other = next((j for j in joints_el if j.get("name") == parts[1]), None)
            if other is not None:
                loc = {f.get("name", ""): f for f in other.findall("frames/PhysicalOffsetFrame")}
                if parts[2] in loc:
                    return resolve(parts[2], loc, f"{where}: joint {parts[1]!r}", depth + 1)
        raise InputError(f"{jw}: cannot resolve frame {ref!r} (expected a frame of the joint, /ground or /bodyset/<body>)")

    joints: dict[str, OsimJoint] = {}
    coords: dict[str, OsimCoordinate] = {}
    order: list[str] = []
    for jel in joints_el:
        jtype = jel.tag
        jname = jel.get("name", "")
        jw = f"{where}: joint {jname!r} ({jtype})"
        local = {f.get("name", ""): f for f in jel.findall("frames/PhysicalOffsetFrame")}
        pref, cref = jel.findtext("socket_parent_frame"), jel.findtext("socket_child_frame")
        if pref is None or cref is None:
            raise InputError(f"{jw}: needs <socket_parent_frame> and <socket_child_frame>")
        pb, R_P_F, p_P_F = resolve(pref, local, jw)
        cb, R_C_M, p_C_M = resolve(cref, local, jw)
        if cb == GROUND:
            raise InputError(f"{jw}: the ground cannot be a joint's child")
        if cb in joints:
            raise InputError(f"{jw}: body {cb!r} is already the child of joint {joints[cb].name!r} (closed loops "
                             "are constraints in OpenSim)")
        cnames = [c.get("name", "") for c in jel.findall("coordinates/Coordinate")]
        axes = _joint_axes(jel, jtype, cnames, jw)
        for a in axes:
            if a.coordinate is not None and a.coordinate not in cnames:
                raise InputError(f"{jw}: transform axis uses coordinate {a.coordinate!r}, not one of the joint's {cnames}")
        for cel in jel.findall("coordinates/Coordinate"):
            cn = cel.get("name", "")
            cw = f"{jw} coordinate {cn!r}"
            rng = _vec(cel, "range", cw, (-np.inf, np.inf))
            mt = _motion_type(cn, axes)
            coords[cn] = OsimCoordinate(cn, jname, float(cel.findtext("default_value", "0")), (float(rng[0]), float(rng[1])),
                                        _bool(cel.findtext("clamped")), _bool(cel.findtext("locked")), mt)
        joints[cb] = OsimJoint(jname, jtype, pb, cb, R_P_F, p_P_F, R_C_M, p_C_M, tuple(axes), tuple(cnames))
        order.append(cb)
    missing = [b for b in body_names if b not in joints]
    if missing:
        raise InputError(f"{where}: bodies {missing} have no joint (every body needs one to the tree)")
    # Bodies in tree order (parents first), keeping the file's order among siblings.
    placed: list[str] = []
    seen = {GROUND}
    pending = list(order)
    while pending:
        nxt = [b for b in pending if joints[b].parent in seen]
        if not nxt:
            raise InputError(f"{where}: joints {[joints[b].name for b in pending]} do not connect to the ground")
        for b in nxt:
            placed.append(b)
            seen.add(b)
        pending = [b for b in pending if b not in seen]
    # Coordinates in the order of the joint set, each joint's in its order.
    ordered = {n: coords[n] for jel in joints_el for n in (c.get("name", "") for c in jel.findall("coordinates/Coordinate"))}
    couplers = []
    for cel in m.findall("ConstraintSet/objects/CoordinateCouplerConstraint"):
        cw = f"{where}: constraint {cel.get('name', '')!r}"
        if not _bool(cel.findtext("isEnforced", "true")):
            continue
        indep = (cel.findtext("independent_coordinate_names") or "").split()
        dep = (cel.findtext("dependent_coordinate_name") or "").strip()
        fel = cel.find("coupled_coordinates_function")
        if len(indep) != 1 or dep not in ordered or indep[0] not in ordered or fel is None or not len(fel):
            raise InputError(f"{cw}: expected one independent and one dependent coordinate of the model and a function")
        couplers.append(Coupler(cel.get("name", ""), dep, indep[0], parse_function(fel[0], cw),
                                float(cel.findtext("scale_factor", "1"))))
    markers = {}
    for mel in m.findall("MarkerSet/objects/Marker"):
        ref = mel.findtext("socket_parent_frame") or ""
        parts = _frame_path_target(ref)
        body = parts[-1] if parts else ""
        if body in body_names or body == GROUND:
            markers[mel.get("name", "")] = (body, _vec(mel, "location", f"{where}: marker {mel.get('name')!r}"))
    return OsimModel(name, where, tuple(placed), joints, ordered, tuple(couplers), markers,
                     (m.findtext("length_units") or "meters").strip())


def _motion_type(coordinate: str, axes: list[TransformAxis]) -> str:
    """OpenSim 4's rule: rotational if a rotation axis takes the coordinate through a linear
    function, else translational if a translation axis does, else coupled. Only rotational
    coordinates are in degrees in an ``inDegrees=yes`` motion (OpenSim writes and reads the
    others, e.g. Rajagopal's ``knee_angle_r_beta``, in radians or metres)."""
    for kind, name in (("rotation", "rotational"), ("translation", "translational")):
        if any(a.kind == kind and a.coordinate == coordinate and a.function.kind == "LinearFunction" for a in axes):
            return name
    return "coupled"


_AXIS = {"x": np.array([1.0, 0, 0]), "y": np.array([0, 1.0, 0]), "z": np.array([0, 0, 1.0])}
#: Fixed joints: (kind, axis, index of the coordinate) in the order they are applied.
_FIXED_JOINTS: dict[str, tuple[tuple[str, str, int], ...]] = {
    "WeldJoint": (),
    "PinJoint": (("rotation", "z", 0),),
    "SliderJoint": (("translation", "x", 0),),
    "UniversalJoint": (("rotation", "x", 0), ("rotation", "y", 1)),
    "GimbalJoint": (("rotation", "x", 0), ("rotation", "y", 1), ("rotation", "z", 2)),
    "BallJoint": (("rotation", "x", 0), ("rotation", "y", 1), ("rotation", "z", 2)),
    "FreeJoint": (("rotation", "x", 0), ("rotation", "y", 1), ("rotation", "z", 2),
                  ("translation", "x", 3), ("translation", "y", 4), ("translation", "z", 5)),
    "PlanarJoint": (("rotation", "z", 0), ("translation", "x", 1), ("translation", "y", 2)),
}


def _joint_axes(jel: ET.Element, jtype: str, cnames: list[str], jw: str) -> list[TransformAxis]:
    if jtype in _FIXED_JOINTS:
        spec = _FIXED_JOINTS[jtype]
        if len(cnames) != len(spec):
            raise InputError(f"{jw}: a {jtype} has {len(spec)} coordinates, the file lists {len(cnames)}")
        return [TransformAxis(k, _AXIS[a], cnames[i], _LINEAR) for k, a, i in spec]
    if jtype != "CustomJoint":
        raise InputError(f"{jw}: joint type {jtype} is not supported (CustomJoint, {', '.join(_FIXED_JOINTS)})")
    st = jel.find("SpatialTransform")
    if st is None:
        raise InputError(f"{jw}: CustomJoint without a <SpatialTransform>")
    axes: list[TransformAxis] = []
    for kind in ("rotation", "translation"):
        for i in (1, 2, 3):
            ta = next((t for t in st.findall("TransformAxis") if t.get("name") == f"{kind}{i}"), None)
            if ta is None:
                continue
            aw = f"{jw} {kind}{i}"
            axis = _vec(ta, "axis", aw)
            if np.linalg.norm(axis) < 1e-12:
                raise InputError(f"{aw}: zero axis")
            cs = (ta.findtext("coordinates") or "").split()
            if len(cs) > 1:
                raise InputError(f"{aw}: functions of several coordinates ({cs}) are not supported")
            fel = next((c for c in ta if c.tag not in ("coordinates", "axis", "function")), None)
            if fel is None:  # the 3.x-style wrapper <function><LinearFunction>…</function>
                fwrap = ta.find("function")
                fel = fwrap[0] if fwrap is not None and len(fwrap) else None
            if fel is None:
                func = _LINEAR if cs else OsimFunction("Constant", np.zeros(0), np.zeros(0), np.zeros(1))
            else:
                func = parse_function(fel, aw)
            if not cs and func.kind != "Constant":
                func = OsimFunction("Constant", np.zeros(0), np.zeros(0), np.array([float(func(0.0))]))
            unit = axis / np.linalg.norm(axis)
            axes.append(TransformAxis(kind, unit, cs[0] if cs else None, func))
    return axes
