"""Solver against independent references: IPOPT optima, exact Riccati, central differences."""
import dataclasses

import numpy as np
import pytest

import ilqg_ld
from ilqg_ld._reference_problems import X0, ipopt_multiple_shooting, reference_problem
from _riccati import lq_problem, riccati

T = 100


@pytest.fixture(scope="module")
def ipopt():
    # the oracle is recomputed here (casadi + IPOPT, multiple shooting, exact Hessian, tol 1e-10)
    # rather than trusting the known optima 0.038306 / 0.041733 (IPOPT's optima of the
    # reference problem, multiple shooting)
    out = {}
    for bound in (None, 0.3):
        sol = ipopt_multiple_shooting(bound, tol=1e-10)()
        assert sol["success"], sol["status"]
        out[bound] = sol
    return out


@pytest.fixture(scope="module")
def casadi_problems():
    return {None: reference_problem(None, "casadi"), 0.3: reference_problem(0.3, "casadi")}


def _assert_monotone(res):
    costs = [r.cost for r in res.trace if r.accepted]
    assert np.all(np.diff(costs) <= 0.0), "accepted costs must not increase"


def test_reference_unbounded_matches_ipopt(ipopt, casadi_problems):
    res = ilqg_ld.solve(casadi_problems[None], X0, np.zeros((T, 2)))
    J_ip = ipopt[None]["cost"]
    assert abs(J_ip - 0.0383058977) < 1e-9            # IPOPT's optimum, multiple shooting
    assert res.converged and res.status in (ilqg_ld.Status.TOL_GRAD, ilqg_ld.Status.TOL_FUN)
    assert f"{res.cost:.6g}" == f"{J_ip:.6g}"         # 6 significant digits
    assert abs(res.cost - J_ip) / J_ip < 1e-5
    assert res.iterations <= 15
    assert res.stationarity <= 1e-4
    assert res.n_active_bounds == 0
    assert np.isclose(np.abs(res.U).max(), 0.472, atol=1e-3)
    assert res.metadata["integrator"] == "semi_implicit_euler" and res.metadata["dt"] == 0.01
    assert res.expected_cost == res.cost             # no noise
    _assert_monotone(res)
    # the trajectory is a rollout of U on the model
    np.testing.assert_allclose(casadi_problems[None].simulate(X0, res.U), res.X, atol=1e-12)
    np.testing.assert_allclose(res.cost_per_step.sum(), res.cost, rtol=1e-14)


@pytest.mark.parametrize("mode", ["parallel", "serial"])
def test_reference_bounded_matches_ipopt(ipopt, casadi_problems, mode):
    opts = ilqg_ld.SolverOptions(line_search=mode)
    res = ilqg_ld.solve(casadi_problems[0.3], X0, np.zeros((T, 2)), options=opts)
    J_ip = ipopt[0.3]["cost"]
    assert res.converged
    assert abs(res.cost - J_ip) / J_ip < 1e-5
    assert abs(res.cost - 0.041732) < 2e-6            # optimum of Tassa's box-QP iLQG.m
    assert np.all(np.abs(res.U) <= 0.3)               # bounds hold exactly, no tolerance
    assert np.abs(res.U).max() == 0.3
    assert 50 <= res.n_active_bounds <= 80
    # gain rows of controls clamped in the last box-QPs are exactly zero
    Uc = np.asarray(res.U)
    at_bound = np.abs(Uc) == 0.3
    assert at_bound.sum() > 40
    assert np.count_nonzero(np.asarray(res.K)[at_bound]) <= 8 * 2   # a few steps may be free
    # stationarity is reported; the serial search ends by tolGrad with a tiny gradient, the
    # parallel one by tolFun (linear convergence) a little earlier
    assert res.stationarity <= (1e-4 if mode == "serial" else 1e-3)
    _assert_monotone(res)
    for rec in res.trace:
        assert rec.accepted == np.isfinite(rec.alpha)


@pytest.mark.parametrize("mode", ["parallel", "serial"])
@pytest.mark.parametrize("extra, most", [({}, 35), ({"lambda_init": 100.0}, 25)])
def test_lambda_raise_alpha_shortens_bounded_reference_solves(ipopt, casadi_problems, mode,
                                                             extra, most):
    # a step accepted only at a small alpha raises lambda instead of lowering it: on the
    # bounded reference arm this takes fewer iterations than Tassa's schedule (the default,
    # 44 parallel / 29 serial) and ends at IPOPT's optimum
    U0 = np.zeros((T, 2))
    base = ilqg_ld.solve(casadi_problems[0.3], X0, U0,
                         options=ilqg_ld.SolverOptions(line_search=mode))
    opts = ilqg_ld.SolverOptions(line_search=mode, lambda_raise_alpha=0.5, **extra)
    res = ilqg_ld.solve(casadi_problems[0.3], X0, U0, options=opts)
    J_ip = ipopt[0.3]["cost"]
    assert res.converged and abs(res.cost - J_ip) / J_ip < 1e-5
    assert np.all(np.abs(res.U) <= 0.3) and 50 <= res.n_active_bounds <= 80
    assert res.iterations < base.iterations and res.iterations <= most
    _assert_monotone(res)
    # the schedule: after an accepted step (no backward-pass retry in the next iteration)
    # lambda went up if alpha < 0.5 (capped at lambda_max), down otherwise
    o = opts
    lam = o.lambda_init
    raised = 0
    for rec in res.trace:
        if rec.accepted and rec.backward_retries == 0:
            if rec.alpha < 0.5:
                raised += 1
                assert rec.lam >= min(lam * o.lambda_factor, o.lambda_max) or lam == 0.0
                assert rec.lam >= o.lambda_min
            else:
                assert rec.lam < lam or rec.lam == 0.0
        lam = rec.lam
    assert raised > 0


def test_lambda_raise_alpha_leaves_full_steps_unchanged(casadi_problems):
    # every accepted step of the unbounded reference solve has alpha >= 0.5, so the option
    # changes nothing there: bitwise the same result
    U0 = np.zeros((T, 2))
    base = ilqg_ld.solve(casadi_problems[None], X0, U0)
    assert all(r.alpha >= 0.5 for r in base.trace if r.accepted)
    res = ilqg_ld.solve(casadi_problems[None], X0, U0,
                        options=ilqg_ld.SolverOptions(lambda_raise_alpha=0.5))
    np.testing.assert_array_equal(res.U, base.U)
    np.testing.assert_array_equal(res.K, base.K)
    assert res.iterations == base.iterations and res.cost == base.cost
    # with lambda_raise_alpha=1 every step with alpha < 1 raises lambda; same optimum
    full = ilqg_ld.solve(casadi_problems[None], X0, U0,
                         options=ilqg_ld.SolverOptions(lambda_raise_alpha=1.0))
    assert full.converged and abs(full.cost - base.cost) / base.cost < 1e-6


def test_qp_counters_in_metadata(casadi_problems):
    from ilqg_ld._backward import backward_pass

    U0 = np.zeros((T, 2))
    free = ilqg_ld.solve(casadi_problems[None], X0, U0)
    assert free.metadata["qp_solves"] == 0 and free.metadata["qp_iterations"] == 0
    res = ilqg_ld.solve(casadi_problems[0.3], X0, U0)
    n, its = res.metadata["qp_solves"], res.metadata["qp_iterations"]
    assert 0 < n <= res.iterations * T and n <= its <= 100 * n
    # one pass counted directly: a QP runs exactly where the unconstrained step leaves the box
    prob = casadi_problems[0.3]
    d = prob.derivatives(np.asarray(res.X), np.asarray(res.U))
    bw = backward_pass(d, np.asarray(res.cost_per_step), np.asarray(res.U), prob.u_min,
                       prob.u_max, True, 0.0, "control", None, ilqg_ld.SolverOptions())
    assert bw.ok and bw.n_clamped <= 2 * bw.qp_solves <= 2 * T and bw.qp_iterations >= bw.qp_solves


def test_clamped_gain_rows_are_zero(casadi_problems):
    from ilqg_ld._backward import backward_pass

    prob = casadi_problems[0.3]
    res = ilqg_ld.solve(prob, X0, np.zeros((T, 2)))
    d = prob.derivatives(np.asarray(res.X), np.asarray(res.U))
    bw = backward_pass(d, np.asarray(res.cost_per_step), np.asarray(res.U), prob.u_min,
                       prob.u_max, True, 0.0, "control", None, ilqg_ld.SolverOptions())
    assert bw.ok and (~bw.free).sum() > 40
    assert np.all(bw.K[~bw.free] == 0.0)
    assert np.all(bw.K[bw.free].any(axis=-1))
    np.testing.assert_array_equal(bw.K, res.K)


def test_numpy_fd_path_matches_casadi_path(casadi_problems):
    res_c = ilqg_ld.solve(casadi_problems[None], X0, np.zeros((T, 2)))
    res_n = ilqg_ld.solve(reference_problem(None, "numpy"), X0, np.zeros((T, 2)))
    assert res_n.converged and res_n.metadata["derivatives"] == "finite_differences"
    assert abs(res_n.cost - res_c.cost) / res_c.cost < 1e-6
    np.testing.assert_allclose(res_n.U, res_c.U, atol=1e-5)


def _central_jacobians(step, X, U, h=1e-6):
    Tn, n = X.shape
    m = U.shape[1]
    A = np.empty((Tn, n, n))
    B = np.empty((Tn, n, m))
    for t in range(Tn):
        for j in range(n):
            e = np.zeros(n)
            e[j] = h
            A[t, :, j] = (step(X[t] + e, U[t]) - step(X[t] - e, U[t])) / (2 * h)
        for j in range(m):
            e = np.zeros(m)
            e[j] = h
            B[t, :, j] = (step(X[t], U[t] + e) - step(X[t], U[t] - e)) / (2 * h)
    return A, B


def _central_grad_hess(f, z, h=1e-4):
    d = z.size
    g = np.empty(d)
    H = np.empty((d, d))
    I = np.eye(d) * h
    for i in range(d):
        g[i] = (f(z + I[i]) - f(z - I[i])) / (2 * h)
        for j in range(d):
            H[i, j] = (f(z + I[i] + I[j]) - f(z + I[i] - I[j]) - f(z - I[i] + I[j])
                       + f(z - I[i] - I[j])) / (4 * h * h)
    return g, H


@pytest.mark.parametrize("backend", ["casadi", "numpy", "user"])
def test_derivative_paths_agree_with_central_differences(backend):
    from ilqg_ld import _reference_problems as rp

    if backend == "user":
        base = reference_problem(None, "numpy")
        cas = reference_problem(None, "casadi")
        prob = ilqg_ld.Problem(rp.arm_step_numpy, rp.running_cost_numpy, rp.final_cost_numpy,
                               4, 2, T, linearize=cas.linearize, quadratize=cas.quadratize)
        assert prob.derivative_source == "user" and base is not None
    else:
        prob = reference_problem(None, backend)
    rng = np.random.default_rng(0)
    U = 0.3 * rng.standard_normal((T, 2))
    X = prob.simulate(X0, U) + 0.05 * rng.standard_normal((T + 1, 4))
    d = prob.derivatives(X, U)
    step = lambda x, u: rp.arm_step_numpy(x, u)  # noqa: E731
    A, B = _central_jacobians(step, X[:T], U)
    np.testing.assert_allclose(d.A, A, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(d.B, B, rtol=1e-7, atol=1e-8)
    for t in (0, 37, 99):
        g, H = _central_grad_hess(lambda z: rp.running_cost_numpy(z[:4], z[4:]),
                                  np.concatenate([X[t], U[t]]))
        np.testing.assert_allclose(d.lx[t], g[:4], atol=1e-8)
        np.testing.assert_allclose(d.lu[t], g[4:], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(d.luu[t], H[4:, 4:], rtol=1e-4, atol=1e-7)
        np.testing.assert_allclose(d.lux[t], H[4:, :4], atol=1e-6)
        np.testing.assert_allclose(d.lxx[t], H[:4, :4], atol=1e-6)
    g, H = _central_grad_hess(rp.final_cost_numpy, X[T])
    np.testing.assert_allclose(d.lfx, g, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(d.lfxx, H, rtol=1e-4, atol=1e-3)


# ---------------------------------------------------------------- LQ problem, exact Riccati
def _lq(n=3, m=2, N=20, seed=1):
    rng = np.random.default_rng(seed)
    A = np.eye(n) + 0.1 * rng.standard_normal((n, n))
    B = 0.1 * rng.standard_normal((n, m))
    Q = np.diag(rng.uniform(0.5, 2.0, n)) * 0.1
    R = np.diag(rng.uniform(0.5, 2.0, m)) * 0.1
    Qf = np.eye(n) * 10.0
    return A, B, Q, R, Qf, N


def test_lq_solved_in_one_iteration_with_exact_riccati_gains():
    A, B, Q, R, Qf, N = _lq()
    prob = lq_problem(A, B, Q, R, Qf, N)
    x0 = np.array([1.0, -0.5, 0.3])
    newton = ilqg_ld.SolverOptions(lambda_init=0.0)
    res = ilqg_ld.solve(prob, x0, np.zeros((N, 2)), options=newton)
    Kr, Pr = riccati(A, B, Q, R, Qf, N)
    J_opt = 0.5 * x0 @ Pr[0] @ x0
    # one Newton step is exact: the first accepted iterate is the optimum (alpha = 1)
    assert res.trace[0].accepted and res.trace[0].alpha == 1.0
    assert abs(res.trace[0].cost - J_opt) < 1e-12 * max(1.0, J_opt)
    assert res.status == ilqg_ld.Status.TOL_GRAD and res.iterations == 2
    np.testing.assert_allclose(res.K, Kr, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res.Vxx, Pr, rtol=1e-10, atol=1e-12)
    # value function by finite differences of the optimal cost in x0 (solver re-run)
    h = 1e-4
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        Jp = ilqg_ld.solve(prob, x0 + e, np.zeros((N, 2)), options=newton).cost
        Jm = ilqg_ld.solve(prob, x0 - e, np.zeros((N, 2)), options=newton).cost
        assert abs((Jp - Jm) / (2 * h) - res.Vx[0, j]) < 1e-7
        assert abs((Jp - 2 * res.cost + Jm) / h**2 - res.Vxx[0, j, j]) < 1e-4
    # K = du0*/dx0 by finite differences of the optimal first control
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        up = ilqg_ld.solve(prob, x0 + e, np.zeros((N, 2)), options=newton).U[0]
        um = ilqg_ld.solve(prob, x0 - e, np.zeros((N, 2)), options=newton).U[0]
        np.testing.assert_allclose((up - um) / (2 * h), res.K[0][:, j], atol=1e-8)


def test_policy_clips_and_matches_feedback_law(casadi_problems):
    res = ilqg_ld.solve(casadi_problems[0.3], X0, np.zeros((T, 2)))
    np.testing.assert_allclose(res.policy(res.X[10], 10), res.U[10], atol=0)
    x = res.X[10] + np.array([0.05, -0.02, 0.1, 0.0])
    u = res.policy(x, 10)
    np.testing.assert_allclose(u, np.clip(res.U[10] + res.K[10] @ (x - res.X[10]), -0.3, 0.3))
    batch = res.policy(np.stack([res.X[3], x]), 3)
    assert batch.shape == (2, 2)
    with pytest.raises(ValueError, match="t must be in"):
        res.policy(x, T)
    with pytest.raises(ValueError, match="trailing dimension of x"):
        res.policy(np.zeros(3), 0)


def test_result_is_immutable(casadi_problems):
    res = ilqg_ld.solve(casadi_problems[None], X0, np.zeros((T, 2)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.cost = 1.0
    with pytest.raises(ValueError):
        res.U[0, 0] = 1.0
    assert "TOL" in repr(res)


def test_warm_start_and_receding_horizon(casadi_problems):
    prob = casadi_problems[0.3]
    res = ilqg_ld.solve(prob, X0, np.zeros((T, 2)))
    # warm start from the converged plan: converges immediately to the same cost
    again = ilqg_ld.solve(prob, X0, res.U)
    assert again.iterations <= 3 and res.cost - 1e-8 < again.cost <= res.cost
    # MPC: execute one step, re-plan from the measured state on a budget
    x1 = np.asarray(res.X[1]) + np.array([1e-3, 0.0, 0.0, 0.0])
    plan = ilqg_ld.receding_horizon_step(prob, x1, res, steps=1, max_iter=3)
    assert plan.iterations <= 3 and plan.metadata["warm_start"] == "shifted closed-loop policy"
    np.testing.assert_array_equal(plan.X[0], x1)
    assert np.all(np.abs(plan.U) <= 0.3)
    sh = res.shifted(1)
    np.testing.assert_array_equal(sh.U[:-1], res.U[1:])
    np.testing.assert_array_equal(sh.K[-1], res.K[-1])
    assert sh.metadata["shifted"] == 1
    timed = ilqg_ld.receding_horizon_step(prob, X0, None, time_limit=1e-9)
    assert timed.status == ilqg_ld.Status.TIME_LIMIT and not timed.converged


def test_callback_can_stop_and_trace_is_complete(casadi_problems):
    seen = []

    def cb(rec):
        seen.append(rec)
        if rec.iteration == 3:
            raise StopIteration

    res = ilqg_ld.solve(casadi_problems[None], X0, np.zeros((T, 2)),
                        options=ilqg_ld.SolverOptions(callback=cb))
    assert res.status == ilqg_ld.Status.CALLBACK and res.iterations == 3 and len(seen) == 3
    assert not res.converged and "callback" in res.message
    r = res.trace[0]
    assert r.time_derivatives >= 0 and r.time_backward > 0 and r.time_forward > 0
    assert np.isfinite(r.expected_reduction) and np.isfinite(r.z)


def test_max_iter_warns():
    with pytest.warns(ilqg_ld.ConvergenceWarning, match="iteration limit"):
        res = ilqg_ld.solve(reference_problem(0.3, "casadi"), X0, np.zeros((T, 2)),
                            options=ilqg_ld.SolverOptions(max_iter=3))
    assert res.status == ilqg_ld.Status.MAX_ITER and res.iterations == 3 and not res.converged


def test_state_regularisation_converges(casadi_problems):
    res = ilqg_ld.solve(casadi_problems[None], X0, np.zeros((T, 2)),
                        options=ilqg_ld.SolverOptions(reg_type="state"))
    assert res.converged and abs(res.cost - 0.0383059) < 1e-6


def test_batched_and_per_step_paths_identical():
    """The default batched rollout equals a per-step, per-alpha reference loop."""
    from ilqg_ld import _reference_problems as rp

    calls = {"n": 0}

    def per_step_rollout(x0, Xbar, Ubar, k, K, alphas):
        calls["n"] += 1
        na = len(alphas)
        Xo = np.empty((na, T + 1, 4))
        Uo = np.empty((na, T, 2))
        for a in range(na):
            x = x0.copy()
            Xo[a, 0] = x
            for t in range(T):
                u = Ubar[t] + alphas[a] * k[t] + (x[None] - Xbar[t]) @ K[t].T
                u = np.clip(u[0], -0.3, 0.3)
                x = rp.arm_step_numpy(x[None], u[None])[0]
                Uo[a, t], Xo[a, t + 1] = u, x
        return Xo, Uo

    base = reference_problem(0.3, "numpy")
    looped = ilqg_ld.Problem(rp.arm_step_numpy, rp.running_cost_numpy, rp.final_cost_numpy, 4,
                             2, T, u_min=-0.3, u_max=0.3, rollout=per_step_rollout)
    opts = ilqg_ld.SolverOptions(max_iter=6, warn=False)
    r1 = ilqg_ld.solve(base, X0, np.zeros((T, 2)), options=opts)
    r2 = ilqg_ld.solve(looped, X0, np.zeros((T, 2)), options=opts)
    assert calls["n"] >= 6
    # same decisions; iterates equal up to rounding amplified by the finite differences
    np.testing.assert_array_equal(r1.trace_array("alpha"), r2.trace_array("alpha"))
    np.testing.assert_allclose(r1.U, r2.U, rtol=0, atol=1e-6)
    np.testing.assert_allclose(r1.trace_array("cost"), r2.trace_array("cost"), rtol=1e-7)
    # one line search from the same nominal: the two rollout paths agree to rounding
    from ilqg_ld._forward import closed_loop_rollouts

    alphas = np.asarray(opts.alphas)
    k = np.asarray(r1.k) + 0.01
    out1 = closed_loop_rollouts(base, X0, np.asarray(r1.X), np.asarray(r1.U), k,
                                np.asarray(r1.K), alphas)
    out2 = closed_loop_rollouts(looped, X0, np.asarray(r1.X), np.asarray(r1.U), k,
                                np.asarray(r1.K), alphas)
    for a, b in zip(out1, out2):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15)


def test_adjoint_gradient_matches_central_differences(casadi_problems):
    """The stationarity measure's gradient ∇_U J equals central differences of J(U)."""
    from ilqg_ld._backward import adjoint_gradient

    prob = casadi_problems[None]
    rng = np.random.default_rng(5)
    U = 0.2 * rng.standard_normal((T, 2))
    X = prob.simulate(X0, U)
    g = adjoint_gradient(prob.derivatives(X, U))

    def J(Uv):
        Xv = prob.simulate(X0, Uv)
        return prob.cost_per_step(Xv, Uv).sum()

    h = 1e-6
    for t, i in [(0, 0), (13, 1), (50, 0), (99, 1)]:
        E = np.zeros((T, 2))
        E[t, i] = h
        fd = (J(U + E) - J(U - E)) / (2 * h)
        assert abs(fd - g[t, i]) < 1e-6 * max(1.0, abs(fd)), (t, i, fd, g[t, i])


def test_numba_and_casadi_kernels_agree():
    """from_casadi's two evaluation back ends give the same derivatives, rollouts and optimum."""
    from ilqg_ld._reference_problems import casadi_functions

    fns = casadi_functions()
    pn = ilqg_ld.Problem.from_casadi(*fns, T, u_min=-0.3, u_max=0.3, backend="numba")
    pc = ilqg_ld.Problem.from_casadi(*fns, T, u_min=-0.3, u_max=0.3, backend="casadi")
    assert pn.metadata()["kernels"] == "numba" and pc.metadata()["kernels"] == "casadi"
    rng = np.random.default_rng(2)
    U = 0.2 * rng.standard_normal((T, 2))
    X = pc.simulate(X0, U)
    for a, b in zip(pn.derivatives(X, U), pc.derivatives(X, U)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    K = 0.1 * rng.standard_normal((T, 2, 4))
    k = 0.1 * rng.standard_normal((T, 2))
    alphas = np.asarray(ilqg_ld.SolverOptions().alphas)
    for a, b in zip(pn.rollout(X0, X, U, k, K, alphas), pc.rollout(X0, X, U, k, K, alphas)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    rn = ilqg_ld.solve(pn, X0, np.zeros((T, 2)))
    rc = ilqg_ld.solve(pc, X0, np.zeros((T, 2)))
    assert rn.status == rc.status and abs(rn.cost - rc.cost) < 1e-10
    with pytest.raises(ValueError, match="backend must be one of"):
        ilqg_ld.Problem.from_casadi(*fns, T, backend="jax")


def test_from_casadi_mx_fallback(monkeypatch):
    """Functions that cannot be expanded to SX run on casadi's MX virtual machine."""
    from ilqg_ld import _casadi
    from ilqg_ld._reference_problems import casadi_functions

    monkeypatch.setattr(_casadi, "_expand", lambda ca, f: (f, False))
    prob = ilqg_ld.Problem.from_casadi(*casadi_functions(), T, u_min=-0.3, u_max=0.3)
    assert prob.metadata()["kernels"] == "casadi"
    res = ilqg_ld.solve(prob, X0, np.zeros((T, 2)), options=ilqg_ld.SolverOptions(max_iter=60))
    assert res.converged and abs(res.cost - 0.0417315) < 2e-7
    with pytest.raises(NotImplementedError, match="expandable to SX"):
        ilqg_ld.Problem.from_casadi(*casadi_functions(), T, backend="numba")


def test_verbosity_logs_through_logging(casadi_problems, caplog):
    import logging

    with caplog.at_level(logging.INFO, logger="ilqg_ld"):
        ilqg_ld.solve(casadi_problems[None], X0, np.zeros((T, 2)),
                      options=ilqg_ld.SolverOptions(verbosity=2))
    lines = [r.getMessage() for r in caplog.records if r.name == "ilqg_ld"]
    assert sum(m.startswith("iter") for m in lines) >= 7
    assert any("ilqg_ld.solve: Converged" in m for m in lines)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="ilqg_ld"):
        ilqg_ld.solve(casadi_problems[None], X0, np.zeros((T, 2)))
    assert not [r for r in caplog.records if r.name == "ilqg_ld"]


# ------------------------------------------------ numba translation of casadi graphs
def test_todorov_li_numba_kernels_match_casadi():
    """Regression: the Todorov–Li step (comparisons in its activation dynamics) compiles
    under backend="auto" and solves exactly as casadi's evaluator does."""
    import arm_models
    import casadi as ca

    arm = arm_models.TodorovLiArm()
    dt, horizon = 0.01, 8
    f = arm.casadi_dynamics(dt)
    n, m = f.size1_in(0), f.size1_in(1)
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    run = ca.Function("l", [x, u], [dt * ca.sumsqr(u)])
    fin = ca.Function("lf", [x], [1e3 * ca.sumsqr(x[:2] - ca.DM([0.9, 1.2]))
                                  + ca.sumsqr(x[2:4])])
    kw = dict(u_min=arm.u_min, u_max=arm.u_max, dt=dt)
    pa = ilqg_ld.Problem.from_casadi(f, run, fin, horizon, **kw)
    pc = ilqg_ld.Problem.from_casadi(f, run, fin, horizon, **kw, backend="casadi")
    assert pa.metadata()["kernels"] == "numba"
    x0 = np.zeros(n)
    x0[:2] = np.radians([45.0, 70.0])
    U0 = np.full((horizon, m), 0.1)
    ra, rc = ilqg_ld.solve(pa, x0, U0), ilqg_ld.solve(pc, x0, U0)
    assert ra.status == rc.status and ra.iterations == rc.iterations
    assert abs(ra.cost - rc.cost) < 1e-10
    X0_roll = pc.simulate(x0, U0)
    initial = float(np.sum(pc.running_cost(X0_roll[:-1], U0)) + pc.final_cost(X0_roll[-1]))
    assert ra.cost < 0.5 * initial


def _all_ops_dynamics():
    """x_next = one expression per translated instruction kind (all but OP_ASSIGN, which
    expanded SX graphs do not emit), on x in (0.2, 0.8)."""
    import casadi as ca

    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    a, b = x[0], x[1] + 0.1 * u[0]
    exprs = [a + b, a - b, a * b, a / b, a ** b, a ** 3, ca.constpow(a, 2.5), ca.sin(-a), ca.exp(a),
             ca.log(a), ca.sqrt(a), a ** 2, 2 * a, ca.sin(a), ca.cos(a), ca.tan(a),
             ca.asin(a), ca.acos(a), ca.atan(a), ca.sinh(a), ca.cosh(a), ca.tanh(a),
             ca.asinh(a), ca.acosh(1 + a), ca.atanh(a), ca.floor(3 * a), ca.ceil(3 * a),
             ca.fabs(a - b), ca.sign(a - b), 1 / a, ca.erf(a), ca.log1p(a), ca.expm1(a),
             ca.hypot(a, b), ca.atan2(a, b), ca.fmod(3 * a, b), ca.copysign(a, b - a),
             ca.fmin(a, b), ca.fmax(a, b), a < b, a <= b, a == b, a != b, a > b,
             ca.logic_and(a > 0.5, b), ca.logic_or(a > 0.5, b < 0.5), ca.logic_not(a > b),
             ca.if_else(a < b, ca.sin(a), ca.cos(b))]
    e = ca.vertcat(*exprs)
    # contract back to 2 states with distinct weights so every entry reaches the output
    w = ca.DM(np.linspace(0.5, 1.5, e.numel()))
    xn = ca.vertcat(0.5 + 0.01 * ca.sin(ca.dot(w, e)), 0.5 + 0.01 * ca.cos(ca.dot(w, e) * a))
    return (ca.Function("ops", [x, u], [xn]), ca.Function("l", [x, u], [ca.sumsqr(e)]),
            ca.Function("lf", [x], [ca.sumsqr(x)]))


def test_every_translated_operation_matches_casadi():
    """Each instruction kind of the numba translation agrees with casadi on rollouts and
    derivatives (comparisons and logic included, which numba cannot type as float(bool))."""
    fns = _all_ops_dynamics()
    horizon = 5
    pn = ilqg_ld.Problem.from_casadi(*fns, horizon, backend="numba")
    pc = ilqg_ld.Problem.from_casadi(*fns, horizon, backend="casadi")
    rng = np.random.default_rng(3)
    x0 = np.array([0.3, 0.6])
    for _ in range(3):
        U = 0.5 * rng.standard_normal((horizon, 1))
        X = pc.simulate(x0, U)
        assert np.all((X > 0.2) & (X < 0.8))
        for a, b in zip(pn.derivatives(X, U), pc.derivatives(X, U)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        k = 0.1 * rng.standard_normal((horizon, 1))
        K = 0.1 * rng.standard_normal((horizon, 1, 2))
        alphas = np.array([1.0, 0.5, 0.1])
        for a, b in zip(pn.rollout(x0, X, U, k, K, alphas), pc.rollout(x0, X, U, k, K, alphas)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_numba_division_by_zero_is_ieee_like_casadi():
    """x/0 evaluates to inf in the numba kernels (as in casadi), not ZeroDivisionError."""
    import casadi as ca

    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    fns = (ca.Function("f", [x, u], [1 / x + u]), ca.Function("l", [x, u], [u ** 2]),
           ca.Function("lf", [x], [x ** 2]))
    pn = ilqg_ld.Problem.from_casadi(*fns, 2, backend="numba")
    pc = ilqg_ld.Problem.from_casadi(*fns, 2, backend="casadi")
    args = (np.zeros(1), np.zeros((3, 1)), np.zeros((2, 1)), np.zeros((2, 1)),
            np.zeros((2, 1, 1)), np.array([1.0]))
    Xn, _, Cn = pn.rollout(*args)
    Xc, _, Cc = pc.rollout(*args)
    np.testing.assert_array_equal(Xn, Xc)
    np.testing.assert_array_equal(Cn, Cc)
    assert np.isinf(Xn[0, 1, 0])


def test_unsupported_operation_falls_back_under_auto_and_names_it_under_numba(caplog):
    import logging

    import casadi as ca

    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    fns = (ca.Function("probit_step", [x, u], [x + 0.1 * ca.erfinv(ca.tanh(u))]),
           ca.Function("l", [x, u], [u ** 2]), ca.Function("lf", [x], [(x - 1) ** 2]))
    with caplog.at_level(logging.WARNING, logger="ilqg_ld"):
        pa = ilqg_ld.Problem.from_casadi(*fns, 10)
    assert pa.metadata()["kernels"] == "casadi"
    assert any("erfinv" in r.getMessage() and "casadi" in r.getMessage()
               for r in caplog.records if r.levelno == logging.WARNING)
    res = ilqg_ld.solve(pa, np.zeros(1), np.zeros((10, 1)))
    assert res.converged and np.isfinite(res.cost)
    with pytest.raises(NotImplementedError, match=r"'erfinv' \(OP_ERFINV\).*probit_step"):
        ilqg_ld.Problem.from_casadi(*fns, 10, backend="numba")
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="ilqg_ld"):
        pc = ilqg_ld.Problem.from_casadi(*fns, 10, backend="casadi")
    assert pc.metadata()["kernels"] == "casadi" and not caplog.records
