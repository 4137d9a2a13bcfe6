"""TodorovLiArm (model A): sanity values, geometry consistency, activation dynamics,
passivity, derivatives and input checks.

The sanity values (a = 1, v = 0, canonical muscle order) are computed independently of
this package from the Li & Todorov (2004) / Li (2006) muscle model with the
``todorov_li`` preset's geometry (Van Wouwe's SOC_Paper fits) and FLV constants.
"""
from __future__ import annotations

import numpy as np
import pytest

import arm_models
from _derivatives import casadi_jacobians, central_diff

DEG = np.pi / 180.0
Q_4590 = np.array([45.0, 90.0]) * DEG
Q0 = np.array([45.0, 70.0]) * DEG
Z2 = np.zeros(2)


@pytest.fixture(scope="module")
def arm():
    return arm_models.TodorovLiArm()


# ---------------------------------------------- sanity values (a = 1, v = 0)
def test_lengths_at_range_ends(arm):
    np.testing.assert_allclose(arm.muscle_lengths(Z2), (1.2, 0.7, 1.1, 0.8, 1.1, 0.85), atol=1e-12)
    np.testing.assert_allclose(arm.muscle_lengths(np.full(2, np.pi)),
                               (0.7, 1.1, 0.6, 1.25, 0.6, 1.2), atol=2e-5)


def test_geometry_at_45_90(arm):
    np.testing.assert_allclose(arm.muscle_lengths(Q_4590),
                               (1.0928, 0.8000, 0.8594, 1.0250, 0.9304, 0.9691), atol=1e-4)
    np.testing.assert_allclose(arm.moment_arms(Q_4590),
                               [[0.0394, 0], [-0.042, 0], [0, 0.0409], [0, -0.019],
                                [0.0291, 0.0419], [-0.039, -0.022]], atol=1e-4)


def test_isometric_forces_and_torques(arm):
    ones = np.ones(6)
    np.testing.assert_allclose(arm.muscle_forces(Q_4590, Z2, ones),
                               (431.5, 51.1, 132.8, 242.2, 59.2, 142.7), atol=0.06)
    np.testing.assert_allclose(arm.muscle_forces(Q0, Z2, ones),
                               (431.5, 51.1, 214.0, 204.8, 70.5, 134.1), atol=0.06)
    expected = [(16.990, 0), (-2.147, 0), (0, 5.425), (0, -4.603), (1.724, 2.478), (-5.566, -3.140)]
    np.testing.assert_allclose(arm.joint_torques(Q_4590, Z2, np.eye(6)), expected, atol=1e-3)


def test_flv_curve_values(arm):
    c = arm.tension_curves([1.0, 0.5, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0, 0.6],
                           [0.0, 0.0, -1.0, 1.0, 0.0])
    np.testing.assert_allclose(c["A"][:2], (0.5050, 0.1503), atol=1e-4)
    np.testing.assert_allclose(c["F_L"][:4], 1.0, atol=1e-12)
    np.testing.assert_allclose(c["F_V"][2:4], (0.5136, 1.3580), atol=1e-4)
    np.testing.assert_allclose(c["F_P"][0], -1.49e-4, rtol=1e-2)
    np.testing.assert_allclose(c["F_P"][4], -0.2639, atol=1e-4)
    np.testing.assert_allclose(c["T"], c["A"] * (c["F_L"] * c["F_V"] + c["F_P"]))


def test_force_velocity_shape(arm):
    # F_V: 1 at v = 0, continuous, zero at v = vmax (-5.72 L0/s), increasing in v
    v = np.linspace(-5.72, 3.0, 200)
    fv = arm.tension_curves(np.ones_like(v), np.ones_like(v), v)["F_V"]
    assert fv[0] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(fv) > 0)
    left = arm.tension_curves(1.0, 1.0, -1e-9)["F_V"]
    right = arm.tension_curves(1.0, 1.0, 1e-9)["F_V"]
    assert left == pytest.approx(1.0, abs=1e-8) and right == pytest.approx(1.0, abs=1e-8)


def test_moment_arms_are_length_gradients(arm):
    # consistency of the two tables: d_ij = (1 / mult_i) d l_i / d q_j, and v = dl/dt
    rng = np.random.default_rng(0)
    mult = np.asarray(arm.params.length_mult)
    eps = 1e-6
    for q in rng.uniform(0.2, 2.8, (4, 2)):
        G = np.stack([(arm.muscle_lengths(q + eps * e) - arm.muscle_lengths(q - eps * e)) / (2 * eps)
                      for e in np.eye(2)], -1)
        np.testing.assert_allclose(G / mult[:, None], arm.moment_arms(q), atol=1e-8)
        qd = rng.normal(size=2)
        v_fd = (arm.muscle_lengths(q + eps * qd) - arm.muscle_lengths(q - eps * qd)) / (2 * eps)
        np.testing.assert_allclose(arm.muscle_velocities(q, qd), v_fd, atol=1e-8)


def test_flexion_shortens_flexors(arm):
    # positive (flexing) joint velocity shortens flexors (v < 0) and lengthens extensors
    v = arm.muscle_velocities(Q0, [1.0, 1.0])
    assert np.all(v[[0, 2, 4]] < 0) and np.all(v[[1, 3, 5]] > 0)


def test_zero_activation_zero_force(arm):
    np.testing.assert_allclose(arm.muscle_forces(Q0, [0.5, -0.3], np.zeros(6)), 0.0, atol=1e-20)


def test_m2_variant_and_fp_sign_option():
    thesis = arm_models.TodorovLiArm("li_thesis")
    assert thesis.params.m2 == 1.1
    flipped = arm_models.TodorovLiArm(arm_models.TodorovLiParams(fp_sign=-1))
    c = flipped.tension_curves(1.0, 0.6, 0.0)
    assert c["F_P"] == pytest.approx(+0.2639, abs=1e-4)
    with pytest.raises(ValueError, match="fp_sign"):
        arm_models.TodorovLiParams(fp_sign=0)


# ---------------------------------------------------------------- activation dynamics
def test_activation_time_constants(arm):
    # adot = (u - a)/t: t = t_act (u = 1 > a), t_deact when relaxing, blended for 0 < u < 1
    a = np.array([0.0, 1.0, 0.2, 0.2, 0.5, 0.5])
    u = np.array([1.0, 0.0, 0.6, 0.1, 0.5, 0.0])
    t_blend = 0.066 + 0.6 * (0.050 - 0.066)
    expected = [1 / 0.050, -1 / 0.066, 0.4 / t_blend, -0.1 / 0.066, 0.0, -0.5 / 0.066]
    np.testing.assert_allclose(arm.activation_derivative(a, u), expected, rtol=1e-12)
    single = arm_models.TodorovLiArm(arm_models.TodorovLiParams(activation_model="single"))
    np.testing.assert_allclose(single.activation_derivative(a, u), (u - a) / 0.040, rtol=1e-12)


def test_activation_step_response(arm):
    # Euler at dt = 1 ms from rest with u = 1: after 50 ms ~ 1 - exp(-1), and a stays in [0, 1]
    fine = arm_models.TodorovLiArm(substeps=10)
    a = np.zeros(6)
    for _ in range(5):
        a = fine.activation_step(a, np.ones(6), 0.01)
    assert a[0] == pytest.approx(1 - np.exp(-1), abs=0.01)
    U = np.r_[np.tile([1, 0, 1, 0, 0.5, 0], (15, 1)), np.tile([0, 1, 0, 1, 0, 0.5], (15, 1))]
    X = arm.rollout(arm.default_state(), U, 0.01)
    assert X[:, 4:].min() >= 0 and X[:, 4:].max() <= 1
    assert X[15, 4] > 0.9 and X[-1, 4] < 0.25  # SF on for 150 ms, then off for 150 ms


def test_state_outside_length_map_domain_raises(arm):
    # an unconstrained arm can spin past the fitted range; lengths <= 0 must not become NaN
    x = arm.default_state([9.0, 1.5])
    with pytest.raises(ValueError, match="outside the Todorov-Li muscle model's domain"):
        arm.step(x, np.zeros(6), 0.01)


@pytest.mark.parametrize("integrator, substeps", [("euler", 1), ("rk4", 2), ("semi_implicit", 3)])
def test_activation_step_is_the_a_block_of_step(integrator, substeps):
    arm = arm_models.TodorovLiArm(integrator=integrator, substeps=substeps)
    x = np.r_[0.6, 1.4, 0.3, -0.8, np.linspace(0.05, 0.9, 6)]
    u = np.array([0.9, 0.0, 0.5, 0.5, 0.1, 1.0])
    np.testing.assert_allclose(arm.activation_step(x[4:], u, 0.01), arm.step(x, u, 0.01)[4:],
                               rtol=1e-14)


def test_acceleration_is_the_qdd_block_of_dynamics(arm):
    x = np.r_[0.6, 1.4, 0.3, -0.8, np.linspace(0.05, 0.9, 6)]
    f = arm_models.CurlField(scale=0.3)
    xd = arm.dynamics(x, np.full(6, 0.4), field=f, t=0.2)
    np.testing.assert_allclose(arm.acceleration(x[:2], x[2:4], x[4:], field=f, t=0.2), xd[2:4])
    np.testing.assert_allclose(xd[:2], x[2:4])
    # torque depends on the activation state, not on the command
    np.testing.assert_allclose(arm.dynamics(x, np.zeros(6))[2:4], xd[2:4] - (
        arm.dynamics(x, np.full(6, 0.4), field=f)[2:4] - arm.dynamics(x, np.full(6, 0.4))[2:4]))


# ---------------------------------------------------------------- passivity
def test_passive_rollout_energy_never_increases():
    # u = 0, a = 0: every muscle force (F_P included) is scaled by A(0, l) = 0, so only the
    # joint friction B acts and the kinetic energy must decay; RK4 keeps it monotone
    arm = arm_models.TodorovLiArm(integrator="rk4")
    x0 = arm.default_state([0.8, 1.5])
    x0[2:4] = [3.0, -4.0]
    X = arm.rollout(x0, np.zeros((500, 6)), 0.01)
    E = arm.mechanical_energy(X)
    assert np.all(np.diff(E) <= 1e-12 * E[0])
    assert E[-1] < 0.5 * E[0]
    np.testing.assert_array_equal(X[:, 4:], 0.0)
    # continuous time: dE/dt = -qdot^T B qdot exactly
    f = arm.dynamics(X[::50], np.zeros(6))
    eps = 1e-6
    dE = (arm.mechanical_energy(X[::50] + eps * f) - arm.mechanical_energy(X[::50] - eps * f)) / (2 * eps)
    B = np.asarray(arm.params.B)
    qd = X[::50, 2:4]
    np.testing.assert_allclose(dE, -np.einsum("ni,ij,nj->n", qd, B, qd), rtol=1e-5, atol=1e-10)


def test_explicit_euler_passive_energy():
    # explicit Euler adds O(dt^2) energy per step; for this arm the joint friction B removes
    # more (O(dt) qdot^T B qdot), so even the planning discretisation is dissipative here
    for dt in (0.01, 0.001):
        arm = arm_models.TodorovLiArm()
        x0 = arm.default_state([0.8, 1.5])
        x0[2:4] = [3.0, -4.0]
        E = arm.mechanical_energy(arm.rollout(x0, np.zeros((int(2 / dt), 6)), dt))
        assert np.all(np.diff(E) < 0)
        assert E[-1] < 0.5 * E[0]


# ---------------------------------------------------------------- derivatives
@pytest.mark.parametrize("integrator, model", [("euler", "asymmetric"), ("rk4", "single"),
                                               ("semi_implicit", "asymmetric")])
@pytest.mark.parametrize("field", [None, arm_models.CurlField(scale=0.3)])
def test_casadi_step_jacobians_match_central_differences(integrator, model, field):
    arm = arm_models.TodorovLiArm(arm_models.TodorovLiParams(activation_model=model),
                                  integrator=integrator)
    x = np.r_[0.7, 1.3, 0.6, -0.9, 0.1, 0.8, 0.3, 0.5, 0.6, 0.2]
    u = np.array([0.5, 0.3, 0.7, 0.1, 0.9, 0.6])  # u != a everywhere: no switching kink
    f = arm.casadi_dynamics(0.01, field=field)
    np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), arm.step(x, u, 0.01, field), atol=1e-13)
    A, B = casadi_jacobians(f, 10, 6, x, u)
    A_fd, B_fd = central_diff(lambda x_, u_: arm.step(x_, u_, 0.01, field), x, u)
    np.testing.assert_allclose(A, A_fd, atol=2e-6)
    np.testing.assert_allclose(B, B_fd, atol=2e-6)


def test_casadi_continuous_and_jacobian_at_zero_activation(arm):
    # a = 0 is the resting state; derivatives there must be finite and match FD (one-sided
    # in a, since A(a, l) is flat at a = 0)
    x = arm.default_state([0.7, 1.3])
    x[2:4] = [0.4, -0.2]
    u = np.full(6, 0.3)
    f = arm.casadi_continuous()
    np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), arm.dynamics(x, u), atol=1e-12)
    A, B = casadi_jacobians(f, 10, 6, x, u)
    assert np.all(np.isfinite(A)) and np.all(np.isfinite(B))
    np.testing.assert_allclose(A[2:4, 4:], 0.0, atol=1e-9)  # dA/da = 0 at a = 0 (N_f > 1)


def test_batched_equals_per_sample(arm):
    rng = np.random.default_rng(1)
    X = np.c_[rng.uniform(0.3, 2.5, (4, 3, 2)), rng.normal(0, 1, (4, 3, 2)),
              rng.uniform(0, 1, (4, 3, 6))]
    U = rng.uniform(0, 1, (4, 3, 6))
    f = arm_models.ConstantField(1.5, 0.3)
    Xn = arm.step(X, U, 0.01, f)
    assert Xn.shape == (4, 3, 10)
    for i in range(4):
        for j in range(3):
            np.testing.assert_allclose(Xn[i, j], arm.step(X[i, j], U[i, j], 0.01, f), rtol=1e-13)


# ---------------------------------------------------------------- bad input
def test_bad_input(arm):
    x = arm.default_state()
    with pytest.raises(ValueError, match="trailing dimension of X must be 10"):
        arm.step(np.zeros(4), np.zeros(6), 0.01)
    with pytest.raises(ValueError, match="X contains 1 non-finite"):
        arm.step(np.r_[x[:9], np.nan], np.zeros(6), 0.01)
    with pytest.raises(ValueError, match="U contains 1 non-finite"):
        arm.step(x, np.r_[np.zeros(5), np.inf], 0.01)
    with pytest.raises(ValueError, match="trailing dimension of a must be 6"):
        arm.acceleration(Q0, Z2, np.zeros(5))
    with pytest.raises(ValueError, match="l must be > 0"):
        arm.tension_curves(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="activation_model must be one of"):
        arm_models.TodorovLiParams(activation_model="double")
    with pytest.raises(ValueError, match="TodorovLiParams.t_act must be >"):
        arm_models.TodorovLiParams(t_act=0.0)
    strict = arm_models.TodorovLiArm(control_bounds="raise")
    with pytest.raises(ValueError, match=r"U must lie in \[0, 1\]"):
        strict.step(x, np.full(6, 1.2), 0.01)
    np.testing.assert_array_equal(arm.step(x, np.full(6, 1.2), 0.01), arm.step(x, np.ones(6), 0.01))


def test_protocol_and_config(arm):
    assert isinstance(arm, arm_models.Plant)
    assert (arm.n_q, arm.n_x, arm.n_u, arm.n_act) == (2, 10, 6, 6)
    assert arm_models.make_plant("todorov_li").name == "todorov-li"
    cfg = arm.config()
    assert cfg["params"]["m2"] == 1.0 and cfg["params"]["fp_sign"] == 1
    np.testing.assert_allclose(arm.default_state(), np.r_[Q0, np.zeros(8)])


@pytest.mark.parametrize("integrator, substeps", [("euler", 1), ("euler", 3), ("semi_implicit", 2),
                                                  ("rk4", 1)])
def test_force_activation_averages_the_step_activations(integrator, substeps):
    arm = arm_models.TodorovLiArm(integrator=integrator, substeps=substeps)
    rng = np.random.default_rng(8)
    a = rng.uniform(0.05, 0.9, (20, 6))
    u = rng.uniform(0, 1, (20, 6))
    dt = 0.01
    got = arm.force_activation(a, u, dt)
    if integrator == "rk4":
        # the activation's mean over the step, a + dt/2 adot, to O(dt^2)
        ref = a + 0.5 * dt * arm.activation_derivative(a, u)
        assert np.max(np.abs(got - ref)) < 0.1 * np.max(np.abs(ref - a))
    else:
        # each substep's force sees the activation at the substep's start
        h, ai, ref = dt / substeps, a, np.zeros_like(a)
        for _ in range(substeps):
            ref += ai / substeps
            ai = arm_models.TodorovLiArm(integrator=integrator).activation_step(ai, u, h)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
    if (integrator, substeps) == ("euler", 1):
        np.testing.assert_array_equal(got, a)
