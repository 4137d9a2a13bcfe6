"""Problem.from_ode: the integrator against direct RK4/Euler steps, its order, and checks."""
import numpy as np
import pytest

import ilqg_ld

DT = 0.05


def pendulum(X, U, t):
    """Damped pendulum with torque, vectorised: X (..., 2), U (..., 1)."""
    q, w = X[..., 0], X[..., 1]
    return np.stack([w, -9.81 * np.sin(q) - 0.1 * w + U[..., 0]], axis=-1)


def _run(X, U, t):
    return 0.5 * DT * (U ** 2).sum(-1)


def _fin(X):
    return 1e3 * ((X[..., 0] - np.pi) ** 2 + X[..., 1] ** 2)


def _rk4_by_hand(x, u, h):
    # the classical Runge-Kutta step written out independently of the package
    f = lambda y: np.array([y[1], -9.81 * np.sin(y[0]) - 0.1 * y[1] + u[0]])
    a = f(x)
    b = f(x + h / 2 * a)
    c = f(x + h / 2 * b)
    d = f(x + h * c)
    return x + h / 6 * (a + 2 * b + 2 * c + d)


def test_rk4_step_matches_a_direct_rk4_step():
    prob = ilqg_ld.Problem.from_ode(pendulum, _run, _fin, 2, 1, 40, dt=DT)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, u = rng.standard_normal(2), rng.standard_normal(1)
        np.testing.assert_allclose(prob.step(x, u, 0), _rk4_by_hand(x, u, DT), rtol=0,
                                   atol=1e-14)
    # vectorised over a batch, and two sub-steps are two half steps
    X, U = rng.standard_normal((7, 2)), rng.standard_normal((7, 1))
    two = ilqg_ld.Problem.from_ode(pendulum, _run, _fin, 2, 1, 40, dt=DT, substeps=2)
    want = np.array([_rk4_by_hand(_rk4_by_hand(x, u, DT / 2), u, DT / 2) for x, u in zip(X, U)])
    np.testing.assert_allclose(two.step(X, U, np.zeros(7, dtype=int)), want, atol=1e-14)
    assert prob.metadata()["integrator"] == "rk4" and two.metadata()["integrator"] == "rk4 x2"
    assert prob.metadata()["integrated_by"] == "ilqg_ld" and prob.dt == DT


def test_euler_step_and_integration_orders():
    x, u = np.array([0.3, -0.2]), np.array([0.5])
    eul = ilqg_ld.Problem.from_ode(pendulum, _run, _fin, 2, 1, 1, dt=DT, integrator="euler")
    np.testing.assert_allclose(eul.step(x, u, 0), x + DT * pendulum(x, u, 0), atol=1e-15)
    # one step's error against a fine reference shrinks like h^(p+1): p = 4 and p = 1
    ref = ilqg_ld.Problem.from_ode(pendulum, _run, _fin, 2, 1, 1, dt=0.2, substeps=2000)
    for integ, p in (("rk4", 4), ("euler", 1)):
        errs = []
        for n in (8, 16):
            pr = ilqg_ld.Problem.from_ode(pendulum, _run, _fin, 2, 1, 1, dt=0.2,
                                          integrator=integ, substeps=n)
            errs.append(np.abs(pr.step(x, u, 0) - ref.step(x, u, 0)).max())
        order = np.log2(errs[0] / errs[1])       # global error over 0.2 s: order p
        assert p - 0.3 < order < p + 0.3, (integ, order)


def test_solve_plans_on_the_integrated_model():
    T = 40
    prob = ilqg_ld.Problem.from_ode(pendulum, _run, _fin, 2, 1, T, u_min=-10.0, u_max=10.0,
                                    dt=DT, name="pendulum")
    res = ilqg_ld.solve(prob, np.zeros(2), np.zeros((T, 1)))
    assert res.converged and res.metadata["integrator"] == "rk4"
    # the returned trajectory is the hand-written RK4 rollout of the returned controls
    X = [np.zeros(2)]
    for t in range(T):
        X.append(_rk4_by_hand(X[-1], res.U[t], DT))
    np.testing.assert_allclose(res.X, np.array(X), atol=1e-12)
    assert abs(res.X[-1, 0] - np.pi) < 0.1


def test_a_discrete_problem_reports_user_integration():
    prob = ilqg_ld.Problem(lambda X, U, t: X + U, _run, lambda X: (X ** 2).sum(-1), 1, 1, 3,
                           integrator="my_rk4_step")
    assert prob.metadata()["integrated_by"] == "user"
    assert prob.metadata()["integrator"] == "my_rk4_step"


@pytest.mark.parametrize("kw, exc, match", [
    ({"dt": None}, ValueError, "dt must be given"),
    ({"dt": 0.0}, ValueError, "dt must be None or a finite number > 0"),
    ({"dt": "0.1"}, TypeError, "dt must be a real number"),
    ({"dt": DT, "integrator": "rk45"}, ValueError, r"integrator must be one of \['euler', 'rk4'\]"),
    ({"dt": DT, "substeps": 0}, ValueError, "substeps must be >= 1"),
    ({"dt": DT, "substeps": 1.5}, TypeError, "substeps must be an integer"),
])
def test_from_ode_rejects_bad_arguments(kw, exc, match):
    with pytest.raises(exc, match=match):
        ilqg_ld.Problem.from_ode(pendulum, _run, _fin, 2, 1, 5, **kw)


def test_from_ode_rejects_a_non_callable_and_a_wrong_shape():
    with pytest.raises(TypeError, match="ode must be callable"):
        ilqg_ld.Problem.from_ode(3, _run, _fin, 2, 1, 5, dt=DT)
    prob = ilqg_ld.Problem.from_ode(lambda X, U, t: X[..., :1], _run, _fin, 2, 1, 5, dt=DT)
    with pytest.raises(ValueError, match=r"ode returned shape \(1,\), expected \(2,\)"):
        prob.step(np.zeros(2), np.zeros(1), 0)
