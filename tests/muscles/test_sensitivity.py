"""LSI/OSI of the thesis's sensitivity study (3.3.4) on a model with a closed-form optimum, and on MyoArm."""

import numpy as np
import pytest

from ergocap.muscles.model import MuscleModel
from ergocap.muscles.motion import CoordinateMotion
from ergocap.muscles.sensitivity import THESIS_STEPS, sensitivity
from ergocap.muscles.solver import MomentProblem


class TwoMuscles(MuscleModel):
    """One coordinate, two flexors: a_i = c_i τ / (c_1² + c_2²), c_i = r_i F_i (Lagrange, no bound active)."""

    name = "two muscles"
    muscle_names = ("m1", "m2")
    coordinate_names = ("q",)
    joint_of_coordinate = {"q": "elbow"}

    def __init__(self):
        self.r = np.array([0.04, 0.02])
        self.f0 = np.array([500.0, 800.0])
        self.k = np.ones(2)
        self.max_isometric_force_N = self.f0.copy()

    def coordinates(self, motion):
        return motion

    def _c(self):
        return self.r * self.f0 * self.k

    def inverse_dynamics(self, q, qd, qdd, load=None, gravity=None):
        return np.array([10.0 * np.cos(q[0])])

    def problem(self, q, qd, qdd, load=None, gravity=None):
        return MomentProblem(self._c()[None, :], self.inverse_dynamics(q, qd, qdd), np.zeros(2), np.ones(2))

    def muscle_moments(self, q, qd, a):
        return np.array([self._c() @ a])

    def moment_arms(self, q):
        return self.r[None, :]

    def set_muscle_scales(self, max_force, fibre_length):
        self.k = np.asarray(max_force, float)


def test_closed_form_lsi_and_osi():
    model = TwoMuscles()
    t = np.linspace(0, 1, 50)
    motion = CoordinateMotion(t, ("q",), (0.5 * t)[:, None], "toy")
    res = sensitivity(model, motion, ["m1"], cutoff_hz=None)
    c1, c2 = model.r * model.f0
    lsi, osi = [], []
    for d in THESIS_STEPS:
        k = 1 + d
        den0, den = c1**2 + c2**2, (k * c1) ** 2 + c2**2
        lsi.append(abs(k * den0 / den - 1))   # a1 scales by k·den0/den at every frame
        osi.append(abs(den0 / den - 1))       # a2 by den0/den
    assert res.lsi_pct["max_force"]["m1"] == pytest.approx(100 * np.mean(lsi), rel=1e-5)  # reserves: ~ρ²λ
    assert res.osi_pct["max_force"]["m1"] == pytest.approx(100 * np.mean(osi), rel=1e-5)
    assert res.lsi_pct["fibre_length"]["m1"] == pytest.approx(0.0, abs=1e-9)  # this model has no force-length
    assert res.runs == 16 and res.moment_change_Nm < 1e-6
    np.testing.assert_array_equal(model.k, 1.0)  # nominal restored


def test_myoarm_scales_and_restores():
    pytest.importorskip("mujoco")
    from ergocap.muscles.myoarm import MyoArm

    arm = MyoArm()
    t = np.arange(20) / 20.0
    q = np.tile(np.radians([0, 60, 0, 90, 0, 0, 0]), (20, 1))
    motion = CoordinateMotion(t, arm.coordinate_names, q, "myoarm")
    z = np.zeros(7)
    from ergocap.muscles import solve_frame

    a0 = solve_frame(arm.problem(q[0], z, z)).activation
    res = sensitivity(arm, motion, ["SUPSP"], steps=(-0.1, 0.1), cutoff_hz=None)
    assert res.lsi_pct["max_force"]["SUPSP"] > 1.0
    assert 0 <= res.lsi_pct["fibre_length"]["SUPSP"] < res.lsi_pct["max_force"]["SUPSP"]  # near L = 1 here
    assert np.isfinite(res.osi_pct["max_force"]["SUPSP"])
    np.testing.assert_allclose(solve_frame(arm.problem(q[0], z, z)).activation, a0, atol=1e-12)
    # Σa² recruits a stronger muscle more (a_i = c_iᵀλ grows with its capacity c_i): its force rises with F0
    arm.set_muscle_scales(np.where(np.array(arm.muscle_names) == "SUPSP", 1.1, 1.0), np.ones(63))
    a1 = solve_frame(arm.problem(q[0], z, z)).activation
    i = arm.muscle_names.index("SUPSP")
    assert a1[i] * 1.1 > a0[i] and a1[i] > a0[i]
    assert arm.max_isometric_force_N[i] == pytest.approx(1.1 * MyoArm().max_isometric_force_N[i])


def test_myoarm_fibre_length_scale_keeps_the_optimum():
    """k × L0 at the same optimal actuator length: the normalised length's distance from 1 scales by 1/k."""
    pytest.importorskip("mujoco")
    import mujoco

    from ergocap.muscles.myoarm import MyoArm

    arm = MyoArm()
    q, z = np.radians([0, 10, 0, 20, 0, 0, 0]), np.zeros(7)

    def L(k):
        arm.set_muscle_scales(np.ones(63), np.full(63, k))
        arm._set(q, z, z)
        mujoco.mj_fwdPosition(arm._m, arm._d)
        m, ln = arm._m, arm._d.actuator_length
        lr, prm = m.actuator_lengthrange, m.actuator_gainprm
        return prm[:, 0] + (ln - lr[:, 0]) * (prm[:, 1] - prm[:, 0]) / (lr[:, 1] - lr[:, 0])

    L1, L11 = L(1.0), L(1.1)
    np.testing.assert_allclose(L11 - 1, (L1 - 1) / 1.1, atol=1e-12)
    assert np.max(np.abs(L1 - 1)) > 0.2
