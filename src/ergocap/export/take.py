"""One take through every exporter: what ``ergocap export`` and ``ergocap kinematics --mot-model`` run.

A :class:`Take` is what the exporters need (times, segment orientations, the body), from
a kinematics result or a joint-angle table; :func:`export_take` writes the requested
files and returns a summary (what was written, the model mapping's residuals, clamped
frames, notes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..body.model import BodyModel
from ..errors import UsageError
from ..kinematics import KinematicsResult
from .markers import virtual_markers, write_c3d, write_trc
from .model_motion import MotionMapping, write_model_mot
from .opensim_setup import write_opensim_setup
from .osim_model import read_osim
from .skeleton import orientations_from_angles, write_skeleton_bvh

__all__ = ["Take", "export_take"]

Array = NDArray[np.float64]


@dataclass
class Take:
    """Times, segment orientations and the body of one take.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
    segments : tuple of str
    q_VCS_BCS : numpy.ndarray, shape (N, K, 4)
    body : BodyModel
        Over the same segments.
    notes : list of str
    name : str
    """

    time_s: Array
    segments: tuple[str, ...]
    q_VCS_BCS: Array
    body: BodyModel
    notes: list[str] = field(default_factory=list)
    name: str = "take"

    @classmethod
    def from_result(cls, result: KinematicsResult, body: BodyModel, name: str = "take") -> "Take":
        """From :func:`ergocap.kinematics.compute_kinematics` (or ``Pipeline.kinematics``)."""
        return cls(result.time_s, tuple(result.segments), result.q_VCS_BCS, body, [], name)

    @classmethod
    def from_table(cls, table: Mapping[str, Array], body_for: Any, where: str = "the table", name: str = "take") -> "Take":
        """From a joint-angle table (``ergocap kinematics -o``); ``body_for(segments)`` builds the body.

        The root segment does not turn (the table has no orientation for it) and the
        angle a joint does not report is zero (:func:`~ergocap.export.skeleton.orientations_from_angles`).
        """
        at = orientations_from_angles(table, where)
        body = body_for(at.segments)
        t = at.time_s
        if t.size > 2:  # a CSV rounds the times: restore the uniform grid they were written from
            dt = np.diff(t)
            step = float(np.median(dt))
            if step > 0 and np.max(np.abs(dt - step)) < 0.01 * step:
                t = t[0] + step * np.arange(t.size)
        return cls(t, at.segments, at.q_VCS_BCS, body, list(at.notes), name)


def export_take(take: Take, *, mot_model: str | Path | None = None, mot: str | Path | None = None,
                trc: str | Path | None = None, c3d: str | Path | None = None, bvh: str | Path | None = None,
                opensim_dir: str | Path | None = None, unlock: Sequence[str] = (), follow: str = "model",
                mass_kg: float | None = None, clamp: bool = True, absorb_twist: bool = True) -> dict[str, Any]:
    """Write the requested exports of a take.

    Parameters
    ----------
    take : Take
    mot_model : path, optional
        An OpenSim model (``.osim``): ``mot`` then holds its coordinates, and
        ``opensim_dir`` its marker set and scale/IK setups.
    mot : path, optional
        The model's motion (needs ``mot_model``).
    trc, c3d : path, optional
        Virtual markers on ergocap's skeleton (TRC in OpenSim axes, C3D in VCS axes).
    bvh : path, optional
        The BVH skeleton animation.
    opensim_dir : path, optional
        Model-shaped virtual markers with the marker set, static trial, scale and IK
        setups for ``mot_model`` (:func:`~ergocap.export.opensim_setup.write_opensim_setup`).
    unlock : sequence of str
        Locked model coordinates to fit anyway.
    clamp : bool
        Keep clamped coordinates in the model's ranges (default, as OpenSim does).
    absorb_twist : bool
        See :meth:`~ergocap.export.MotionMapping.build`.
    follow : {"model", "joints", "measured"}
        What the markers in ``opensim_dir`` carry (:func:`~ergocap.export.write_opensim_setup`).
    mass_kg : float, optional
        For the scale setup.

    Returns
    -------
    dict
        ``written`` (kind → path), ``notes``, and ``motion`` (the model mapping's summary) when a model is given.

    Raises
    ------
    UsageError
        ``mot`` or ``opensim_dir`` without ``mot_model``, or nothing to write.
    """
    if (mot is not None or opensim_dir is not None) and mot_model is None:
        raise UsageError("--mot and --opensim-dir need --mot-model MODEL.osim (the model whose coordinates to write)")
    if all(v is None for v in (mot, trc, c3d, bvh, opensim_dir)):
        raise UsageError("nothing to write: give --mot, --trc, --c3d, --bvh or --opensim-dir")
    out: dict[str, Any] = {"written": {}, "notes": list(take.notes), "frames": int(take.time_s.size)}
    motion = None
    mapping = None
    if mot_model is not None:
        model = read_osim(mot_model)
        mapping = MotionMapping.build(model, take.segments, unlock=unlock, clamp=clamp, absorb_twist=absorb_twist)
        motion = mapping.solve(take.q_VCS_BCS, take.time_s)
        out["notes"] += mapping.notes
        out["motion"] = motion.summary()
        out["mapping"] = mapping.table()
        if mot is not None:
            _parent(mot)
            write_model_mot(mot, motion)
            out["written"]["mot"] = str(mot)
    if trc is not None or c3d is not None:
        vm = virtual_markers(take.body, take.segments, take.q_VCS_BCS, take.time_s)
        if trc is not None:
            _parent(trc)
            write_trc(trc, vm)
            out["written"]["trc"] = str(trc)
        if c3d is not None:
            _parent(c3d)
            write_c3d(c3d, vm)
            out["written"]["c3d"] = str(c3d)
        out["markers"] = list(vm.names)
    if bvh is not None:
        _parent(bvh)
        write_skeleton_bvh(bvh, take.body, take.segments, take.time_s, take.q_VCS_BCS)
        out["written"]["bvh"] = str(bvh)
    if opensim_dir is not None:
        assert mapping is not None
        st = write_opensim_setup(opensim_dir, take.name, mapping, take.body, take.q_VCS_BCS, take.time_s,
                                 mass_kg=mass_kg, follow=follow, motion=motion)
        out["written"].update({"opensim_trc": str(st.trc), "marker_set": str(st.marker_set),
                               "scale_setup": str(st.scale_setup), "ik_setup": str(st.ik_setup)})
        out["opensim_markers"] = [n for n in st.markers.names if n in st.placed.locations]
    return out


def _parent(p: str | Path) -> None:
    Path(p).parent.mkdir(parents=True, exist_ok=True)
