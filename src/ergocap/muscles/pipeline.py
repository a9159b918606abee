"""The muscle stage from files or a kinematics result: what the CLI and ``assess --muscles`` call.

- :func:`load_model`: ``"myoarm"`` or a path to an ``.osim``;
- :func:`hand_loads`: an F/T recording (``ergocap.loads.wrench`` formats) on the
  motion's clock, as per-frame :class:`~.model.ExternalLoad` in the hand BCS;
- :func:`muscle_activity`: the static optimisation of a motion file or arrays;
- :func:`force_multiplier_from_muscles`: one call from a kinematics result to the
  OCRA force multiplier of each limb (what ``assess --muscles`` wires in).
"""

from __future__ import annotations

from pathlib import Path
import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, UsageError
from .activity import MuscleActivity, solve_motion
from .force_multiplier import MuscleForce, force_from_activity
from .model import ExternalLoad, MuscleModel
from .motion import CoordinateMotion
from .solver import StaticOptimizationConfig

__all__ = ["load_model", "hand_loads", "muscle_activity", "force_multiplier_from_muscles", "DEFAULT_SENSOR_POINT_M"]

Array = NDArray[np.float64]

#: Sensor origin in the hand BCS when no pose file is given: 6 cm distal of the wrist
#: along the hand (mid-palm), sensor axes = hand axes.
DEFAULT_SENSOR_POINT_M = np.array([0.0, 0.0, -0.06])


def load_model(model: str | Path) -> MuscleModel:
    """``"myoarm"`` (the embedded MyoArm) or the path of an OpenSim ``.osim``."""
    if str(model).lower() == "myoarm":
        from .myoarm import MyoArm

        return MyoArm()
    p = Path(model)
    if p.suffix.lower() != ".osim":
        raise UsageError(f"--model {model}: expected 'myoarm' or the path of an OpenSim .osim file")
    from .opensim_model import OpenSimModel

    return OpenSimModel(p)


def hand_loads(time_s: Array, wrench_path: str | Path, ft_pose_path: str | Path | None = None,
               side: str = "right") -> tuple[list[ExternalLoad | None], list[str]]:
    """Per-frame hand loads from an F/T CSV and its pose file.

    Parameters
    ----------
    time_s : numpy.ndarray, shape (N,)
        The motion's clock (the wrench is linearly resampled onto it; gaps give None).
    wrench_path : str or Path
        FT.csv (:func:`ergocap.loads.read_wrench_csv`).
    ft_pose_path : str or Path, optional
        POSE.toml (:func:`ergocap.loads.read_ft_pose`). Default: sensor axes = hand axes,
        origin :data:`DEFAULT_SENSOR_POINT_M`, all the load on ``side``.
    side : str

    Returns
    -------
    loads : list of ExternalLoad or None
    notes : list of str
    """
    from ..loads.wrench import HandMount, read_ft_pose, read_wrench_csv, resample_wrench
    from ..rotations import as_matrix

    ws = read_wrench_csv(wrench_path)
    rs = resample_wrench(ws, np.asarray(time_s, float))
    notes = [rs.note]
    if ft_pose_path is not None:
        pose = read_ft_pose(ft_pose_path)
        mount, sign = pose.mount(side), pose.sign
        if mount is None:
            raise InputError(f"{ft_pose_path}: no [hands.{side}] table; the muscle model is the {side} arm")
        if mount.share < 1.0:
            notes.append(f"{side} hand carries {100 * mount.share:.0f} % of the sensor's load ({ft_pose_path})")
    else:
        mount, sign = HandMount(side, DEFAULT_SENSOR_POINT_M, np.array([1.0, 0, 0, 0]), 1.0), 1.0
        notes.append(f"no sensor pose given: sensor axes = {side} hand BCS, origin {DEFAULT_SENSOR_POINT_M.tolist()} m "
                     "from the wrist (mid-palm), whole load on that hand")
    R = as_matrix(mount.q_BCS_S)
    k = sign * mount.share
    loads: list[ExternalLoad | None] = []
    for w in rs.wrench:
        if not np.isfinite(w).all():
            loads.append(None)
            continue
        loads.append(ExternalLoad(k * (R @ w[:3]), k * (R @ w[3:]), mount.position_m.copy(), side, "hand"))
    return loads, notes


def muscle_activity(model: MuscleModel, motion: CoordinateMotion, wrench_path: str | Path | None = None,
                    ft_pose_path: str | Path | None = None, config: StaticOptimizationConfig | None = None,
                    cutoff_hz: float | None = 6.0, gravity: Array | None = None) -> MuscleActivity:
    """Static optimisation of a motion, with an optional F/T recording at the hand.

    Frames without a wrench sample (outside the recording, gaps) are left empty.
    """
    loads, notes = (None, [])
    if wrench_path is not None:
        loads, notes = hand_loads(motion.time_s, wrench_path, ft_pose_path)
        missing = [i for i, ld in enumerate(loads) if ld is None]
        if missing:
            nan_load = ExternalLoad(np.full(3, np.nan), np.full(3, np.nan), np.zeros(3))
            loads = [nan_load if ld is None else ld for ld in loads]
    elif ft_pose_path is not None:
        raise UsageError("--ft-pose without --wrench: give the F/T recording too")
    mc = model.coordinates(motion)
    act = solve_motion(model, mc, config, cutoff_hz, loads, gravity)
    act.notes[1:1] = notes
    mapping = mc.source.get("mapping")
    if mapping:
        if mapping["missing_angles_at_zero"]:
            act.notes.append(f"angles not in the motion, held at 0: {', '.join(mapping['missing_angles_at_zero'])}")
        fe = {k: v for k, v in mapping["fit_error_deg"].items() if v is not None}
        act.notes.append("ergocap angles → model coordinates, largest rotation left unmatched: "
                         + ", ".join(f"{k} {v:.2f}°" for k, v in fe.items()))
    return act


def _gravity_from_chest(kinematics) -> Array | None:
    """Gravity in MyoArm's world (its fixed torso = the chest BCS) from the chest orientation."""
    from ..rotations import conjugate, rotate
    from .myoarm import R_WORLD_BCS

    if "chest" not in list(kinematics.segments):
        return None
    q = kinematics.q_VCS_BCS[:, list(kinematics.segments).index("chest")]
    g_chest = rotate(conjugate(q), np.broadcast_to([0.0, 0.0, -9.81], q.shape[:-1] + (3,)))
    return g_chest @ R_WORLD_BCS.T


def force_multiplier_from_muscles(kinematics, wrench_path: str | Path | None = None,
                                  ft_pose_path: str | Path | None = None, model: str | Path = "myoarm",
                                  tables=None, interpolation: str = "linear",
                                  config: StaticOptimizationConfig | None = None, task=None) -> dict[str, MuscleForce]:
    """The OCRA force multiplier of each limb from muscle activity: one call from a kinematics result.

    Parameters
    ----------
    kinematics : KinematicsResult
        Joint angles (``angle_names``, ``angles_rad``, ``time_s``) and segment
        orientations (the chest's tilts gravity in the model).
    wrench_path, ft_pose_path : optional
        Hand F/T recording and its pose (as ``ergocap loads``).
    model : str or Path
        ``"myoarm"`` (right arm).
    tables : OcraTables, optional
        The task's OCRA tables.
    interpolation : {"linear", "column"}
    config : StaticOptimizationConfig, optional
    task : TaskFile, optional
        Takes the OCRA tables and Table 12 interpolation from the task file.

    Returns
    -------
    dict
        ``{"right": MuscleForce}``.
    """
    if task is not None:
        from ..ergonomics.ocra_tables import get_tables

        tables, interpolation = get_tables(task.table_version), task.force_interpolation
    names = tuple(kinematics.angle_names)
    motion = CoordinateMotion(np.asarray(kinematics.time_s, float), names, np.asarray(kinematics.angles_rad, float),
                              "ergocap", {"path": "kinematics", **{k: v for k, v in dict(kinematics.source).items()
                                                                   if isinstance(v, (str, int, float))}})
    m = load_model(model)
    act = muscle_activity(m, motion, wrench_path, ft_pose_path, config, gravity=_gravity_from_chest(kinematics))
    if not np.isfinite(act.activation).any():
        raise InputError("muscle activity: no frame could be solved (angles or wrench missing everywhere)")
    return {"right": force_from_activity(act, "right", tables, interpolation)}

