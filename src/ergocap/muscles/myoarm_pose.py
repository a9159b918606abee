"""ergocap's right-arm joint angles → MyoArm's coordinates.

ergocap's angles (``docs/conventions.md``) are decompositions of joint rotations between
segment frames that are parallel in the neutral pose (standing, arms hanging, palms to
the thighs, thumbs forward). MyoArm's zero pose is that same neutral pose (checked in
``tests/muscles/test_myoarm.py``: hand hanging, thumb forward, palm medial), so each
ergocap joint rotation is also MyoArm's rotation of the child body relative to the
parent body from zero. The mapping rebuilds that rotation from the ergocap angles and
sets MyoArm's coordinates from it:

=========================  ============================================  =========================
ergocap joint (angles)     MyoArm chain (coordinates, axis at zero)       how
=========================  ============================================  =========================
shoulder: flexion,         elv_angle_r (vertical), shoulder_elv_r         rotation matched exactly:
abduction, rotation        (posterior horizontal), shoulder1_r2_r =       3 coordinates fitted to the
(chest → upper arm)        −elv_angle_r, shoulder_rot_r (humerus axis)    3-DOF humerothoracic rotation
elbow: flexion,            elbow_flexion_r (lateral, 3° oblique: the      angle to angle:
pronation                  carrying angle), pro_sup_r (forearm axis)      flexion → elbow_flexion_r,
                                                                          pronation → pro_sup_r
wrist: flexion,            deviation_r (lateral), then flexion_r          angle to angle:
deviation                  (anterior)                                     flexion → flexion_r,
                                                                          deviation (ulnar +) →
                                                                          −deviation_r (radial +)
=========================  ============================================  =========================

The shoulder fit is a Gauss-Newton iteration on the rotation error
``log(R(q)ᵀ R_target)`` with the analytic Jacobian (the joint axes carried into the
child frame), vectorised over frames, from the closed-form Y-X-Y decomposition. Its
plane of elevation is undefined with the arm hanging (gimbal lock of the Y-X-Y
sequence): below 5° of elevation it is carried over from the neighbouring frames,
which leaves the humerus orientation exact and the coordinates continuous. Elbow and
wrist keep the anatomical angles: MyoArm's wrist turns deviation first and flexion
second, ergocap's the other way round, so no pair of its coordinates reproduces the
hand's rotation at combined flexion and deviation (the twist left over is of order
flexion × deviation); the signs come from the dot products of the axes. What each
joint leaves unmatched is reported (``fit_error_deg``). The clavicle and scapula follow
shoulder_elv through the model's equality constraints (:mod:`.myoarm`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..rotations import as_euler, as_matrix, as_rotvec, from_axis_angle, from_euler, from_matrix

__all__ = ["ArmChain", "JointChain", "fit_chain", "ergocap_joint_matrix", "ERGOCAP_DOFS", "MYOARM_COORDINATES",
           "rotation_error"]

Array = NDArray[np.float64]

#: The ergocap angles the mapping reads, per joint (right arm).
ERGOCAP_DOFS: dict[str, tuple[str, ...]] = {
    "shoulder": ("right_shoulder_flexion", "right_shoulder_abduction", "right_shoulder_rotation"),
    "elbow": ("right_elbow_flexion", "right_elbow_pronation"),
    "wrist": ("right_wrist_flexion", "right_wrist_deviation"),
}
#: MyoArm's independent coordinates, per joint, in the order of their chain.
MYOARM_COORDINATES: dict[str, tuple[str, ...]] = {
    "shoulder": ("elv_angle_r", "shoulder_elv_r", "shoulder_rot_r"),
    "elbow": ("elbow_flexion_r", "pro_sup_r"),
    "wrist": ("deviation_r", "flexion_r"),
}

# ISB axis names (X anterior, Y up, Z right) in the BCS (x anterior, y left, z up).
_ISB = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
_HAND = np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]])
_SEQ = {"shoulder": ("ZXY", _ISB, ((0, 1.0), (1, -1.0), (2, 1.0))),
        "elbow": ("ZXY", _ISB, ((0, 1.0), (2, 1.0))),
        "wrist": ("ZYX", _HAND, ((0, 1.0), (2, 1.0)))}


def ergocap_joint_matrix(joint: str, angles_rad: Array) -> Array:
    """Rotation matrix ``R_BCSp_BCSc`` of a right-arm joint from its ergocap angles.

    The inverse of :func:`ergocap.kinematics.joint_angles` with the angles ergocap does
    not report (elbow varus-valgus, wrist axial twist) at zero.

    Parameters
    ----------
    joint : {"shoulder", "elbow", "wrist"}
    angles_rad : numpy.ndarray, shape (N, k)
        The angles of :data:`ERGOCAP_DOFS` ``[joint]``, in that order.

    Returns
    -------
    numpy.ndarray, shape (N, 3, 3)
    """
    seq, axes, dofs = _SEQ[joint]
    a = np.asarray(angles_rad, float)
    eul = np.zeros(a.shape[:-1] + (3,))
    for col, (i, sign) in enumerate(dofs):
        eul[..., i] = sign * a[..., col]
    Rj = as_matrix(from_euler(seq, eul))  # in the joint's axis names
    # R_BCS = Aᵀ R_joint A (vector_map: v_joint = A v_BCS).
    return np.einsum("ji,njk,kl->nil", axes, Rj, axes)


@dataclass(frozen=True)
class JointChain:
    """A chain of revolute joints from a parent to a child frame that coincide at zero.

    Attributes
    ----------
    axes : numpy.ndarray, shape (J, 3)
        Unit axes at zero, in the common (parent) frame; each joint rotates the frames after it.
    coupling : numpy.ndarray, shape (J, k)
        Joint angle = ``coupling @ coordinates`` (e.g. MyoArm's shoulder1_r2 = −elv_angle).
    """

    axes: Array
    coupling: Array

    def matrix(self, x: Array) -> Array:
        """``R(x)``, shape (N, 3, 3), for coordinates ``x`` (N, k)."""
        th = np.asarray(x, float) @ self.coupling.T  # (N, J)
        R = np.broadcast_to(np.eye(3), th.shape[:1] + (3, 3)).copy()
        for j in range(self.axes.shape[0]):
            R = R @ _rot(self.axes[j], th[:, j])
        return R

    def jacobian(self, x: Array) -> tuple[Array, Array]:
        """``R(x)`` and the joint axes in the child frame, as columns per coordinate: (N, 3, k).

        A change ``dx`` rotates the child by ``exp([B dx])`` in its own frame.
        """
        th = np.asarray(x, float) @ self.coupling.T
        n, J = th.shape
        # Suffix products: axis j in the child frame is (R_{j+1} … R_J)ᵀ a_j.
        Rs = [_rot(self.axes[j], th[:, j]) for j in range(J)]
        suffix = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        cols = [None] * J
        for j in range(J - 1, -1, -1):
            cols[j] = np.einsum("nji,j->ni", suffix, self.axes[j])
            suffix = Rs[j] @ suffix
        B = np.stack(cols, axis=-1) @ self.coupling  # (N, 3, k)
        return suffix, B


def _rot(axis: Array, angle: Array) -> Array:
    """Rotation matrices (N, 3, 3) about one unit axis (ergocap.rotations)."""
    return as_matrix(from_axis_angle(np.broadcast_to(np.asarray(axis, float), np.shape(angle) + (3,)), angle))


def _log(R: Array) -> Array:
    """Rotation vectors (N, 3) of rotation matrices."""
    return as_rotvec(from_matrix(R))


def rotation_error(chain: JointChain, x: Array, target: Array) -> Array:
    """Angle (rad) of ``R(x)ᵀ R_target`` per frame (NaN where either is missing)."""
    out = np.full(x.shape[0], np.nan)
    ok = np.isfinite(target).all(axis=(1, 2)) & np.isfinite(x).all(axis=1)
    if ok.any():
        out[ok] = np.linalg.norm(_log(np.einsum("nji,njk->nik", chain.matrix(x[ok]), target[ok])), axis=1)
    return out


def fit_chain(chain: JointChain, target: Array, x0: Array, iterations: int = 8,
              damping: float = 1e-9) -> tuple[Array, Array]:
    """Coordinates whose chain rotation best matches each target rotation.

    Parameters
    ----------
    chain : JointChain
    target : numpy.ndarray, shape (N, 3, 3)
    x0 : numpy.ndarray, shape (N, k)
        Starting guess.
    iterations : int
    damping : float
        Levenberg-Marquardt term: keeps coordinates that the rotation does not
        determine (gimbal lock) at their starting value.

    Returns
    -------
    x : numpy.ndarray, shape (N, k)
    error_rad : numpy.ndarray, shape (N,)
        Angle of the remaining rotation ``R(x)ᵀ R_target``.
    """
    x = np.array(x0, float)
    k = x.shape[1]
    ok = np.isfinite(target).all(axis=(1, 2)) & np.isfinite(x).all(axis=1)
    err = np.full(x.shape[0], np.nan)
    if not ok.any():
        return x, err
    xs, T = x[ok], target[ok]
    for _ in range(iterations):
        R, B = chain.jacobian(xs)
        e = _log(np.einsum("nji,njk->nik", R, T))  # child-frame rotation still to make
        H = np.einsum("nik,nil->nkl", B, B) + damping * np.eye(k)
        g = np.einsum("nik,ni->nk", B, e)
        xs = xs + np.linalg.solve(H, g[..., None])[..., 0]
    x[ok] = xs
    return x, rotation_error(chain, x, target)


@dataclass(frozen=True)
class ArmChain:
    """MyoArm's three right-arm chains (axes at its zero pose, in ergocap's neutral BCS axes).

    Attributes
    ----------
    chains : dict of str to JointChain
        ``shoulder``, ``elbow``, ``wrist``.
    """

    chains: dict[str, JointChain]

    def coordinates(self, angles: dict[str, Array]) -> tuple[dict[str, Array], dict[str, Array]]:
        """MyoArm coordinates from ergocap angles.

        Parameters
        ----------
        angles : dict of str to numpy.ndarray, shape (N,)
            ergocap angle stems of :data:`ERGOCAP_DOFS` (radians); a missing one is 0.

        Returns
        -------
        coordinates : dict of str to numpy.ndarray
            :data:`MYOARM_COORDINATES` names → radians.
        error_rad : dict of str to numpy.ndarray
            Per joint, the rotation the fitted chain leaves unmatched.
        """
        n = len(next(iter(angles.values())))
        out: dict[str, Array] = {}
        errs: dict[str, Array] = {}
        for joint, names in ERGOCAP_DOFS.items():
            a = np.stack([np.asarray(angles.get(k, np.zeros(n)), float) for k in names], axis=1)
            T = ergocap_joint_matrix(joint, a)
            ch = self.chains[joint]
            if joint == "shoulder":
                x, e = fit_chain(ch, T, _shoulder_guess(T))
            else:
                # Angle to angle: a 2-DOF chain in another order cannot match the rotation; the
                # anatomical angles carry over, and what is left unmatched is reported.
                x = self._signed_guess(joint, a)
                e = rotation_error(ch, x, T)
            for k, c in enumerate(MYOARM_COORDINATES[joint]):
                out[c] = x[:, k]
            errs[joint] = e
        return out, errs

    def _signed_guess(self, joint: str, a: Array) -> Array:
        # The ergocap angle about the axis closest to each MyoArm axis, with the sign of their dot product.
        seq, axes, dofs = _SEQ[joint]
        ch = self.chains[joint]
        guess = np.zeros((a.shape[0], ch.coupling.shape[1]))
        for k in range(ch.coupling.shape[1]):
            ax = ch.axes[int(np.argmax(np.abs(ch.coupling[:, k])))]
            # dofs index the sequence's letters; the axis of letter L is row "XYZ".index(L) of the joint axes.
            dots = [float(ax @ axes["XYZ".index(seq[i])]) * sign for i, sign in dofs]
            col = int(np.argmax(np.abs(dots)))
            guess[:, k] = np.sign(dots[col]) * a[:, col]
        return guess


def _shoulder_guess(T: Array) -> Array:
    """Y-X-Y guess ``R = Ry(φ) Rx(−θ) Ry(ψ − φ)`` (ISB axes) for (elv_angle, shoulder_elv, shoulder_rot)."""
    R_isb = np.einsum("ij,njk,lk->nil", _ISB, T, _ISB)
    eul = as_euler(from_matrix(R_isb), "YXY")  # Ry(α) Rx(β) Ry(γ), β in [0, π]
    # Ry(α) Rx(β) Ry(γ) = Ry(α + π) Rx(−β) Ry(γ + π): elevation θ = β >= 0.
    phi = eul[:, 0] + np.pi
    theta = eul[:, 1]
    chi = eul[:, 2] + np.pi
    # Gimbal lock with the arm hanging: carry the plane of elevation over from defined frames.
    ok = np.isfinite(theta)
    good = ok & (np.abs(np.sin(theta)) > np.sin(np.radians(5.0)))
    phi_u = np.unwrap(np.where(good, phi, np.nan)[good]) if good.any() else np.array([])
    idx = np.arange(theta.size)
    phi_f = np.full(theta.size, np.pi / 2)  # no defined frame at all: the sagittal plane
    if good.any():
        phi_f = np.interp(idx, idx[good], phi_u)
    # Keep the humerus orientation: χ absorbs the change of φ (R depends on φ and χ + φ... below).
    total = phi + chi  # rotation about the vertical at θ = 0 is φ + χ; exact for any θ when φ is exact
    chi_f = np.where(good, chi, total - phi_f)
    psi = chi_f + phi_f
    wrap = lambda v: (v + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    return np.stack([wrap(phi_f), theta, wrap(psi)], axis=1)
