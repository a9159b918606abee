"""Static optimisation of one frame against independent solvers (scipy's SLSQP and bounded least squares)."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear, minimize

from ergocap.errors import ConfigError
from ergocap.muscles.solver import MomentProblem, StaticOptimizationConfig, solve_frame


def _problem(rng, m=6, n=30, lo=0.0, scale=0.5):
    A = rng.normal(size=(m, n)) * 20.0
    a = rng.uniform(lo, scale, n)
    return MomentProblem(A, A @ a, np.full(n, lo), np.ones(n))


def _slsqp(p):
    n = p.A.shape[1]
    r = minimize(lambda x: 0.5 * x @ x, np.full(n, 0.3), jac=lambda x: x, method="SLSQP",
                 constraints=[{"type": "eq", "fun": lambda x: p.A @ x - p.b, "jac": lambda x: p.A}],
                 bounds=list(zip(p.lower, p.upper)), options={"ftol": 1e-12, "maxiter": 1000})
    assert np.max(np.abs(p.A @ r.x - p.b)) < 1e-6  # SLSQP's line search may stop just short of "success"
    return r.x


@pytest.mark.parametrize("seed", range(6))
def test_matches_slsqp_on_feasible_problems(seed):
    rng = np.random.default_rng(seed)
    p = _problem(rng, lo=0.01 if seed % 2 else 0.0)   # OpenSim's muscles have a 0.01 lower bound
    s = solve_frame(p)
    ref = _slsqp(p)
    np.testing.assert_allclose(s.activation, ref, atol=1e-4)
    assert s.activation @ s.activation <= ref @ ref + 1e-9   # at least as good, and exactly feasible
    assert np.all(s.activation >= p.lower) and np.all(s.activation <= p.upper)
    assert np.max(np.abs(p.A @ s.activation + s.reserve_Nm - p.b)) < 1e-9
    assert np.max(np.abs(s.reserve_Nm)) < 1e-5          # muscles suffice: reserves negligible
    assert s.iterations <= 10


def test_infeasible_moment_goes_to_the_reserves():
    """Too weak muscles: the reserve is the part of b the box {A a} cannot reach (bounded least squares)."""
    rng = np.random.default_rng(7)
    A = np.abs(rng.normal(size=(3, 8))) * 10.0
    A[1] *= -1.0
    b = np.array([200.0, -3.0, 40.0])
    p = MomentProblem(A, b, np.zeros(8), np.ones(8))
    s = solve_frame(p)
    ls = lsq_linear(A, b, bounds=(0.0, 1.0), tol=1e-14, lsmr_tol="auto")
    np.testing.assert_allclose(s.reserve_Nm, b - A @ ls.x, atol=1e-3)
    assert np.abs(s.reserve_Nm).max() > 10
    assert np.max(np.abs(A @ s.activation + s.reserve_Nm - b)) < 1e-8


def test_warm_start_takes_one_or_two_iterations():
    rng = np.random.default_rng(3)
    p = _problem(rng, m=7, n=63)
    s = solve_frame(p)
    p2 = MomentProblem(p.A * 1.002, p.b * 1.01, p.lower, p.upper)
    cold, warm = solve_frame(p2), solve_frame(p2, warm=s.multipliers)
    assert warm.iterations <= 2 < cold.iterations + 1
    np.testing.assert_allclose(warm.activation, cold.activation, atol=1e-9)


def test_config_is_checked():
    with pytest.raises(ConfigError, match="p = 2"):
        StaticOptimizationConfig(exponent=3.0)
    with pytest.raises(ConfigError, match="positive"):
        StaticOptimizationConfig(reserve_Nm=0.0)
    with pytest.raises(ValueError, match="NaN"):
        solve_frame(MomentProblem(np.full((1, 2), np.nan), np.zeros(1), np.zeros(2), np.ones(2)))
