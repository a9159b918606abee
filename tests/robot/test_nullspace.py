"""Eq. 3-4 against an independent implementation: pinocchio's TCP Jacobian and numpy's pinv,
coal capsules for the distance, finite differences for ∂w/∂q; and the projectors' defining
properties ((J⁺)ᵀ τ = 0; J M⁻¹ τ = 0 for the dynamically consistent one)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ergocap.robot import NullSpaceParams, null_space_command, sigmoid_gain
from ergocap.robot.nullspace import NullSpaceProjector, project_kinematic, project_pinv
from ergocap.robot.panda import panda_description_dir
from ergocap.robot.states import evaluate_states, parse_states

from .conftest import random_states
from .test_distance import _coal_distance


class Oracle:
    """Eq. 3-4 written from the thesis with other tools: nothing of ergocap.robot's kernels."""

    def __init__(self) -> None:
        full = pin.buildModelFromUrdf(str(panda_description_dir() / "urdf" / "panda.urdf"))
        lock = [full.getJointId("panda_finger_joint1"), full.getJointId("panda_finger_joint2")]
        self.m = pin.buildReducedModel(full, lock, pin.neutral(full))
        self.d = self.m.createData()
        self.tcp = self.m.getFrameId("panda_hand_tcp")

    def w(self, q, arm):
        pin.forwardKinematics(self.m, self.d, q)
        o = [self.d.oMi[j].translation.copy() for j in (2, 4, 6)]
        return min(_coal_distance(o[a], o[a + 1], arm[b], arm[b + 1], r=1e-9)[0] for a in range(2) for b in range(3))

    def grad(self, q, arm, h=1e-6):
        g = np.zeros(7)
        for i in range(7):
            e = np.zeros(7)
            e[i] = h
            g[i] = (self.w(q + e, arm) - self.w(q - e, arm)) / (2 * h)
        return g

    def jacobian(self, q):
        return pin.computeFrameJacobian(self.m, self.d, q, self.tcp, pin.LOCAL_WORLD_ALIGNED)

    def tau(self, q, arm, h=3.0, s=30.0, w_mid=0.6):
        w = self.w(q, arm)
        k = h / (1 + np.exp(s * (w - w_mid)))
        J = self.jacobian(q)
        return w, k, k * (np.eye(7) - J.T @ np.linalg.pinv(J).T) @ self.grad(q, arm)


@pytest.fixture(scope="module")
def oracle():
    return Oracle()


def _as_states(pairs, params=None):
    names = ("right_shoulder", "right_elbow", "right_wrist", "right_hand")
    return [{"q": q.tolist(), "human_rcs_m": dict(zip(names, arm.tolist())), **({"params": params} if params else {})}
            for q, arm in pairs]


def test_nullspace_agrees_with_an_independent_implementation(panda, oracle):
    pairs = random_states(panda, 150, seed=11)
    out = evaluate_states(parse_states(_as_states(pairs)), panda)
    worst_w = worst_tau = worst_grad = 0.0
    active = 0
    for (q, arm), r in zip(pairs, out):
        w, k, tau = oracle.tau(q, arm)
        worst_w = max(worst_w, abs(r["distance_m"] - w))
        worst_tau = max(worst_tau, np.abs(np.subtract(r["tau_nullspace_Nm"], tau)).max())
        worst_grad = max(worst_grad, np.abs(np.subtract(r["grad_w_q"], oracle.grad(q, arm))).max())
        assert r["gain"] == pytest.approx(k, abs=1e-9)
        active += np.abs(tau).max() > 1e-3
    assert worst_w < 1e-6, worst_w
    assert worst_tau < 1e-6, worst_tau
    assert worst_grad < 1e-6, worst_grad
    assert active > 30  # the comparison is not on torques that are all ~0


def test_params_change_the_gain_as_eq4(panda, oracle):
    (q, arm), = random_states(panda, 1, seed=2)
    r = evaluate_states(parse_states(_as_states([(q, arm)], {"h": 2.0, "s": 10.0, "w_mid": 0.3})), panda)[0]
    w, k, tau = oracle.tau(q, arm, h=2.0, s=10.0, w_mid=0.3)
    assert r["gain"] == pytest.approx(2.0 / (1 + np.exp(10.0 * (w - 0.3))), rel=1e-12)
    np.testing.assert_allclose(r["tau_nullspace_Nm"], tau, atol=1e-6)


def test_no_wrench_at_the_end_effector(panda, oracle):
    for q, arm in random_states(panda, 100, seed=12):
        cmd = null_space_command(panda, q, arm, NullSpaceParams())
        J = oracle.jacobian(q)
        wrench = np.linalg.pinv(J).T @ cmd.tau_nullspace_Nm
        assert np.abs(wrench).max() < 1e-10 * max(1.0, np.abs(cmd.tau_nullspace_Nm).max())


def test_dynamically_consistent_projector_moves_no_end_effector(panda, oracle):
    params = NullSpaceParams(projector="dynamic")
    for q, arm in random_states(panda, 40, seed=13):
        cmd = null_space_command(panda, q, arm, params)
        J = oracle.jacobian(q)
        M = pin.crba(oracle.m, oracle.d, q)
        M = np.triu(M) + np.triu(M, 1).T
        Mi = np.linalg.inv(M)
        # The EE acceleration due to τ from rest (no velocity terms): J M⁻¹ τ.
        assert np.abs(J @ Mi @ cmd.tau_nullspace_Nm).max() < 1e-9
        Jbar = Mi @ J.T @ np.linalg.inv(J @ Mi @ J.T)
        ref = (np.eye(7) - J.T @ Jbar.T) @ (cmd.gain * cmd.grad_w_q)
        np.testing.assert_allclose(cmd.tau_nullspace_Nm, ref, atol=1e-9)


def test_fast_projectors_equal_pinv_also_near_singularities(panda):
    rng = np.random.default_rng(7)
    proj = NullSpaceProjector()
    qs = [q for q, _ in random_states(panda, 200, seed=14)]
    # Towards the stretched-up configuration q = 0 (joints 1, 3, 5, 7 aligned: rank 4) and at it.
    d = rng.normal(size=7)
    for eps in (1e-1, 1e-2, 1e-4, 1e-7, 0.0):
        qs.append(eps * d)
    fallbacks = 0
    for q in qs:
        panda.update(q)
        J = panda.J_world
        G = rng.normal(size=(7, 2))
        ref = project_pinv(J, G)
        fast, fb = proj.project(J, G)
        chol, _ = project_kinematic(J, G)
        fallbacks += fb
        np.testing.assert_allclose(fast, ref, atol=1e-9)
        np.testing.assert_allclose(chol, ref, atol=1e-6)
    assert fallbacks >= 1  # the exact singularities took the pinv path


def test_sigmoid_gain_thesis_values():
    assert sigmoid_gain(0.6, 3.0, 30.0, 0.6) == pytest.approx(1.5)
    assert sigmoid_gain(0.7, 3.0, 30.0, 0.6) == pytest.approx(3 / (1 + np.exp(3)))
    assert sigmoid_gain(100.0, 3.0, 30.0, 0.6) == 0.0  # no overflow far away
    assert sigmoid_gain(0.0, 3.0, 30.0, 0.6) == pytest.approx(3.0, rel=1e-7)
