"""What the static optimisation needs from a musculoskeletal model, whatever its engine.

A backend (:mod:`.myoarm` on MuJoCo, :mod:`.opensim_model` on OpenSim) turns one frame
of its coordinates (q, q̇, q̈ of its *independent* coordinates: coupled ones follow from
their constraints) and an optional external load into a :class:`~.solver.MomentProblem`:
the muscles' generalised force per unit activation ``A``, the moments they must supply
``b`` and the activation bounds. Everything model-specific (coupled shoulder joints,
muscle physiology, engine calls) stays behind this interface.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .motion import CoordinateMotion
from .solver import MomentProblem

__all__ = ["MuscleModel", "ExternalLoad"]

Array = NDArray[np.float64]


@dataclass
class ExternalLoad:
    """The load on one hand at one frame, in ergocap's hand BCS (``docs/conventions.md``) or the VCS.

    The common language between the F/T input (:mod:`ergocap.loads.wrench`) and every
    backend: each backend places the hand BCS on its own hand (origin at the wrist).

    Attributes
    ----------
    force_N : numpy.ndarray, shape (3,)
        Force applied *to* the hand, hand BCS.
    moment_Nm : numpy.ndarray, shape (3,)
        Moment applied to the hand about ``point_m``, hand BCS.
    point_m : numpy.ndarray, shape (3,)
        Application point in the hand BCS, from the wrist.
    side : str
    frame : {"hand", "vcs"}
        Frame of ``force_N`` and ``moment_Nm``: the hand BCS (an F/T sensor on the
        hand) or the subject's VCS (x anterior, y left, z up: a weight hanging from the
        hand is ``(0, 0, -m g)``). ``point_m`` is always in the hand BCS.
    """

    force_N: Array
    moment_Nm: Array
    point_m: Array
    side: str = "right"
    frame: str = "hand"


class MuscleModel(ABC):
    """A musculoskeletal model the static optimisation can run on.

    Attributes
    ----------
    name : str
    muscle_names : tuple of str
    coordinate_names : tuple of str
        Independent coordinates whose moments are balanced (the rows of ``A``).
    joint_of_coordinate : dict of str to str
        Joint each coordinate belongs to (``shoulder``, ``elbow``, ``wrist`` or the
        model's own joint names): the groups of %MVC per joint.
    max_isometric_force_N : numpy.ndarray, shape (n,)
    """

    name: str
    muscle_names: tuple[str, ...]
    coordinate_names: tuple[str, ...]
    joint_of_coordinate: dict[str, str]
    max_isometric_force_N: Array

    @abstractmethod
    def coordinates(self, motion: CoordinateMotion) -> CoordinateMotion:
        """The model's independent coordinates for a motion (mapping ergocap angles if needed)."""

    @abstractmethod
    def problem(self, q: Array, qd: Array, qdd: Array, load: ExternalLoad | None = None,
                gravity: Array | None = None) -> MomentProblem:
        """The moment balance of one frame.

        Parameters
        ----------
        q, qd, qdd : numpy.ndarray, shape (m,)
            Independent coordinates, their speeds and accelerations.
        load : ExternalLoad, optional
        gravity : numpy.ndarray, shape (3,), optional
            Gravity in the model's world frame (default: the model's own).
        """

    @abstractmethod
    def muscle_moments(self, q: Array, qd: Array, activation: Array) -> Array:
        """Generalised force of the muscles (active and passive) at these activations.

        Computed by the engine itself (not from the ``A`` of :meth:`problem`), so that a
        solution can be checked independently: ``muscle_moments + reserves`` must equal
        the inverse-dynamics moments.
        """

    @abstractmethod
    def inverse_dynamics(self, q: Array, qd: Array, qdd: Array, load: ExternalLoad | None = None,
                         gravity: Array | None = None) -> Array:
        """Moments about the independent coordinates that produce this motion under this load."""

    @abstractmethod
    def set_muscle_scales(self, max_force: Array, fibre_length: Array) -> None:
        """Scale each muscle's maximal isometric force and optimal fibre length (1 = nominal)."""

    def muscle_joints(self, q: Array | None = None, threshold_m: float = 1e-3) -> dict[str, tuple[str, ...]]:
        """Joints each muscle crosses: a moment arm above ``threshold_m`` about one of their coordinates.

        Parameters
        ----------
        q : numpy.ndarray, shape (m,), optional
            Posture at which the moment arms are taken (default: all zeros).
        """
        q = np.zeros(len(self.coordinate_names)) if q is None else np.asarray(q, float)
        arms = self.moment_arms(q)
        out: dict[str, tuple[str, ...]] = {}
        for i, mu in enumerate(self.muscle_names):
            js = [self.joint_of_coordinate[c] for j, c in enumerate(self.coordinate_names) if abs(arms[j, i]) > threshold_m]
            out[mu] = tuple(dict.fromkeys(js))
        return out

    @abstractmethod
    def moment_arms(self, q: Array) -> Array:
        """Moment arms (m, or dimensionless for translations), shape (m, n), at posture q."""
