"""ilqg_ld.MujocoDynamics and the site/joint costs on the package's small toy MJCF."""
from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

import ilqg_ld

import mujoco  # a hard dependency: an import failure must fail, not skip

TOY = str(resources.files("arm_models").joinpath("assets", "toy_arm.xml"))
DT = 0.01


@pytest.fixture(scope="module")
def dyn():
    return ilqg_ld.MujocoDynamics(TOY, DT)


def random_states(rng, n):
    """Toy-arm states well inside the joint limits (-60..120, 0..150 deg), a in [0.1, 0.9]."""
    q = rng.uniform(np.radians([-20, 30]), np.radians([80, 120]), (n, 2))
    qd = rng.normal(0.0, 1.0, (n, 2))
    a = rng.uniform(0.1, 0.9, (n, 4))
    return np.concatenate([q, qd, a], axis=1)


def test_layout_bounds_and_substeps(dyn):
    assert (dyn.nq, dyn.nv, dyn.na, dyn.n_u, dyn.n_x) == (2, 2, 4, 4, 8)
    assert dyn.n_substeps == 5 and dyn.h == pytest.approx(0.002)
    np.testing.assert_array_equal(dyn.u_min, np.full(4, 0.01))
    np.testing.assert_array_equal(dyn.u_max, np.ones(4))
    assert dyn.joint_names == ("shoulder", "elbow")
    assert dyn.actuator_names == ("SF", "SE", "EF", "EE")
    # no geom pair can collide, so contacts are switched off in the private copy only
    assert dyn.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    user = mujoco.MjModel.from_xml_path(TOY)
    ilqg_ld.MujocoDynamics(user, DT)
    assert user.opt.timestep == 0.002 and not user.opt.disableflags & int(
        mujoco.mjtDisableBit.mjDSBL_CONTACT)


def test_step_is_n_raw_mj_steps(dyn):
    rng = np.random.default_rng(0)
    x, u = random_states(rng, 1)[0], rng.uniform(0.01, 1.0, 4)
    m = mujoco.MjModel.from_xml_path(TOY)
    m.opt.timestep = DT / 5
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = x[:2], x[2:4], x[4:], u
    for _ in range(5):
        mujoco.mj_step(m, d)
    np.testing.assert_array_equal(dyn.step(x, u), np.concatenate([d.qpos, d.qvel, d.act]))


def test_batched_step_bitwise_equals_sequential(dyn):
    rng = np.random.default_rng(1)
    X = random_states(rng, 17)
    U = rng.uniform(0.0, 1.2, (17, 4))  # some outside ctrlrange: MuJoCo clamps them
    batch = dyn.step(X, U)
    seq = np.stack([dyn.step_one(x, u) for x, u in zip(X, U)])
    assert np.array_equal(batch, seq)
    # leading axes broadcast; a second batch after single steps is unchanged
    np.testing.assert_array_equal(dyn.step(X.reshape(17, 1, 8), U[0]).reshape(17, 8),
                                  np.stack([dyn.step_one(x, U[0]) for x in X]))
    assert np.array_equal(dyn.step(X, U), batch)


def test_batched_threads_bitwise_equal():
    rng = np.random.default_rng(2)
    X, U = random_states(rng, 9), rng.uniform(0.01, 1.0, (9, 4))
    one = ilqg_ld.MujocoDynamics(TOY, DT)
    two = ilqg_ld.MujocoDynamics(TOY, DT, n_threads=2)
    assert np.array_equal(one.step(X, U), two.step(X, U))
    Xr = one.rollout(X[0], U)
    A1, B1 = one.linearize(Xr, U)
    A2, B2 = two.linearize(Xr, U)
    assert np.array_equal(A1, A2) and np.array_equal(B1, B2)


def test_closed_loop_rollouts_equal_stepping(dyn):
    rng = np.random.default_rng(3)
    T = 12
    x0 = random_states(rng, 1)[0]
    Ubar = rng.uniform(0.05, 0.8, (T, 4))
    Xbar = dyn.rollout(x0, Ubar)
    k = rng.normal(0, 0.3, (T, 4))
    K = rng.normal(0, 0.2, (T, 4, 8))
    alphas = np.array([1.0, 0.3, 0.01])
    X, U = dyn.closed_loop_rollouts(x0, Xbar, Ubar, k, K, alphas)
    # the solver's own NumPy line search on the plain step function
    from ilqg_ld._forward import _numpy_rollouts

    cost = ilqg_ld.JointTargetCost(dyn, ["shoulder"], [0.0])
    plain = ilqg_ld.Problem(dyn.step, cost.running, cost.final, 8, 4, T, u_min=dyn.u_min,
                            u_max=dyn.u_max)
    Xn, Un = _numpy_rollouts(plain, x0, Xbar, Ubar, k, K, alphas)
    assert np.array_equal(U, Un) and np.array_equal(X, Xn)
    assert np.all(U >= dyn.u_min) and np.all(U <= dyn.u_max)


def test_derivatives_against_central_differences(dyn):
    rng = np.random.default_rng(4)
    X = random_states(rng, 6)
    U = rng.uniform(0.05, 0.95, (6, 4))
    A, B = dyn.linearize(X, U)
    eps = 1e-6
    for k in range(6):
        Z = np.concatenate([X[k], U[k]])
        J = np.empty((8, 12))
        for i in range(12):
            e = np.zeros(12)
            e[i] = eps
            zp, zm = Z + e, Z - e
            J[:, i] = (dyn.step(zp[:8], zp[8:]) - dyn.step(zm[:8], zm[8:])) / (2 * eps)
        np.testing.assert_allclose(A[k], J[:, :8], rtol=1e-4, atol=1e-5 * np.abs(J).max())
        np.testing.assert_allclose(B[k], J[:, 8:], rtol=1e-4, atol=1e-5 * np.abs(J).max())


def test_forward_differences_close_to_central():
    rng = np.random.default_rng(5)
    X, U = random_states(rng, 3), rng.uniform(0.05, 0.95, (3, 4))
    Ac, Bc = ilqg_ld.MujocoDynamics(TOY, DT).linearize(X, U)
    Af, Bf = ilqg_ld.MujocoDynamics(TOY, DT, centered=False).linearize(X, U)
    np.testing.assert_allclose(Af, Ac, atol=1e-3 * np.abs(Ac).max())
    np.testing.assert_allclose(Bf, Bc, atol=1e-3 * np.abs(Bc).max())


def test_frozen_jacobian_is_the_first_substep_power():
    rng = np.random.default_rng(8)
    X, U = random_states(rng, 2), rng.uniform(0.05, 0.95, (2, 4))
    frozen = ilqg_ld.MujocoDynamics(TOY, DT, jacobian="frozen")
    one = ilqg_ld.MujocoDynamics(TOY, DT / 5)  # one substep of 2 ms
    A, B = frozen.linearize(X, U)
    A1, B1 = one.linearize(X, U)
    for k in range(2):
        P = [np.linalg.matrix_power(A1[k], j) for j in range(6)]
        np.testing.assert_allclose(A[k], P[5], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(B[k], sum(P[j] for j in range(5)) @ B1[k], rtol=1e-10,
                                   atol=1e-12)
    # an approximation of the chained Jacobian, not equal to it
    Ac, _ = ilqg_ld.MujocoDynamics(TOY, DT).linearize(X, U)
    assert 0 < np.abs(A - Ac).max() < 0.2 * np.abs(Ac).max()
    with pytest.raises(ValueError, match="jacobian must be 'chained' or 'frozen'"):
        ilqg_ld.MujocoDynamics(TOY, DT, jacobian="exact")


def test_free_and_ball_joints_refused():
    free = """<mujoco><worldbody><body name="box"><freejoint name="float"/>
      <geom type="box" size=".1 .1 .1"/></body></worldbody>
      <actuator><motor joint="float" gear="1 0 0 0 0 0"/></actuator></mujoco>"""
    with pytest.raises(ValueError, match=r"free and ball joints.*'float' \(free\)"):
        ilqg_ld.MujocoDynamics(free, DT)
    ball = """<mujoco><worldbody><body name="b"><joint name="socket" type="ball"/>
      <geom type="sphere" size=".1"/></body></worldbody>
      <actuator><general joint="socket" gear="1 0 0"/></actuator></mujoco>"""
    with pytest.raises(ValueError, match=r"'socket' \(ball\)"):
        ilqg_ld.MujocoDynamics(ball, DT)


def test_bad_inputs_name_the_argument(dyn, tmp_path):
    with pytest.raises(FileNotFoundError, match="no such MJCF file"):
        ilqg_ld.MujocoDynamics(str(tmp_path / "missing.xml"), DT)
    with pytest.raises(ValueError, match="xml: MuJoCo could not compile"):
        ilqg_ld.MujocoDynamics("<mujoco><worldbody><body></mujoco>", DT)
    with pytest.raises(TypeError, match="xml must be"):
        ilqg_ld.MujocoDynamics(3.0, DT)
    with pytest.raises(ValueError, match="dt"):
        ilqg_ld.MujocoDynamics(TOY, -0.01)
    with pytest.raises(ValueError, match="trailing dimension of X must be n_x = 8"):
        dyn.step(np.zeros(7), np.zeros(4))
    with pytest.raises(ValueError, match="trailing dimension of U"):
        dyn.step(np.zeros(8), np.zeros(3))
    with pytest.raises(ValueError, match="non-finite|finite"):
        dyn.step(np.full(8, np.nan), np.zeros(4))
    with pytest.raises(ValueError, match=r"X must have shape \(T\+1, 8\)"):
        dyn.linearize(np.zeros((5, 8)), np.zeros((2, 4)))


def test_missing_site_and_joint_names_are_named(dyn):
    with pytest.raises(ValueError, match=r"no site named 'wrist'.*'hand'"):
        ilqg_ld.SiteReachCost(dyn, "wrist", [0.3, 0.0, 0.2])
    with pytest.raises(ValueError, match=r"no joint named 'knee'.*'shoulder', 'elbow'"):
        ilqg_ld.JointTargetCost(dyn, ["shoulder", "knee"], [0.1, 0.2])
    with pytest.raises(TypeError, match="MujocoDynamics"):
        ilqg_ld.JointTargetCost(object(), ["shoulder"], [0.1])


def test_site_cost_derivatives_against_differences(dyn):
    rng = np.random.default_rng(6)
    x = random_states(rng, 1)[0]
    cost = ilqg_ld.SiteReachCost(dyn, "hand", [0.2, 0.0, 0.3], w_p=1e4, w_v=10.0, w_e=1.0)
    p, v = cost.site_state(x)
    lfx, lfxx = cost._final_derivatives(x)
    eps = 1e-6
    g = np.array([(cost.final(x + eps * e) - cost.final(x - eps * e)) / (2 * eps)
                  for e in np.eye(8)])
    np.testing.assert_allclose(lfx, g, rtol=1e-5, atol=1e-6 * np.abs(g).max())
    # at a zero residual (site on target, at rest) the Gauss-Newton Hessian is exact
    x0 = x.copy()
    x0[2:4] = 0.0
    at = ilqg_ld.SiteReachCost(dyn, "hand", cost.site_state(x0)[0], w_p=1e4, w_v=10.0)
    _, H = at._final_derivatives(x0)
    h = 1e-4
    Hn = np.empty((8, 8))
    for i, e in enumerate(np.eye(8)):
        Hn[:, i] = (at._final_derivatives(x0 + h * e)[0] - at._final_derivatives(x0 - h * e)[0]) / (2 * h)
    np.testing.assert_allclose(H, Hn, atol=1e-4 * np.abs(Hn).max())
    # the site velocity is J qdot: compare with differences of the site position
    x1 = x.copy()
    x1[:2] += 1e-7 * x[2:4]
    np.testing.assert_allclose(v, (cost.site_state(x1)[0] - p) / 1e-7, rtol=1e-5, atol=1e-8)


def test_joint_cost_quadratize_is_exact(dyn):
    rng = np.random.default_rng(7)
    X, U = random_states(rng, 4), rng.uniform(0.0, 1.0, (3, 4))
    cost = ilqg_ld.JointTargetCost(dyn, ["elbow"], [1.0], w_p=100.0, w_v=2.0, w_e=0.5)
    lx, lu, lxx, lux, luu, lfx, lfxx = cost.quadratize(X, U)
    np.testing.assert_allclose(lu, 2 * 0.5 * DT * U)
    e = np.zeros(8)
    e[1], e[3] = 2 * 100.0 * (X[-1, 1] - 1.0), 2 * 2.0 * X[-1, 3]
    np.testing.assert_allclose(lfx, e)
    assert lfxx[1, 1] == 200.0 and lfxx[3, 3] == 4.0 and np.count_nonzero(lfxx) == 2
    assert cost.total(X, U) == pytest.approx(
        0.5 * DT * np.sum(U ** 2) + 100.0 * (X[-1, 1] - 1.0) ** 2 + 2.0 * X[-1, 3] ** 2)


def test_solve_honours_ctrlrange_and_reaches_site():
    dyn = ilqg_ld.MujocoDynamics(TOY, DT)
    T = 30
    x0 = np.zeros(8)
    x0[:2] = np.radians([30, 60])
    cost = ilqg_ld.JointTargetCost(dyn, ["shoulder", "elbow"], np.radians([50, 40]))
    prob = ilqg_ld.mujoco_problem(dyn, cost, T, name="toy")
    np.testing.assert_array_equal(prob.u_min, dyn.u_min)
    r = ilqg_ld.solve(prob, x0, np.full((T, 4), 0.2),
                      options=ilqg_ld.SolverOptions(warn=False, max_iter=60, line_search="serial"))
    assert np.all(r.U >= 0.01) and np.all(r.U <= 1.0)
    assert np.any(r.U == 0.01)  # the lower ctrlrange bound is active somewhere
    np.testing.assert_array_equal(r.X, dyn.rollout(x0, r.U))
    assert np.degrees(np.abs(r.X[-1, :2] - np.radians([50, 40]))).max() < 1.0
    # the same reach as a site target
    site = ilqg_ld.SiteReachCost(dyn, "hand", ilqg_ld.SiteReachCost(dyn, "hand", [0, 0, 0])
                                 .site_state(np.r_[np.radians([50, 40]), np.zeros(6)])[0])
    r2 = ilqg_ld.solve(ilqg_ld.mujoco_problem(dyn, site, T), x0, r.U,
                       options=ilqg_ld.SolverOptions(warn=False, max_iter=40, line_search="serial"))
    p = site.site_state(r2.X[-1])[0]
    assert np.linalg.norm(p - site.target) < 0.005


def test_pickling_is_refused_clearly(dyn):
    import pickle

    with pytest.raises(TypeError, match="cannot be pickled"):
        pickle.dumps(dyn)


# ------------------------------------------------------------ hold controls
def _rest_forces(model, q, w):
    """(qacc, act_dot, qfrc_actuator) at (q, 0) with activations = controls = w."""
    d = mujoco.MjData(model)
    d.qpos[:] = q
    d.act[:] = w
    d.ctrl[:] = w
    mujoco.mj_forward(model, d)
    return np.array(d.qacc), np.array(d.act_dot), np.array(d.qfrc_actuator)


@pytest.mark.parametrize("q_deg", [(20.0, 90.0), (60.0, 30.0), (-30.0, 20.0), (100.0, 140.0)])
def test_hold_controls_hold_the_posture(dyn, q_deg):
    q = np.radians(q_deg)
    h = dyn.hold_controls(q)
    assert h.feasible and h.u.shape == (dyn.n_u,) and h.act.shape == (dyn.na,)
    assert np.all(h.u >= dyn.u_min) and np.all(h.u <= dyn.u_max)
    np.testing.assert_array_equal(h.act, h.u)  # steady state of the muscle dynamics
    qacc, adot, _ = _rest_forces(dyn.model, q, h.u)
    # the direct check: at rest with these activations and commands nothing moves
    assert np.abs(qacc).max() < 1e-8 and np.abs(adot).max() == 0.0
    assert np.abs(h.residual).max() < 1e-9
    # gravity needs work: not the zero (lower-bound) command
    assert np.any(h.u > dyn.u_min + 1e-3)


def test_hold_controls_are_the_minimum_effort_ones(dyn):
    """KKT of min |u|^2 s.t. G u = f, u in box: u = clip(G^T lam, lo, hi) for some lam, with
    G, f computed here from mj_forward / mj_inverse (an independent reference)."""
    q = np.radians([30.0, 70.0])
    h = dyn.hold_controls(q)
    m = dyn.model
    _, _, b = _rest_forces(m, q, np.zeros(dyn.n_u))
    G = np.stack([_rest_forces(m, q, np.eye(dyn.n_u)[i])[2] - b for i in range(dyn.n_u)], 1)
    free = (h.u > dyn.u_min + 1e-7) & (h.u < dyn.u_max - 1e-7)
    assert free.any()
    lam = np.linalg.lstsq(G[:, free].T, h.u[free], rcond=None)[0]
    np.testing.assert_allclose(np.clip(G.T @ lam, dyn.u_min, dyn.u_max), h.u, atol=1e-6)
    # and no random point of the feasible set is cheaper
    rng = np.random.default_rng(0)
    N = np.linalg.svd(G)[2][G.shape[0]:].T  # null space of G
    for _ in range(200):
        v = h.u + N @ rng.normal(0.0, 0.05, N.shape[1])
        if np.all(v >= dyn.u_min) and np.all(v <= dyn.u_max):
            assert v @ v >= h.u @ h.u - 1e-12


WEAK = open(TOY).read().replace('force="500"', 'force="20"')


def test_hold_controls_of_an_unholdable_posture_come_closest():
    dyn = ilqg_ld.MujocoDynamics(WEAK, DT)
    q = np.radians([0.0, 10.0])  # arm horizontal: the weak shoulder cannot hold it
    h = dyn.hold_controls(q)
    assert not h.feasible and abs(h.residual[0]) > 1.0
    assert np.all(h.u >= dyn.u_min) and np.all(h.u <= dyn.u_max)
    m = dyn.model
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_inverse(m, d)
    need = np.array(d.qfrc_inverse)
    _, _, tau = _rest_forces(m, q, h.u)
    np.testing.assert_allclose(h.residual, need - tau, atol=1e-9)
    rng = np.random.default_rng(1)
    for _ in range(300):  # no command in the box comes closer
        v = rng.uniform(dyn.u_min, dyn.u_max)
        assert np.linalg.norm(need - _rest_forces(m, q, v)[2]) >= np.linalg.norm(h.residual) - 1e-9


def test_hold_controls_refuse_integrator_actuators_and_bad_input(dyn):
    xml = open(TOY).read().replace(
        "</actuator>", '<general name="int" joint="elbow" dyntype="integrator" '
                       'ctrllimited="true" ctrlrange="-1 1"/></actuator>')
    with pytest.raises(ValueError, match="'int' has integrator dynamics"):
        ilqg_ld.MujocoDynamics(xml, DT).hold_controls([0.0, 0.5])
    with pytest.raises(ValueError, match="qpos"):
        dyn.hold_controls([0.0, 0.5, 1.0])
    with pytest.raises(ValueError, match="qpos"):
        dyn.hold_controls([np.nan, 0.5])
