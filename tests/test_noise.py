"""Control-dependent noise (Todorov & Li 2005): exact reductions and Monte Carlo."""
import dataclasses

import numpy as np
import pytest

import ilqg_ld
from ilqg_ld._reference_problems import (DT, X0, arm_step_numpy, final_cost_numpy,
                                         reference_problem, running_cost_numpy)

T = 100


def _fields(res):
    return {f.name: getattr(res, f.name) for f in dataclasses.fields(res)
            if f.name not in ("metadata", "message", "trace", "expected_cost")}


@pytest.mark.parametrize("bound", [None, 0.3])
def test_zero_noise_reproduces_deterministic_bit_for_bit(bound):
    det = ilqg_ld.solve(reference_problem(bound), X0, np.zeros((T, 2)))
    zero = ilqg_ld.NoiseModel(DT, multiplicative=np.zeros((2, 4, 2)), additive=np.zeros((4, 1)),
                              state=np.zeros((1, 4, 4)))
    for noise in (zero, ilqg_ld.NoiseModel.motor(0.0, DT)):
        res = ilqg_ld.solve(reference_problem(bound, noise=noise), X0, np.zeros((T, 2)))
        for name, value in _fields(det).items():
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(getattr(res, name), value, err_msg=name)
            else:
                assert getattr(res, name) == value, name
        assert res.trace_array("cost").tolist() == det.trace_array("cost").tolist()
        assert res.expected_cost == res.cost          # zero noise: nothing added
        assert res.metadata["noise"] is not None


def test_additive_noise_is_certainty_equivalent():
    det = ilqg_ld.solve(reference_problem(None), X0, np.zeros((T, 2)))
    noise = ilqg_ld.NoiseModel(DT, additive=np.diag([0.0, 0.0, 0.3, 0.3]))
    res = ilqg_ld.solve(reference_problem(None, noise=noise), X0, np.zeros((T, 2)))
    # policy unchanged, only the expected cost grows (by ½ Σ cᵀ V c > 0)
    np.testing.assert_allclose(res.U, det.U, atol=1e-12)
    np.testing.assert_allclose(res.K, det.K, atol=1e-9)
    assert res.expected_cost > res.cost + 1e-4


def _linear_noisy_problem(seed=3, N=30):
    # n = 3, m = 2, two control-multiplicative channels and two additive ones; linear
    # dynamics, quadratic costs and no bounds make the local model exact (Todorov & Li 2005)
    rng = np.random.default_rng(seed)
    n, m, dt = 3, 2, 0.1
    A = np.eye(n) + dt * rng.standard_normal((n, n)) * 0.5
    B = dt * rng.standard_normal((n, m))
    Cm = rng.standard_normal((2, n, m)) * 0.8
    G = np.diag([0.5, 0.2, 0.4])[:, :2]
    Q, R, Qf = 1.0 * dt * np.eye(n), 0.5 * dt * np.eye(m), 50.0 * np.eye(n)
    target = np.array([1.0, -1.0, 0.5])

    def dyn(X, U, t):
        return X @ A.T + U @ B.T

    def run(X, U, t):
        return 0.5 * np.einsum("...i,ij,...j->...", X, Q, X) + 0.5 * np.einsum("...i,ij,...j->...", U, R, U)

    def fin(X):
        e = X - target
        return 0.5 * np.einsum("...i,ij,...j->...", e, Qf, e)

    noise = ilqg_ld.NoiseModel(dt, multiplicative=Cm, additive=G, scaling="brownian")
    prob = ilqg_ld.Problem(dyn, run, fin, n, m, N, noise=noise, dt=dt, integrator="euler")
    return prob, (A, B, Cm, G, dt, run, fin)


def test_linear_system_predicted_expected_cost_matches_monte_carlo():
    prob, (A, B, Cm, G, dt, run, fin) = _linear_noisy_problem()
    x0 = np.array([0.5, 0.0, -0.5])
    res = ilqg_ld.solve(prob, x0, np.zeros((30, 2)))
    assert res.converged
    rng = np.random.default_rng(42)
    n_roll = 100_000
    s = np.sqrt(dt)
    x = np.tile(x0, (n_roll, 1))
    J = np.zeros(n_roll)
    for t in range(30):
        u = res.policy(x, t)
        J += run(x, u, t)
        eps_m = rng.standard_normal((n_roll, 2))
        eps_a = rng.standard_normal((n_roll, 2))
        noise = s * (np.einsum("pij,bj,bp->bi", Cm, u, eps_m) + eps_a @ G.T)
        x = x @ A.T + u @ B.T + noise
    J += fin(x)
    mean, se = J.mean(), J.std() / np.sqrt(n_roll)
    assert abs(mean - res.expected_cost) < 4 * se, (mean, se, res.expected_cost)
    assert res.expected_cost > res.cost * 1.05      # noise matters in this example
    # the deterministic-cost surrogate is switchable and gives the same optimum here
    res2 = ilqg_ld.solve(prob, x0, np.zeros((30, 2)),
                         options=ilqg_ld.SolverOptions(expected_cost_line_search=False))
    assert res2.metadata["expected_cost_line_search"] is False
    np.testing.assert_allclose(res2.U, res.U, atol=1e-5)


def test_noise_aware_policy_beats_deterministic_under_monte_carlo():
    sigma = 0.6
    noise = ilqg_ld.NoiseModel.motor(sigma, DT, scaling="per_step")
    det = ilqg_ld.solve(reference_problem(None), X0, np.zeros((T, 2)))
    aware = ilqg_ld.solve(reference_problem(None, noise=noise), X0, np.zeros((T, 2)))
    assert aware.converged and det.converged
    assert aware.cost > det.cost          # it optimises the expected, not the nominal cost

    def monte_carlo(res, eps):
        x = np.tile(X0, (eps.shape[0], 1))
        J = np.zeros(eps.shape[0])
        for t in range(T):
            u = res.policy(x, t)
            J += running_cost_numpy(x, u)
            x = arm_step_numpy(x, u * (1.0 + sigma * eps[:, t]))   # u_eff = u (1 + σ ε)
        return J + final_cost_numpy(x)

    eps = np.random.default_rng(7).standard_normal((3000, T, 2))   # common random numbers
    J_det, J_aware = monte_carlo(det, eps), monte_carlo(aware, eps)
    diff = J_det - J_aware
    se = diff.std() / np.sqrt(diff.size)
    assert diff.mean() > 10 * se, (diff.mean(), se)
    # the local model's expected cost is close to the Monte-Carlo mean (nonlinear plant)
    assert abs(J_aware.mean() - aware.expected_cost) < 0.1 * aware.expected_cost


def test_motor_noise_channels():
    B = np.random.default_rng(0).standard_normal((5, 4, 2))
    U = np.array([[0.5, -1.0]] * 5)
    X = np.zeros((5, 4))
    nm = ilqg_ld.NoiseModel.motor([0.2, 0.4], 0.01, scaling="per_step")
    c, C, D = nm.linearize(X, U, np.zeros((5, 4, 4)), B)
    assert c.shape == (5, 2, 4) and C.shape == (5, 2, 4, 2) and D.shape == (5, 2, 4, 4)
    # per_step: channel i is σ_i u_i B[:, i] and C_i = σ_i B[:, i] e_iᵀ
    np.testing.assert_allclose(c[:, 0], 0.2 * 0.5 * B[:, :, 0])
    np.testing.assert_allclose(c[:, 1], 0.4 * -1.0 * B[:, :, 1])
    np.testing.assert_allclose(C[:, 1, :, 1], 0.4 * B[:, :, 1])
    assert np.all(C[:, 1, :, 0] == 0) and np.all(D == 0)
    brown = ilqg_ld.NoiseModel.motor([0.2, 0.4], 0.01)
    cb, _, _ = brown.linearize(X, U, np.zeros((5, 4, 4)), B)
    np.testing.assert_allclose(cb, c * np.sqrt(0.01) / 0.01)   # √Δt instead of Δt
    assert "dropped" in brown.describe()["description"]


def test_noise_model_validation():
    with pytest.raises(ValueError, match="at least one of"):
        ilqg_ld.NoiseModel(0.01)
    with pytest.raises(ValueError, match="dt must be > 0"):
        ilqg_ld.NoiseModel(0.0, additive=np.eye(2))
    with pytest.raises(ValueError, match="scaling must be one of"):
        ilqg_ld.NoiseModel(0.01, additive=np.eye(2), scaling="ito")
    with pytest.raises(ValueError, match="multiplicative must be 3-dimensional"):
        ilqg_ld.NoiseModel(0.01, multiplicative=np.eye(2))
    with pytest.raises(ValueError, match="sigma must be a non-negative"):
        ilqg_ld.NoiseModel.motor(-0.1, 0.01)
    bad = ilqg_ld.NoiseModel(DT, multiplicative=np.zeros((1, 3, 2)))
    with pytest.raises(ValueError, match=r"multiplicative must have shape \(p, 4, 2\)"):
        ilqg_ld.solve(reference_problem(None, noise=bad), X0, np.zeros((T, 2)))
