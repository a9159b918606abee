"""Any OpenSim model (``.osim``) as a :class:`~.model.MuscleModel`, through the ``opensim`` package.

Per frame, as OpenSim's own StaticOptimization (``use_muscle_physiology = true``) does:
the coordinates and speeds are set, muscle states equilibrated, and each muscle's
capacity at full activation is ``calcInextensibleTendonActiveFiberForce(s, 1)``
(maximal isometric force × active force-length × force-velocity × cos pennation);
``A = moment arm × capacity``. The moments ``b`` come from OpenSim's
``InverseDynamicsSolver`` with the muscles not applying force, so the forces the model
holds besides its muscles (ligaments, limit forces) are accounted for as in OpenSim.
Passive fibre forces are left out, as OpenSim's StaticOptimization leaves them out (it
overrides each muscle's force by activation × capacity). Activation bounds are each
muscle's ``min_control``/``max_control``.

Limits: models whose coordinates are coupled by constraints, and external loads, are
not supported by this backend (use MyoArm for hand loads).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, UsageError
from .model import ExternalLoad, MuscleModel
from .motion import CoordinateMotion
from .solver import MomentProblem

__all__ = ["OpenSimModel"]

Array = NDArray[np.float64]


def _import_opensim():
    try:
        import opensim
    except ImportError:
        raise UsageError("an .osim model needs the optional 'opensim' package: pip install 'ergocap[opensim]'") from None
    opensim.Logger.setLevelString("error")
    return opensim


class OpenSimModel(MuscleModel):
    """An OpenSim model.

    Parameters
    ----------
    path : str or Path
        The ``.osim`` file.

    Raises
    ------
    InputError
        Unreadable model, no muscle, or coupled coordinates.
    """

    def __init__(self, path: str | Path) -> None:
        osim = _import_opensim()
        self._osim = osim
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{path}: no such OpenSim model file")
        try:
            self._model = osim.Model(str(self.path))
        except Exception as e:  # OpenSim raises its own RuntimeError with the parser's text
            raise InputError(f"{path}: OpenSim cannot read the model: {str(e).splitlines()[0][:200]}") from None
        self.name = self._model.getName() or self.path.stem
        self._init_state()
        cs = self._model.getCoordinateSet()
        coords = [cs.get(i) for i in range(cs.getSize())]
        constrained = [c.getName() for c in coords if c.isConstrained(self._s)]
        if constrained:
            raise InputError(f"{path}: coordinates {constrained} are coupled by constraints; the OpenSim backend "
                             "supports models whose free coordinates are all independent")
        self._coords = [c for c in coords if not c.getLocked(self._s)]
        self.coordinate_names = tuple(c.getName() for c in self._coords)
        self._rotational = np.array([c.getMotionType() == osim.Coordinate.Rotational for c in self._coords])
        self.joint_of_coordinate = {c.getName(): c.getJoint().getName() for c in self._coords}
        ms = self._model.getMuscles()
        self._muscles = [ms.get(i) for i in range(ms.getSize())]
        if not self._muscles:
            raise InputError(f"{path}: the model has no muscle")
        self.muscle_names = tuple(m.getName() for m in self._muscles)
        self._f0 = np.array([m.getMaxIsometricForce() for m in self._muscles])
        self._l0 = np.array([m.getOptimalFiberLength() for m in self._muscles])
        self.max_isometric_force_N = self._f0.copy()
        self.lower = np.array([m.getMinControl() for m in self._muscles])
        self.upper = np.array([m.getMaxControl() for m in self._muscles])
        # Coordinates of the state vector (speeds/udot order) of each independent coordinate.
        self._uidx = [self._mobility_index(c) for c in self._coords]

    # ------------------------------------------------------------------ state
    def _init_state(self) -> None:
        self._s = self._model.initSystem()
        # Two states: muscles off (inverse dynamics of everything else) and on (the check).
        self._s_on = self._osim.State(self._s)
        ms = self._model.getMuscles()
        for i in range(ms.getSize()):
            ms.get(i).setAppliesForce(self._s, False)
        self._id = self._osim.InverseDynamicsSolver(self._model)

    def _mobility_index(self, coord) -> int:
        # Position of the coordinate's speed in the state's u vector.
        s = self._s
        coord.setSpeedValue(s, 12345.678)
        idx = [i for i in range(s.getNU()) if s.getU().get(i) == 12345.678]
        coord.setSpeedValue(s, 0.0)
        if len(idx) != 1:
            raise InputError(f"{self.path}: cannot locate the speed of coordinate {coord.getName()!r}")
        return idx[0]

    def _set(self, s, q: Array, qd: Array) -> None:
        for c, v, u in zip(self._coords, q, qd):
            c.setValue(s, float(v), False)
            c.setSpeedValue(s, float(u))
        self._model.realizePosition(s)
        self._model.equilibrateMuscles(s)
        self._model.realizeVelocity(s)

    # ------------------------------------------------------------------ interface
    def coordinates(self, motion: CoordinateMotion) -> CoordinateMotion:
        missing = [c for c in self.coordinate_names if c not in motion.names]
        if motion.kind != "opensim" or missing:
            raise InputError(f"{motion.source.get('path', 'motion')}: an OpenSim model needs a .mot/.sto with its "
                             f"coordinates {list(self.coordinate_names)}" + (f"; missing {missing}" if missing else ""))
        q = np.stack([motion.column(c) for c in self.coordinate_names], axis=1)
        if motion.source.get("in_degrees"):
            # read_motion converted every column to radians; translations are metres.
            q[:, ~self._rotational] = np.degrees(q[:, ~self._rotational])
        return CoordinateMotion(motion.time_s, self.coordinate_names, q, "opensim", dict(motion.source))

    def _udot(self, qdd: Array):
        n = self._s.getNU()
        v = self._osim.Vector(n, 0.0)
        for i, a in zip(self._uidx, qdd):
            v.set(i, float(a))
        return v

    def inverse_dynamics(self, q: Array, qd: Array, qdd: Array, load: ExternalLoad | None = None,
                         gravity: Array | None = None) -> Array:
        if load is not None or gravity is not None:
            raise UsageError("the OpenSim backend takes no external load or gravity override")
        self._set(self._s, q, qd)
        tau = self._id.solve(self._s, self._udot(qdd))
        return np.array([tau.get(i) for i in self._uidx])

    def _capacity(self) -> Array:
        return np.array([m.calcInextensibleTendonActiveFiberForce(self._s, 1.0) for m in self._muscles])

    def moment_arms(self, q: Array) -> Array:
        self._set(self._s, q, np.zeros_like(q))
        return np.array([[m.computeMomentArm(self._s, c) for m in self._muscles] for c in self._coords])

    def problem(self, q: Array, qd: Array, qdd: Array, load: ExternalLoad | None = None,
                gravity: Array | None = None) -> MomentProblem:
        b = self.inverse_dynamics(q, qd, qdd, load, gravity)  # leaves the state set at (q, qd)
        cap = self._capacity()
        R = np.array([[m.computeMomentArm(self._s, c) for m in self._muscles] for c in self._coords])
        return MomentProblem(R * cap[None, :], b, self.lower, self.upper)

    def muscle_moments(self, q: Array, qd: Array, activation: Array) -> Array:
        # Muscles forced to activation × capacity through OpenSim's own force application;
        # their generalised force is the difference of two inverse dynamics.
        self._set(self._s, q, qd)
        cap = self._capacity()
        s = self._s_on
        for c, v, u in zip(self._coords, q, qd):
            c.setValue(s, float(v), False)
            c.setSpeedValue(s, float(u))
        for m, a, f in zip(self._muscles, activation, cap):
            m.overrideActuation(s, True)
            m.setOverrideActuation(s, float(a * f))
        self._model.realizeVelocity(s)
        zero = self._udot(np.zeros(len(self._coords)))
        on = self._id.solve(s, zero)
        off = self._id.solve(self._s, zero)
        return np.array([off.get(i) - on.get(i) for i in self._uidx])

    def set_muscle_scales(self, max_force: Array, fibre_length: Array) -> None:
        for m, f0, l0, kf, kl in zip(self._muscles, self._f0, self._l0, max_force, fibre_length):
            m.setMaxIsometricForce(float(f0 * kf))
            m.setOptimalFiberLength(float(l0 * kl))
        self.max_isometric_force_N = self._f0 * np.asarray(max_force, float)
        self._init_state()
