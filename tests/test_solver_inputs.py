"""Bad input and numerical trouble: clear errors, or the best iterate with a status saying why."""
import dataclasses
import re
import warnings

import numpy as np
import pytest

import ilqg_ld
from ilqg_ld._reference_problems import (X0, arm_step_numpy, final_cost_numpy,
                                         reference_problem, running_cost_numpy)

T = 100


def _prob(dynamics=arm_step_numpy, running=running_cost_numpy, final=final_cost_numpy, **kw):
    return ilqg_ld.Problem(dynamics, running, final, 4, 2, T, **kw)


@pytest.mark.parametrize("x0, match", [
    (np.zeros(3), r"x0 must have shape \(4\), got \(3,\)"),
    (np.zeros((4, 1)), r"x0 must have shape \(4\)"),
    (np.array([0.0, np.nan, 0.0, 0.0]), "x0 contains 1 non-finite"),
])
def test_bad_x0(x0, match):
    with pytest.raises(ValueError, match=match):
        ilqg_ld.solve(_prob(), x0, np.zeros((T, 2)))


@pytest.mark.parametrize("U0, match", [
    (np.zeros((T - 1, 2)), r"U0 must have shape \(100, 2\), got \(99, 2\)"),
    (np.zeros((T, 3)), r"U0 must have shape \(100, 2\)"),
    (np.full((T, 2), np.inf), "U0 contains 200 non-finite"),
])
def test_bad_U0(U0, match):
    with pytest.raises(ValueError, match=match):
        ilqg_ld.solve(_prob(), X0, U0)


def test_nan_in_U0():
    U0 = np.zeros((T, 2))
    U0[5, 1] = np.nan
    with pytest.raises(ValueError, match="U0 contains 1 non-finite"):
        ilqg_ld.solve(_prob(), X0, U0)


def test_bad_bounds():
    with pytest.raises(ValueError, match=r"u_min must be <= u_max elementwise; violated at index 1"):
        _prob(u_min=[-1.0, 1.0], u_max=[1.0, 0.5])
    with pytest.raises(ValueError, match=r"u_max must be a scalar or have shape \(2,\)"):
        _prob(u_max=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="u_min must not contain NaN"):
        _prob(u_min=np.nan)
    with pytest.raises(ValueError, match="u_min must be <= u_max"):
        ilqg_ld.Problem.from_casadi(*__import__("ilqg_ld._reference_problems", fromlist=["x"])
                                    .casadi_functions(), T, u_min=1.0, u_max=-1.0)


@pytest.mark.parametrize("kw, match", [
    ({"u_min": np.inf, "u_max": np.inf}, r"u_min must be finite or -inf \(no bound\), got "
                                         r"u_min\[0\] = inf"),
    ({"u_min": [-1.0, np.inf]}, r"u_min must be finite or -inf .*u_min\[1\] = inf"),
    ({"u_max": -np.inf}, r"u_max must be finite or \+inf \(no bound\), got u_max\[0\] = -inf"),
    ({"u_min": -np.inf, "u_max": [1.0, -np.inf]}, r"u_max must be finite or \+inf"),
    ({"u_max": [1.0, np.nan]}, r"u_max must not contain NaN \(use \+inf for no bound\), got "
                               r"u_max\[1\] = nan"),
    ({"u_min": 1.0, "u_max": -1.0}, r"u_min must be <= u_max elementwise; violated at index 0"),
    ({"dt": -1}, r"dt must be None or a finite number > 0, got -1.0"),
    ({"dt": 0}, r"dt must be None or a finite number > 0, got 0.0"),
    ({"dt": np.nan}, r"dt must be None or a finite number > 0, got nan"),
    ({"dt": np.inf}, r"dt must be None or a finite number > 0, got inf"),
])
@pytest.mark.parametrize("casadi", [False, True])
def test_bad_bounds_and_dt(kw, match, casadi):
    with pytest.raises(ValueError, match=match):
        if casadi:
            from ilqg_ld._reference_problems import casadi_functions

            ilqg_ld.Problem.from_casadi(*casadi_functions(), T, **kw)
        else:
            _prob(**kw)


def test_dt_type_and_valid_bounds():
    with pytest.raises(TypeError, match="dt must be a real number or None, got str"):
        _prob(dt="0.01")
    p = _prob(u_min=-np.inf, u_max=np.inf, dt=0.01)
    assert not p.bounded and p.dt == 0.01
    p = _prob(u_min=[-np.inf, -1.0], u_max=[2.0, np.inf], dt=np.float32(0.5))
    assert p.bounded and p.dt == 0.5 and _prob().dt is None


def test_bad_problem_arguments():
    with pytest.raises(TypeError, match="dynamics must be callable"):
        ilqg_ld.Problem(None, running_cost_numpy, final_cost_numpy, 4, 2, T)
    with pytest.raises(ValueError, match="horizon must be >= 1"):
        _prob().__class__(arm_step_numpy, running_cost_numpy, final_cost_numpy, 4, 2, 0)
    with pytest.raises(TypeError, match="n_x must be an integer"):
        ilqg_ld.Problem(arm_step_numpy, running_cost_numpy, final_cost_numpy, 4.0, 2, T)
    with pytest.raises(TypeError, match="noise must be a NoiseModel"):
        _prob(noise="motor")
    with pytest.raises(TypeError, match="problem must be an ilqg_ld.Problem"):
        ilqg_ld.solve("problem", X0, np.zeros((T, 2)))
    with pytest.raises(TypeError, match="options must be an ilqg_ld.SolverOptions"):
        ilqg_ld.solve(_prob(), X0, np.zeros((T, 2)), options={"max_iter": 3})
    with pytest.raises(TypeError):
        ilqg_ld.solve(_prob(), X0, np.zeros((T, 2)), max_iter=3)
    with pytest.raises(TypeError, match="positional argument"):    # options is keyword-only
        ilqg_ld.solve(_prob(), X0, np.zeros((T, 2)), ilqg_ld.SolverOptions())


def test_from_casadi_rejects_wrong_functions():
    import casadi as ca

    from ilqg_ld._reference_problems import casadi_functions

    f, lc, lf = casadi_functions()
    with pytest.raises(TypeError, match="dynamics must be a casadi.Function"):
        ilqg_ld.Problem.from_casadi(lambda x, u: x, lc, lf, T)
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    bad = ca.Function("bad", [x, u], [x[:3]])
    with pytest.raises(ValueError, match=r"dynamics must return shape \(4, 1\)"):
        ilqg_ld.Problem.from_casadi(bad, lc, lf, T)
    vec_cost = ca.Function("vc", [x, u], [u])
    with pytest.raises(ValueError, match="running_cost must return a scalar"):
        ilqg_ld.Problem.from_casadi(f, vec_cost, lf, T)


def test_dynamics_wrong_shape():
    with pytest.raises(ValueError, match=r"dynamics returned shape \(1, 3\), expected \(1, 4\)"):
        ilqg_ld.solve(_prob(dynamics=lambda X, U, t: arm_step_numpy(X, U)[..., :3]), X0,
                      np.zeros((T, 2)))


def test_cost_wrong_shape():
    with pytest.raises(ValueError, match="running_cost returned shape"):
        ilqg_ld.solve(_prob(running=lambda X, U, t: U), X0, np.zeros((T, 2)))
    with pytest.raises(ValueError, match="final_cost returned shape"):
        ilqg_ld.solve(_prob(final=lambda X: X), X0, np.zeros((T, 2)))


def test_linearize_wrong_shape():
    prob = _prob(linearize=lambda X, U: (np.zeros((T, 4, 4)), np.zeros((T, 4, 3))))
    with pytest.raises(ValueError, match=r"linearize must return A of shape \(100, 4, 4\) and B "
                                         r"of shape \(100, 4, 2\)"):
        ilqg_ld.solve(prob, X0, np.zeros((T, 2)))


def _no_nan(res):
    for name in ("X", "U", "K", "k", "Vx", "Vxx", "cost_per_step"):
        assert not np.isnan(getattr(res, name)).any(), name


def test_dynamics_returning_nan_everywhere_is_non_finite():
    prob = _prob(dynamics=lambda X, U, t: np.full(np.shape(X), np.nan))
    with pytest.warns(ilqg_ld.ConvergenceWarning,
                      match="the dynamics returned non-finite values at step 0"):
        res = ilqg_ld.solve(prob, X0, np.zeros((T, 2)))
    assert res.status == ilqg_ld.Status.NON_FINITE and not res.converged
    assert "Try a smaller U0" not in res.message
    assert res.iterations == 0 and res.cost == np.inf and res.stationarity == np.inf
    _no_nan(res)
    np.testing.assert_array_equal(res.X, np.tile(X0, (T + 1, 1)))
    np.testing.assert_array_equal(res.U, np.zeros((T, 2)))


def test_dynamics_non_finite_late_in_the_initial_rollout():
    def dyn(X, U, t):
        return np.where(np.asarray(t)[..., None] >= 40, np.inf, arm_step_numpy(X, U))

    with pytest.warns(ilqg_ld.ConvergenceWarning,
                      match="the dynamics returned non-finite values at step 40"):
        res = ilqg_ld.solve(_prob(dynamics=dyn), X0, np.zeros((T, 2)))
    assert res.status == ilqg_ld.Status.NON_FINITE
    _no_nan(res)
    assert np.isfinite(res.X).all() and np.array_equal(res.X[41:], np.tile(res.X[40], (60, 1)))


def test_initial_rollout_beyond_divergence_limit_is_diverged():
    with pytest.warns(ilqg_ld.ConvergenceWarning, match="Diverged.*exceeded divergence_limit"):
        res = ilqg_ld.solve(_prob(), X0, np.zeros((T, 2)),
                            options=ilqg_ld.SolverOptions(divergence_limit=0.1))
    assert res.status == ilqg_ld.Status.DIVERGED
    _no_nan(res)


_PDT, _PT = 0.05, 50


def _pendulum(dyn_nan):
    def dyn(X, U, t):
        w = X[..., 1] + _PDT * (-9.81 * np.sin(X[..., 0]) + U[..., 0])
        out = np.stack([X[..., 0] + _PDT * w, w], axis=-1)
        return np.where(dyn_nan(U), np.nan, out)

    return ilqg_ld.Problem(dyn, lambda X, U, t: 0.5 * _PDT * (U ** 2).sum(-1),
                           lambda X: 100.0 * ((X[..., 0] - np.pi) ** 2 + X[..., 1] ** 2),
                           2, 1, _PT)


def test_pendulum_nan_dynamics_mid_solve():
    # NaN for |u| > 1: the first rollout is fine, later iterates need more torque
    prob = _pendulum(lambda U: np.abs(U) > 1.0)
    with pytest.warns(ilqg_ld.ConvergenceWarning) as w:
        res = ilqg_ld.solve(prob, np.zeros(2), np.zeros((_PT, 1)))
    assert res.status == ilqg_ld.Status.NON_FINITE
    assert re.search(r"dynamics.* returned non-finite values", res.message)
    assert re.search(r"at step \d+", res.message)
    assert "badly scaled" not in res.message and "Try a smaller U0" not in res.message
    assert any("non-finite" in str(x.message) for x in w)
    _no_nan(res)
    assert np.isfinite(res.cost) and res.cost == min(r.cost for r in res.trace if r.accepted)


def test_pendulum_nan_dynamics_first_rollout():
    prob = _pendulum(lambda U: np.ones(np.shape(U), dtype=bool))
    with pytest.warns(ilqg_ld.ConvergenceWarning,
                      match="the dynamics returned non-finite values at step 0"):
        res = ilqg_ld.solve(prob, np.zeros(2), np.zeros((_PT, 1)))
    assert res.status == ilqg_ld.Status.NON_FINITE
    _no_nan(res)


def test_initial_divergence_retries_scaled_U0():
    # a huge U0 blows up the rollout; a scaled copy does not
    def dyn(X, U, t):
        out = arm_step_numpy(X, U)
        return np.where(np.abs(U).max(axis=-1, keepdims=True) > 50.0, np.inf, out)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ilqg_ld.ConvergenceWarning)
        res = ilqg_ld.solve(_prob(dynamics=dyn), X0, np.full((T, 2), 100.0),
                            options=ilqg_ld.SolverOptions(max_iter=3))
    assert "initial rollout of U0 diverged; started from" in res.message
    assert np.isfinite(res.cost)


def test_nan_mid_solve_returns_best_iterate():
    # the dynamics turn NaN once the elbow has moved past 1.75 rad: the first iterations are
    # fine, later candidates that go there are rejected or the derivatives become NaN
    def dyn(X, U, t):
        out = arm_step_numpy(X, U)
        return np.where((X[..., 1:2] > np.pi / 2 + 0.02), np.nan, out)

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        res = ilqg_ld.solve(_prob(dynamics=dyn), X0, np.zeros((T, 2)))
    assert np.all(np.isfinite(res.X)) and np.all(np.isfinite(res.U)) and np.isfinite(res.cost)
    assert res.cost < 255.0                          # improved on U0 = 0 (cost 255.0173)
    costs = [r.cost for r in res.trace if r.accepted]
    assert costs and res.cost == min(costs)          # the best iterate is returned
    if not res.converged:
        assert any(issubclass(x.category, ilqg_ld.ConvergenceWarning) for x in w)
        assert res.status in (ilqg_ld.Status.NON_FINITE, ilqg_ld.Status.LAMBDA_MAX,
                              ilqg_ld.Status.MAX_ITER)


def test_nan_derivatives_mid_solve_status():
    calls = {"n": 0}
    cas = reference_problem(None, "casadi")

    def linearize(X, U):
        calls["n"] += 1
        A, B = cas.linearize(X, U)
        if calls["n"] >= 3:
            A = A.copy()
            A[7, 0, 0] = np.nan
        return A, B

    prob = _prob(linearize=linearize, quadratize=cas.quadratize)
    with pytest.warns(ilqg_ld.ConvergenceWarning, match="non-finite derivatives at iteration 3"):
        res = ilqg_ld.solve(prob, X0, np.zeros((T, 2)))
    assert res.status == ilqg_ld.Status.NON_FINITE and not res.converged
    assert np.all(np.isfinite(res.U)) and np.isfinite(res.cost)
    assert res.cost == res.trace[-1].cost < 255.0


@pytest.mark.parametrize("kw, exc, match", [
    ({"max_iter": 0}, ValueError, "max_iter must be >= 1"),
    ({"max_iter": 2.5}, TypeError, "max_iter must be an integer"),
    ({"tol_grad": -1.0}, ValueError, "tol_grad must be >= 0"),
    ({"lambda_factor": 1.0}, ValueError, "lambda_factor must be > 1"),
    ({"lambda_max": 1e-9}, ValueError, r"lambda_max must be > lambda_min \(1e-06\), got 1e-09"),
    ({"lambda_max": np.inf}, ValueError, "lambda_max must be finite"),
    ({"reg_type": "both"}, ValueError, "reg_type must be one of"),
    ({"line_search": "armijo"}, ValueError, "line_search must be one of"),
    ({"alphas": (1.0, 2.0)}, ValueError, r"alphas must be a non-empty sequence of values in \(0, 1\]"),
    ({"alphas": ()}, ValueError, "alphas must be a non-empty"),
    ({"time_limit": 0.0}, ValueError, "time_limit must be > 0"),
    ({"callback": 3}, TypeError, "callback must be callable"),
    ({"verbosity": 5}, ValueError, "verbosity must be <= 2"),
    ({"qp_step_dec": 1.0}, ValueError, "qp_step_dec must be < 1"),
    ({"warn": 1}, TypeError, "warn must be a bool"),
    ({"max_iterations": 3}, TypeError, "unexpected keyword"),
    ({"lambda_init": 1e12, "lambda_max": 1e10}, ValueError,
     r"lambda_init must be 0 or in \[lambda_min, lambda_max\] = \[1e-06, 10000000000.0\], "
     r"got 1000000000000.0"),
    ({"lambda_init": 1e-9}, ValueError, r"lambda_init must be 0 or in \[lambda_min, lambda_max\]"),
    ({"lambda_init": -1.0}, ValueError, "lambda_init must be >= 0"),
    ({"z_min": -5}, ValueError, r"z_min must be >= 0.0, got -5.0"),
    ({"z_min": 1.0}, ValueError, r"z_min must be < 1.0, got 1.0"),
    ({"z_min": np.nan}, ValueError, "z_min must be finite"),
    ({"alphas": (0.1, 1.0)}, ValueError, r"alphas must be strictly decreasing \(no duplicates\), "
                                         r"got \(0.1, 1.0\)"),
    ({"alphas": (1.0, 0.5, 0.5)}, ValueError, "alphas must be strictly decreasing"),
    ({"alphas": "1"}, TypeError, "alphas must be a sequence of floats"),
    ({"alphas": 0.5}, TypeError, "alphas must be a sequence of floats"),
    ({"qp_max_iter": 0}, ValueError, "qp_max_iter must be >= 1"),
    ({"qp_min_step": 0.0}, ValueError, "qp_min_step must be > 0"),
    ({"divergence_limit": np.inf}, ValueError, "divergence_limit must be finite"),
    ({"lambda_raise_alpha": -0.1}, ValueError, "lambda_raise_alpha must be >= 0"),
    ({"lambda_raise_alpha": 1.5}, ValueError, "lambda_raise_alpha must be <= 1"),
    ({"lambda_raise_alpha": "0.5"}, TypeError, "lambda_raise_alpha"),
])
def test_options_validation(kw, exc, match):
    with pytest.raises(exc, match=match):
        ilqg_ld.SolverOptions(**kw)


def test_options_defaults_from_reference():
    o = ilqg_ld.SolverOptions()
    assert (o.max_iter, o.tol_grad, o.tol_fun) == (500, 1e-4, 1e-7)
    assert (o.lambda_init, o.dlambda_init, o.lambda_factor, o.lambda_min, o.lambda_max) == \
        (1.0, 1.0, 1.6, 1e-6, 1e10)
    np.testing.assert_allclose(o.alphas, 10 ** np.linspace(0, -3, 11))
    assert o.line_search == "parallel" and o.reg_type == "control" and o.z_min == 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.max_iter = 3
    assert o.replace(max_iter=3).max_iter == 3


def test_lambda_schedule():
    from ilqg_ld._ilqg import _decrease, _increase

    o = ilqg_ld.SolverOptions()
    lam, dlam = _increase(1.0, 1.0, o)
    assert (lam, dlam) == (1.6, 1.6)
    lam, dlam = _increase(lam, dlam, o)
    assert np.isclose(dlam, 2.56) and np.isclose(lam, 1.6 * 2.56)
    lam, dlam = _decrease(1.0, 1.0, o)
    assert (lam, dlam) == (0.625, 0.625)
    assert _decrease(1e-6, 0.625, o)[0] == 0.0         # at lambda_min: exactly 0
    assert _increase(0.0, 0.625, o)[0] == 1e-6          # lifted back to lambda_min


def test_every_control_clamped_converges():
    # optimum with all controls at their bounds (u_min = u_max for one of them): k = 0, no
    # predicted decrease, so the solve converges instead of running lambda up to lambda_max
    prob = ilqg_ld.Problem(lambda X, U, t: X + 0.1 * U.sum(-1, keepdims=True),
                           lambda X, U, t: 0.1 * (U ** 2).sum(-1),
                           lambda X: 10.0 * ((X - 1.0) ** 2).sum(-1), 1, 2, 5,
                           u_min=[0.5, -1.0], u_max=[0.5, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error", ilqg_ld.ConvergenceWarning)
        res = ilqg_ld.solve(prob, np.zeros(1), np.zeros((5, 2)))
    assert res.status == ilqg_ld.Status.TOL_GRAD
    np.testing.assert_array_equal(res.U, np.tile([0.5, 1.0], (5, 1)))
    assert res.n_active_bounds == 10 and res.stationarity == 0.0
    assert np.all(res.K == 0.0)


def test_horizon_one():
    prob = ilqg_ld.Problem(lambda X, U, t: X + 0.1 * U, lambda X, U, t: 0.1 * (U ** 2).sum(-1),
                           lambda X: 10.0 * ((X - 1.0) ** 2).sum(-1), 1, 1, 1)
    res = ilqg_ld.solve(prob, np.zeros(1), np.zeros((1, 1)))
    # min 0.1 u² + 10 (0.1 u - 1)²  ->  u = 2 / (0.2 + 0.2) = 5
    assert res.converged and abs(res.U[0, 0] - 5.0) < 1e-6


def test_options_valid_edges():
    o = ilqg_ld.SolverOptions(lambda_init=0.0, z_min=0.5, alphas=(1.0,), lambda_max=1.0)
    assert o.alphas == (1.0,) and o.lambda_init == 0.0
    assert ilqg_ld.SolverOptions(lambda_init=1e10).lambda_init == 1e10
    assert ilqg_ld.SolverOptions(lambda_init=1e-6).lambda_init == 1e-6


def _numpydoc_entries(doc):
    """``{name: text}`` of the Parameters section entries of a numpydoc docstring."""
    section = doc.split("Parameters\n    ----------\n", 1)[1].split("\n    Raises", 1)[0]
    out, name = {}, None
    for line in section.splitlines():
        if line.startswith("    ") and not line.startswith("     ") and ":" in line:
            name = line.split(":")[0].strip()
            out[name] = ""
        elif name is not None:
            out[name] += " " + line.strip()
    return out


def test_options_docstring_states_every_constrained_range():
    from ilqg_ld._options import _CONSTRAINTS

    entries = _numpydoc_entries(ilqg_ld.SolverOptions.__doc__)
    fields = {f.name for f in __import__("dataclasses").fields(ilqg_ld.SolverOptions)}
    assert set(entries) == fields
    for name, rule in _CONSTRAINTS.items():
        assert rule.describe() in entries[name], (name, rule.describe(), entries[name])
    # and every "Must be" range in the docstring is one the table enforces
    for name, text in entries.items():
        for m in re.finditer(r"Must be (>=|>|in) ([^ ,.]+(?:, [^ ,.]+[)\]])?)", text):
            assert name in _CONSTRAINTS and _CONSTRAINTS[name].describe() in text, (name, m[0])


def test_every_line_search_candidate_non_finite_is_non_finite():
    # finite first rollout and exact finite derivatives, then NaN dynamics for every candidate
    cas = reference_problem(None, "casadi")
    calls = {"n": 0}

    def dyn(X, U, t):
        calls["n"] += 1
        out = arm_step_numpy(X, U)
        return out if calls["n"] <= T else np.full(np.shape(out), np.nan)

    prob = _prob(dynamics=dyn, linearize=cas.linearize, quadratize=cas.quadratize)
    with pytest.warns(ilqg_ld.ConvergenceWarning,
                      match=r"every line-search candidate was non-finite \(the dynamics returned "
                            r"non-finite values at step 0 in the rollout with alpha"):
        res = ilqg_ld.solve(prob, X0, np.zeros((T, 2)),
                            options=ilqg_ld.SolverOptions(lambda_max=100.0))
    assert res.status == ilqg_ld.Status.NON_FINITE and "badly scaled" not in res.message
    _no_nan(res)
    np.testing.assert_array_equal(res.U, np.zeros((T, 2)))
    assert np.isclose(res.cost, 255.0173, atol=1e-4)          # the cost of U0 = 0
