"""KawatoArm (model B): sanity values, passivity, derivatives, input checks.

The sanity values are computed independently of this package from the equations of
Katayama & Kawato (1993) with the parameters of the two presets (Howard's toolbox for
``kawato_howard``, pyarm with Katayama's rest offsets for ``kawato_pyarm``).
"""
from __future__ import annotations

import numpy as np
import pytest

import arm_models
from _derivatives import casadi_jacobians, central_diff

DEG = np.pi / 180.0
Q0 = np.array([45.0, 70.0]) * DEG
Z2 = np.zeros(2)


@pytest.fixture(scope="module")
def arm():
    return arm_models.KawatoArm()


# ------------------------------------- sanity values (kawato_howard, q0, qdot = 0)
def test_inertia_constants_and_mass_matrix(arm):
    # a1, a2, a3 and M(q0) from Howard's I1, I2, m2, l1, s2
    np.testing.assert_allclose(arm.rigid_body.inertia_constants, (0.23610, 0.090720, 0.058800),
                               atol=5e-6)
    np.testing.assert_allclose(arm.mass_matrix(Q0), [[0.298156, 0.089828], [0.089828, 0.058800]],
                               atol=1e-6)


# single muscle at u = 1 at q0, qdot = 0: tension [N], tau [N m], qddot [rad/s^2]
SINGLE = [
    ("SF", 84.92, (3.3966, 0.0), (21.107, -32.244)),
    ("SE", 84.92, (-3.3966, 0.0), (-21.107, 32.244)),
    ("EF", 53.07, (0.0, 1.3269), (-12.596, 41.809)),
    ("EE", 53.07, (0.0, -1.3269), (12.596, -41.809)),
    ("BF", 133.73, (3.7445, 4.6807), (-21.165, 111.937)),
    ("BE", 133.73, (-3.7445, -4.6807), (21.165, -111.937)),
]


@pytest.mark.parametrize("i, row", list(enumerate(SINGLE)))
def test_single_muscle_tension_torque_acceleration(arm, i, row):
    _, tension, tau, qdd = row
    u = np.zeros(6)
    u[i] = 1.0
    T = arm.muscle_tensions(Q0, Z2, u)
    assert T[i] == pytest.approx(tension, abs=0.01)
    np.testing.assert_allclose(np.delete(T, i), 0.0, atol=1e-10)
    np.testing.assert_allclose(arm.joint_torques(Q0, Z2, u), tau, atol=1e-4)
    np.testing.assert_allclose(arm.acceleration(Q0, Z2, u), qdd, atol=1e-3)
    xdot = arm.dynamics(arm.default_state(), u)
    np.testing.assert_allclose(xdot, np.r_[0.0, 0.0, qdd], atol=1e-3)


def test_flexors_flex_extensors_extend(arm):
    # the test of the signed convention: a flexor alone gives a positive torque at its
    # joint(s)
    for i, joints in ((0, [0]), (2, [1]), (4, [0, 1])):
        u = np.zeros(6)
        u[i] = 1.0
        assert np.all(arm.joint_torques(Q0, Z2, u)[joints] > 0)
        u2 = np.zeros(6)
        u2[i + 1] = 1.0
        assert np.all(arm.joint_torques(Q0, Z2, u2)[joints] < 0)
    # and the shoulder flexor actually flexes the shoulder over a short rollout
    u = np.zeros(6)
    u[0] = 1.0
    X = arm.rollout(arm.default_state(), np.tile(u, (10, 1)), 0.01)
    assert X[-1, 0] > Q0[0]


def test_zero_command_zero_torque_and_equilibrium(arm):
    np.testing.assert_array_equal(arm.muscle_tensions(Q0, Z2, np.zeros(6)), np.zeros(6))
    np.testing.assert_array_equal(arm.joint_torques(Q0, Z2, np.zeros(6)), Z2)
    x = arm.default_state()
    np.testing.assert_allclose(arm.step(x, np.zeros(6), 0.01), x, atol=1e-15)


def test_quadratic_in_u_one_third_check(arm):
    # the quadratic term: tau = A11 (k0 r1 u + k r1 u^2) with k = 2 k0, so SF alone at
    # u = 0.5 gives exactly one third of the u = 1 torque
    tau_half = arm.joint_torques(Q0, Z2, [0.5, 0, 0, 0, 0, 0])
    tau_one = arm.joint_torques(Q0, Z2, [1.0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(tau_half, (1.1322, 0.0), atol=1e-4)
    np.testing.assert_allclose(tau_half, tau_one / 3.0, rtol=1e-12, atol=1e-14)


def test_cocontraction_zero_net_torque(arm):
    for level in (0.3, 1.0):
        np.testing.assert_allclose(arm.joint_torques(Q0, Z2, np.full(6, level)), 0.0, atol=1e-12)


def test_joint_stiffness_and_damping(arm):
    # sanity values at u = 0 and u = 1 (all muscles); also check stiffness = -d tau/d q
    # and damping = -d tau/d qdot by FD
    np.testing.assert_allclose(arm.joint_stiffness(np.zeros(6)), [[3.866, 1.589], [1.589, 3.000]],
                               atol=1e-3)
    np.testing.assert_allclose(arm.joint_stiffness(np.ones(6)),
                               [[11.598, 4.768], [4.768, 9.000]], atol=1e-3)
    np.testing.assert_allclose(arm.joint_damping(np.zeros(6)),
                               [[0.2579, 0.1060], [0.1060, 0.2002]], atol=1e-4)
    np.testing.assert_allclose(arm.joint_damping(np.ones(6)),
                               [[0.7734, 0.3179], [0.3179, 0.6001]], atol=1e-4)
    u = np.array([0.2, 0.7, 0.1, 0.4, 0.9, 0.3])
    eps = 1e-6
    K_fd = -np.stack([(arm.joint_torques(Q0 + eps * e, Z2, u) - arm.joint_torques(Q0 - eps * e, Z2, u))
                      / (2 * eps) for e in np.eye(2)], -1)
    D_fd = -np.stack([(arm.joint_torques(Q0, eps * e, u) - arm.joint_torques(Q0, -eps * e, u))
                      / (2 * eps) for e in np.eye(2)], -1)
    np.testing.assert_allclose(arm.joint_stiffness(u), K_fd, rtol=1e-7)
    np.testing.assert_allclose(arm.joint_damping(u), D_fd, rtol=1e-7)


def test_hand_at_standard_posture(arm):
    np.testing.assert_allclose(arm.hand_position(Q0), (0.08535, 0.48402), atol=1e-5)
    np.testing.assert_allclose(arm.hand_jacobian(Q0), [[-0.48402, -0.27189], [0.08535, -0.12679]],
                               atol=1e-5)
    pyarm = arm_models.KawatoArm("kawato_pyarm")
    np.testing.assert_allclose(pyarm.hand_position(Q0), (0.06422, 0.52934), atol=1e-5)


def test_soft_arm_static_deflection(arm):
    # the relaxed arm is soft: a 2 N hand force perpendicular to the default reach deflects
    # it by centimetres (linearised statics K dq = J^T F, dp = J dq); the settled nonlinear
    # rollout must agree with the linearisation for a small force.
    q_t = np.array([80.0, 40.0]) * DEG
    p0 = arm.hand_position(Q0)
    J = arm.hand_jacobian(Q0)
    K = arm.joint_stiffness(np.zeros(6))
    e_perp = arm_models.ConstantField.perpendicular(1.0, p0, arm.hand_position(q_t)).direction
    np.testing.assert_allclose(J.T @ e_perp, (0.0958, 0.2167), atol=1e-4)  # per N along e_perp
    dq2 = np.linalg.solve(K, J.T @ (2.0 * e_perp))
    assert 0.02 < np.linalg.norm(J @ dq2) < 0.05
    small = arm_models.ConstantField(0.1, e_perp)
    X = arm_models.KawatoArm(integrator="rk4").rollout(arm.default_state(), np.zeros((800, 6)),
                                                       0.01, field=small)
    np.testing.assert_allclose(X[-1, 2:], 0.0, atol=1e-4)  # settled
    np.testing.assert_allclose(arm.hand_position(X[-1, :2]) - p0, J @ (dq2 / 20.0), rtol=0.05)


def test_maximal_static_hand_force_along_e_perp(arm):
    # sanity value: the largest static hand force model B can exert at q0 along e_perp is
    # about 33 N.
    # Each muscle's torque is convex in its u, so the maximum over [0, 1]^6 is at a vertex.
    p0, pt = arm.hand_position(Q0), arm.hand_position(np.array([80.0, 40.0]) * DEG)
    e_perp = arm_models.ConstantField.perpendicular(1.0, p0, pt).direction
    vertices = np.array(np.meshgrid(*[[0.0, 1.0]] * 6)).reshape(6, -1).T  # (64, 6)
    tau = arm.joint_torques(Q0, Z2, vertices)
    F = np.linalg.solve(arm.hand_jacobian(Q0).T, tau.T).T  # hand force with tau = J^T F
    assert (F @ e_perp).max() == pytest.approx(33.0, abs=0.5)


# ------------------------------------------ Katayama's rest offsets (kawato_pyarm)
def test_pyarm_preset_resting_tensions_and_strength():
    arm = arm_models.KawatoArm("kawato_pyarm")
    assert arm.params.l2 == 0.35 and arm.params.rest_offset_mode == "explicit"
    np.testing.assert_array_equal(arm.params.delta, arm_models.KATAYAMA_REST_OFFSETS)
    np.testing.assert_allclose(arm.muscle_tensions(Q0, Z2, np.zeros(6)),
                               (48.1, 48.1, 21.2, 21.2, 63.4, 63.4), atol=0.05)
    np.testing.assert_allclose(arm.joint_torques(Q0, Z2, np.zeros(6)), 0.0, atol=2e-4)
    taus = arm.joint_torques(Q0, Z2, np.eye(6))
    np.testing.assert_allclose(taus[0], (7.246, 0.0), atol=2e-3)
    np.testing.assert_allclose(taus[2], (0.0, 2.388), atol=2e-3)
    np.testing.assert_allclose(taus[4], (7.295, 9.118), atol=2e-3)


def test_zero_pretension_offsets_equal_A_q0(arm):
    np.testing.assert_allclose(arm.params.delta * 100,
                               (3.1416, -3.1416, 3.0543, -3.0543, 6.4752, -6.4752), atol=1e-4)
    assert arm.params.rest_offset_mode == "zero_pretension"


def test_clip_tension_option():
    arm = arm_models.KawatoArm(arm_models.KawatoParams(clip_tension=True))
    q = Q0 + np.array([0.3, 0.2])  # flexors slack: unclipped they would push
    T_free = arm_models.KawatoArm().muscle_tensions(q, Z2, np.zeros(6))
    T = arm.muscle_tensions(q, Z2, np.zeros(6))
    assert np.any(T_free < 0)
    np.testing.assert_allclose(T, np.maximum(T_free, 0.0))


# ---------------------------------------------------------------- passivity
def test_energy_rate_is_minus_damping_power(arm):
    # continuous time: dE/dt = grad E . f(x, 0) = -qdot^T A^T diag(b0) A qdot <= 0 (exact)
    rng = np.random.default_rng(0)
    X = np.c_[rng.uniform(-0.5, 1.5, (20, 2)), rng.normal(0, 2, (20, 2))]
    f = arm.dynamics(X, np.zeros(6))
    eps = 1e-6
    dE = (arm.mechanical_energy(X + eps * f) - arm.mechanical_energy(X - eps * f)) / (2 * eps)
    D = arm.joint_damping(np.zeros(6))
    expected = -np.einsum("ni,ij,nj->n", X[:, 2:], D, X[:, 2:])
    np.testing.assert_allclose(dE, expected, rtol=1e-5, atol=1e-9)
    assert np.all(dE <= 0)


@pytest.mark.parametrize("integrator", ["rk4", "semi_implicit"])
@pytest.mark.parametrize("params", [
    arm_models.KawatoParams(),
    arm_models.KawatoParams.kawato_pyarm(),  # pretensioned springs: same potential form
    arm_models.KawatoParams(clip_tension=True),  # one-sided springs: clipped potential
])
def test_passive_rollout_energy_never_increases(integrator, params):
    # u = 0, no field, 5 s from a fast, far-from-rest state; the muscle springs' energy is
    # included, so this tests the whole passive plant, not only the rigid body
    arm = arm_models.KawatoArm(params, integrator=integrator)
    X = arm.rollout(np.array([0.3, 1.8, 2.0, -3.0]), np.zeros((500, 6)), 0.01)
    E = arm.mechanical_energy(X)
    assert np.all(np.diff(E) <= 1e-12 * E[0])
    E_rest = arm.mechanical_energy(arm.default_state())  # > 0 with pretensioned springs
    assert E[-1] - E_rest < 0.05 * (E[0] - E_rest)


def test_explicit_euler_energy_error_is_second_order():
    # explicit Euler (the planning discretisation) is not energy-monotone: each step adds
    # O(dt^2) energy, which the muscle damping removes only at larger amplitude. Test it
    # honestly: overall dissipative, and the worst per-step gain shrinks like dt^2.
    gains = []
    for dt in (0.01, 0.001):
        arm = arm_models.KawatoArm(integrator="euler")
        X = arm.rollout(np.array([0.3, 1.8, 2.0, -3.0]), np.zeros((int(3 / dt), 6)), dt)
        E = arm.mechanical_energy(X)
        assert E[-1] < 0.05 * E[0]
        gains.append(np.diff(E).max())
    assert gains[1] < gains[0] / 50.0  # dt / 10 -> gain / 100 for a second-order error


# ---------------------------------------------------------------- derivatives
@pytest.mark.parametrize("integrator, substeps", [("euler", 1), ("semi_implicit", 2), ("rk4", 1)])
@pytest.mark.parametrize("field", [None, arm_models.CurlField(scale=0.3),
                                   arm_models.ConstantField(2.0, 1.0)])
def test_casadi_step_jacobians_match_central_differences(integrator, substeps, field):
    arm = arm_models.KawatoArm(integrator=integrator, substeps=substeps)
    x = np.array([0.9, 1.1, 0.7, -1.2])
    u = np.array([0.2, 0.7, 0.1, 0.4, 0.9, 0.3])
    f = arm.casadi_dynamics(0.01, field=field)
    np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), arm.step(x, u, 0.01, field), atol=1e-14)
    A, B = casadi_jacobians(f, 4, 6, x, u)
    A_fd, B_fd = central_diff(lambda x_, u_: arm.step(x_, u_, 0.01, field), x, u)
    np.testing.assert_allclose(A, A_fd, atol=1e-7)
    np.testing.assert_allclose(B, B_fd, atol=1e-7)


def test_casadi_continuous_matches_dynamics_and_fd(arm):
    x = np.array([0.4, 1.6, -0.5, 0.8])
    u = np.array([0.6, 0.1, 0.5, 0.5, 0.2, 0.8])
    field = arm_models.CurlField(scale=0.2)
    f = arm.casadi_continuous(field=field)
    np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), arm.dynamics(x, u, field), atol=1e-12)
    A, B = casadi_jacobians(f, 4, 6, x, u)
    A_fd, B_fd = central_diff(lambda x_, u_: arm.dynamics(x_, u_, field), x, u)
    np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-5)


def test_batched_equals_per_sample(arm):
    rng = np.random.default_rng(1)
    X = np.c_[rng.uniform(0, 1.5, (3, 5, 2)), rng.normal(0, 1, (3, 5, 2))]
    U = rng.uniform(0, 1, (3, 5, 6))
    field = arm_models.CurlField(scale=0.25)
    Xd = arm.dynamics(X, U, field)
    Xn = arm.step(X, U, 0.01, field)
    assert Xd.shape == Xn.shape == (3, 5, 4)
    for i in range(3):
        for j in range(5):
            np.testing.assert_allclose(Xd[i, j], arm.dynamics(X[i, j], U[i, j], field), rtol=1e-13)
            np.testing.assert_allclose(Xn[i, j], arm.step(X[i, j], U[i, j], 0.01, field),
                                       rtol=1e-13)
    # broadcasting one state against many controls
    Xb = arm.dynamics(X[0, 0], U[0])
    np.testing.assert_allclose(Xb, arm.dynamics(np.broadcast_to(X[0, 0], (5, 4)), U[0]))


def test_substeps_and_integrators_converge(arm):
    # every scheme converges to the same flow; RK4 at 10 ms is far closer than Euler
    x = np.array([0.9, 1.1, 0.7, -1.2])
    u = np.array([0.2, 0.7, 0.1, 0.4, 0.9, 0.3])
    ref = arm_models.KawatoArm(integrator="rk4", substeps=50).step(x, u, 0.01)
    err = {i: np.abs(arm_models.KawatoArm(integrator=i).step(x, u, 0.01) - ref).max()
           for i in ("euler", "semi_implicit", "rk4")}
    err_sub = np.abs(arm_models.KawatoArm(substeps=10).step(x, u, 0.01) - ref).max()
    assert err["rk4"] < 1e-3 * err["euler"]
    assert err_sub < 0.2 * err["euler"]


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nonfinite_state_or_control_rejected(arm, bad):
    x = arm.default_state()
    with pytest.raises(ValueError, match="X contains 1 non-finite"):
        arm.step(np.r_[x[:3], bad], np.zeros(6), 0.01)
    with pytest.raises(ValueError, match="U contains 1 non-finite"):
        arm.dynamics(x, np.r_[np.zeros(5), bad])


def test_wrong_shapes_and_arguments_rejected(arm):
    x = arm.default_state()
    with pytest.raises(ValueError, match="trailing dimension of X must be 4"):
        arm.step(np.zeros(10), np.zeros(6), 0.01)
    with pytest.raises(ValueError, match="trailing dimension of U must be 6"):
        arm.step(x, np.zeros(5), 0.01)
    with pytest.raises(ValueError, match="do not broadcast"):
        arm.dynamics(np.zeros((3, 4)), np.zeros((2, 6)))
    with pytest.raises(ValueError, match="dt must be >"):
        arm.step(x, np.zeros(6), 0.0)
    with pytest.raises(TypeError, match="field must be None or an arm_models.Field"):
        arm.step(x, np.zeros(6), 0.01, field=lambda p, v, t: p)
    with pytest.raises(ValueError, match="integrator must be one of"):
        arm_models.KawatoArm(integrator="euler2")
    with pytest.raises(TypeError, match="params must be KawatoParams"):
        arm_models.KawatoArm(params=3)
    with pytest.raises(ValueError, match="preset must be one of"):
        arm_models.KawatoArm("howard")
    with pytest.raises(ValueError, match="KawatoParams.l2 must be > 0"):
        arm_models.KawatoParams(l2=-0.3)
    with pytest.raises(TypeError, match="KawatoParams.l2 must be a real number"):
        arm_models.KawatoParams(l2=True)
    with pytest.raises(ValueError, match="KawatoParams.motor_noise must be >= 0"):
        arm_models.KawatoParams(motor_noise=-0.1)
    with pytest.raises(ValueError, match=r"KawatoParams.moment_arms must have shape \(6, 2\)"):
        arm_models.KawatoParams(moment_arms=((0.04, 0.0),))


def test_controls_outside_bounds_clip_or_raise():
    u = np.array([1.5, -0.2, 0.3, 0.3, 0.3, 0.3])
    clip = arm_models.KawatoArm()
    x = clip.default_state()
    np.testing.assert_array_equal(clip.step(x, u, 0.01), clip.step(x, np.clip(u, 0, 1), 0.01))
    strict = arm_models.KawatoArm(control_bounds="raise")
    with pytest.raises(ValueError, match=r"U must lie in \[0, 1\]"):
        strict.step(x, u, 0.01)


def test_unstable_step_raises_instead_of_nan():
    # a huge dt makes Euler blow up; the plant must say so rather than return inf/NaN
    arm = arm_models.KawatoArm()
    x = np.array([0.3, 1.8, 40.0, -40.0])
    with pytest.raises(FloatingPointError, match="non-finite state"):
        arm.rollout(x, np.zeros((400, 6)), 5.0)


def test_params_are_immutable_and_recorded(arm):
    with pytest.raises(AttributeError):
        arm.params.l2 = 0.35  # type: ignore[misc]
    cfg = arm.config()
    assert cfg["plant"] == "kawato" and cfg["params"]["preset"] == "kawato_howard"
    assert cfg["integrator"] == "euler" and cfg["params"]["rest_offsets"] is None
    assert arm.params.replace(l2=0.35).l2 == 0.35


def test_make_plant_and_protocol():
    arm = arm_models.make_plant("kawato", params="kawato_pyarm", integrator="rk4")
    assert isinstance(arm, arm_models.Plant)
    assert (arm.n_q, arm.n_x, arm.n_u, arm.n_act) == (2, 4, 6, 0)
    np.testing.assert_array_equal(arm.u_min, np.zeros(6))
    np.testing.assert_array_equal(arm.u_max, np.ones(6))
    np.testing.assert_allclose(arm.default_state([0.1, 0.2]), [0.1, 0.2, 0, 0])


def test_motor_noise_is_seeded_and_bounded():
    arm = arm_models.KawatoArm(arm_models.KawatoParams(motor_noise=0.5))
    U = np.full((100, 6), 0.6)
    a = arm.apply_motor_noise(U, np.random.default_rng(3))
    b = arm.apply_motor_noise(U, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert a.min() >= 0 and a.max() <= 1 and a.std() > 0.1
    np.testing.assert_array_equal(arm_models.KawatoArm().apply_motor_noise(U, None), U)


def test_docstring_examples_run():
    # the Examples sections of the arm modules are executable documentation
    import doctest
    import importlib

    for name in ("arm_models._kawato", "arm_models._todorov_li", "arm_models._analytic",
                 "arm_models._fields", "scenarios.plotting._arm"):
        result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
        assert result.failed == 0, name
        assert result.attempted > 0 or name == "arm_models._todorov_li", name


def test_casadi_step_plugs_into_problem_from_casadi():
    # the contract with the solver: Problem.from_casadi on casadi_dynamics gives exact
    # trajectory Jacobians equal to central differences of step, and the same rollout
    import casadi as ca

    import ilqg_ld

    arm = arm_models.KawatoArm()
    dt, T = 0.01, 8
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 6)
    running = ca.Function("l", [x, u], [0.1 * ca.sumsqr(u) * dt])
    final = ca.Function("lf", [x], [ca.sumsqr(x)])
    field = arm_models.CurlField(scale=0.2)
    problem = ilqg_ld.Problem.from_casadi(arm.casadi_dynamics(dt, field=field), running, final, T,
                                          u_min=arm.u_min, u_max=arm.u_max, dt=dt)
    U = np.random.default_rng(5).uniform(0.1, 0.9, (T, 6))
    X = arm.rollout(arm.default_state(), U, dt, field=field)
    A, B = problem.linearize(X, U)
    assert A.shape == (T, 4, 4) and B.shape == (T, 4, 6)
    for k in (0, T - 1):
        A_fd, B_fd = central_diff(lambda x_, u_: arm.step(x_, u_, dt, field), X[k], U[k])
        np.testing.assert_allclose(A[k], A_fd, atol=1e-7)
        np.testing.assert_allclose(B[k], B_fd, atol=1e-7)


@pytest.mark.parametrize("integrator, substeps, c", [("euler", 1, 0.0), ("euler", 4, 0.375),
                                                     ("semi_implicit", 1, 1.0),
                                                     ("semi_implicit", 2, 0.75), ("rk4", 1, 0.5)])
def test_position_weight_describes_the_step(integrator, substeps, c):
    """q+ = q + dt qdot + c dt^2 qddot_step, with qddot_step = (qdot+ - qdot) / dt."""
    arm = arm_models.KawatoArm(integrator=integrator, substeps=substeps)
    assert arm.position_weight(0.01) == pytest.approx(c)
    x = np.array([0.8, 1.2, 1.5, -2.0])
    u = np.array([0.6, 0.1, 0.2, 0.7, 0.3, 0.4])
    dt = 1e-3  # short enough that the acceleration is nearly constant over the step
    xn = arm.step(x, u, dt)
    ratio = (xn[:2] - x[:2] - dt * x[2:]) / (dt * (xn[2:] - x[2:]))
    np.testing.assert_allclose(ratio, c, atol=2e-2)
