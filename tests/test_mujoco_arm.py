"""MujocoArm: the MJCF plant against the analytic rigid body, MuJoCo itself and physics."""
from __future__ import annotations

import copy
import json
import math
import pickle
from importlib import resources

import numpy as np
import pytest

import arm_models

import mujoco  # a hard dependency: an import failure must fail, not skip

DEG = math.pi / 180.0
DT = 0.01


@pytest.fixture(scope="module")
def arm():
    return arm_models.MujocoArm()


@pytest.fixture(scope="module")
def kawato():
    return arm_models.KawatoArm()


def random_states(rng, n, act=(0.0, 1.0)):
    """States inside the joint limits (-30..140, 0..160 deg) with margin."""
    q = rng.uniform([-10 * DEG, 20 * DEG], [120 * DEG, 140 * DEG], (n, 2))
    qd = rng.normal(0.0, 2.0, (n, 2))
    a = rng.uniform(*act, (n, 6))
    return np.concatenate([q, qd, a], axis=1)


def full_inertia(model, data):
    """Dense joint-space inertia; mj_fullM's signature changed in MuJoCo 4."""
    M = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, M)
    except TypeError:
        mujoco.mj_fullM(model, M, data.qM)
    return M


# ---------------------------------------------------------------- loading
def test_loads_on_installed_mujoco_with_explicit_lengthranges(arm):
    m = arm.model
    assert (m.nq, m.nv, m.nu, m.na) == (2, 2, 6, 6)
    assert arm.n_x == 10 and arm.n_act == 6 and arm.n_u == 6
    # explicit lengthrange = tendon length over the joint box, no MuJoCo computation
    p = arm.params
    corners = np.array([[a, b] for a in (p.q_min[0], p.q_max[0]) for b in (p.q_min[1], p.q_max[1])])
    lengths = corners @ (-np.asarray(p.kawato.moment_arms)).T  # (4, 6)
    np.testing.assert_allclose(m.actuator_lengthrange[:, 0], lengths.min(0), atol=1e-15)
    np.testing.assert_allclose(m.actuator_lengthrange[:, 1], lengths.max(0), atol=1e-15)
    assert np.all(m.actuator_dyntype == int(mujoco.mjtDyn.mjDYN_MUSCLE))
    assert np.all(m.actuator_gaintype == int(mujoco.mjtGain.mjGAIN_MUSCLE))
    np.testing.assert_array_equal(m.actuator_ctrlrange, np.tile([0.0, 1.0], (6, 1)))
    np.testing.assert_allclose(np.rad2deg(m.jnt_range), [[-30, 140], [0, 160]])
    np.testing.assert_allclose(m.dof_damping, [0.1, 0.1])
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "hand") >= 0


def test_shipped_asset_equals_model_built_from_default_params(arm):
    path = resources.files("arm_models").joinpath("assets", "mujoco_arm.xml")
    raw = mujoco.MjModel.from_xml_path(str(path))  # loads as is (no lengthrange computation)
    m = arm.model
    for name in ("body_mass", "body_ipos", "body_inertia", "body_pos", "site_pos", "jnt_range",
                 "dof_damping", "wrap_prm", "actuator_lengthrange"):
        np.testing.assert_allclose(getattr(raw, name), getattr(m, name), rtol=1e-8, atol=1e-12,
                                   err_msg=name)
    # peak forces are rounded to 4 significant digits in the file
    np.testing.assert_allclose(raw.actuator_gainprm[:, :9], m.actuator_gainprm[:, :9], rtol=1e-3)


def test_pyarm_preset_builds_longer_forearm():
    arm = arm_models.MujocoArm("kawato_pyarm")
    hand = arm.model.site_pos[mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_SITE, "hand")]
    np.testing.assert_allclose(hand, [0.35, 0.0, 0.0])
    np.testing.assert_allclose(arm.hand_position(arm.params.q0), [0.06422, 0.52934], atol=1e-5)


# ------------------------------------------------------------ rigid body
def test_inertial_mapping_reproduces_a_constants_with_consistent_bodies(arm, kawato):
    a1, a2, a3 = kawato.rigid_body.inertia_constants
    m = arm.model
    mass, com, izz = m.body_mass[1:], m.body_ipos[1:, 0], m.body_inertia[1:, 2]
    l1 = m.body_pos[2, 0]
    assert l1 == pytest.approx(kawato.params.l1)
    assert izz.min() > 0 and m.body_inertia[1:].min() > 0
    # MuJoCo's planar 2-link inertia constants from the compiled bodies
    assert izz[0] + mass[0] * com[0] ** 2 + izz[1] + mass[1] * (l1 ** 2 + com[1] ** 2) \
        == pytest.approx(a1, rel=1e-12)
    assert mass[1] * l1 * com[1] == pytest.approx(a2, rel=1e-12)
    assert izz[1] + mass[1] * com[1] ** 2 == pytest.approx(a3, rel=1e-12)
    # the published s2 = 0.21 m would need a negative centroidal forearm inertia
    with pytest.raises(ValueError, match="forearm_com"):
        arm_models.MujocoParams(forearm_com=0.21)
    with pytest.raises(ValueError, match="upper_arm_com"):
        arm_models.MujocoParams(upper_arm_com=0.3)


def test_mass_matrix_equals_analytic(arm, kawato):
    rng = np.random.default_rng(1)
    data = mujoco.MjData(arm.model)
    for q in rng.uniform(-3, 3, (10, 2)):
        data.qpos[:] = q
        mujoco.mj_forward(arm.model, data)
        np.testing.assert_allclose(full_inertia(arm.model, data),
                                   kawato.rigid_body.mass_matrix(q), rtol=1e-12, atol=1e-14)


def test_rigid_body_with_direct_torques_matches_analytic_dynamics(arm, kawato):
    rng = np.random.default_rng(2)
    q = rng.uniform(-3, 3, (50, 2))
    qd = rng.normal(0, 4, (50, 2))
    tau = rng.normal(0, 3, (50, 2))
    ref = kawato.rigid_body.forward_dynamics(q, qd, tau)  # M^-1 (tau - C), B = 0
    np.testing.assert_allclose(arm.rigid_body_acceleration(q, qd, tau), ref,
                               rtol=1e-10, atol=1e-10)


def test_muscle_model_at_zero_activation_is_rigid_body_plus_joint_damping(arm, kawato):
    # mid-range postures: muscles below optimal length give no passive force
    rng = np.random.default_rng(3)
    q = rng.uniform([20 * DEG, 40 * DEG], [100 * DEG, 110 * DEG], (20, 2))
    qd = rng.normal(0, 1, (20, 2))
    X = np.concatenate([q, qd, np.zeros((20, 6))], axis=1)
    xdot = arm.dynamics(X, np.zeros((20, 6)))
    ref = kawato.rigid_body.forward_dynamics(q, qd, -arm.params.joint_damping * qd)
    np.testing.assert_allclose(xdot[:, 2:4], ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(xdot[:, 0:2], qd)


# --------------------------------------------------------------- muscles
def test_single_muscle_torques_match_kawato_at_standard_posture(arm, kawato):
    q0 = np.asarray(arm.params.q0)
    eye = np.eye(6)
    tau_mj = arm.joint_torques(q0, [0.0, 0.0], eye)  # fully active, isometric
    tau_k = kawato.joint_torques(q0, [0.0, 0.0], eye)
    np.testing.assert_allclose(tau_mj, tau_k, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(tau_mj[0], [3.3966, 0.0], atol=1e-4)  # Katayama-Kawato SF sanity value
    np.testing.assert_allclose(tau_mj[4], [3.7445, 4.6807], atol=1e-4)
    np.testing.assert_allclose(arm.joint_torques(q0, [0, 0], np.zeros(6)), 0.0, atol=1e-12)
    np.testing.assert_allclose(arm.joint_torques(q0, [0, 0], np.ones(6)), 0.0, atol=1e-9)
    # elsewhere the force-length curves differ (Kawato's grows linearly with stretch), but
    # at the target posture the active torque increments stay of the same order
    qt = np.array([80 * DEG, 40 * DEG])
    rows, cols = np.arange(6), [0, 0, 1, 1, 1, 1]
    inc_mj = arm.joint_torques(qt, [0, 0], eye) - arm.joint_torques(qt, [0, 0], np.zeros(6))
    inc_k = kawato.joint_torques(qt, [0, 0], eye) - kawato.joint_torques(qt, [0, 0], np.zeros(6))
    ratio = inc_mj[rows, cols] / inc_k[rows, cols]
    assert np.all((ratio > 0.5) & (ratio < 2.0))


def test_single_flexor_flexes_and_muscles_pull(arm):
    q0 = np.asarray(arm.params.q0)
    assert arm.acceleration(q0, [0, 0], np.eye(6)[0])[0] > 0  # SF alone: shoulder flexes
    assert arm.acceleration(q0, [0, 0], np.eye(6)[2])[1] > 0  # EF alone: elbow flexes
    X = random_states(np.random.default_rng(14), 4)
    f = arm_models.CurlField(scale=0.3)
    np.testing.assert_allclose(arm.acceleration(X[:, :2], X[:, 2:4], X[:, 4:], f, t=0.2),
                               arm.dynamics(X, np.zeros((4, 6)), f, t=0.2)[:, 2:4])
    assert np.all(arm.muscle_forces(q0, [0, 0], np.full(6, 0.5)) > 0)


def test_acceleration_does_not_depend_on_command(arm):
    X = random_states(np.random.default_rng(4), 5)
    U1 = np.zeros((5, 6))
    U2 = np.ones((5, 6))
    np.testing.assert_array_equal(arm.dynamics(X, U1)[:, 2:4], arm.dynamics(X, U2)[:, 2:4])
    assert not np.allclose(arm.dynamics(X, U1)[:, 4:], arm.dynamics(X, U2)[:, 4:])


def test_step_respects_control_bounds(arm):
    rng = np.random.default_rng(5)
    X = random_states(rng, 8)
    U = rng.uniform(-1.0, 2.0, (8, 6))
    np.testing.assert_array_equal(arm.step(X, U, DT), arm.step(X, np.clip(U, 0, 1), DT))
    strict = arm_models.MujocoArm(control_bounds="raise")
    with pytest.raises(ValueError, match="U must lie in"):
        strict.step(X, U, DT)
    Xr = arm.rollout(X[0], rng.uniform(0, 1, (60, 6)), DT)
    assert Xr.shape == (61, 10)
    assert Xr[:, 4:].min() >= 0.0 and Xr[:, 4:].max() <= 1.0


@pytest.mark.parametrize("dt,integrator", [(0.01, "Euler"), (0.005, "Euler"), (0.007, "Euler"),
                                           (0.02, "Euler"), (0.01, "implicitfast")])
def test_activation_step_reproduces_mujoco(arm, dt, integrator):
    if integrator != arm.params.integrator:
        arm = arm_models.MujocoArm(arm_models.MujocoParams(integrator=integrator))
    rng = np.random.default_rng(6)
    X = random_states(rng, 40)
    U = rng.uniform(0, 1, (40, 6))
    U[:5] = 1.0
    U[5:10] = 0.0
    X[10:15, 4:] = 0.0
    np.testing.assert_allclose(arm.step(X, U, dt)[:, 4:], arm.activation_step(X[:, 4:], U, dt),
                               rtol=0, atol=1e-14)


def test_activation_derivative_matches_mujoco_formula(arm):
    rng = np.random.default_rng(7)
    a = rng.uniform(0, 1, (30, 6))
    u = rng.uniform(0, 1, (30, 6))
    prm = np.array([0.01, 0.04, 0.0])
    ref = np.vectorize(lambda c, s: mujoco.mju_muscleDynamics(c, s, prm))(u, a)
    np.testing.assert_allclose(arm.activation_derivative(a, u), ref, rtol=1e-14)
    # and the value MuJoCo's forward pass reports as act_dot
    X = np.concatenate([np.tile([0.8, 1.2, 0, 0], (30, 1)), a], axis=1)
    np.testing.assert_allclose(arm.dynamics(X, u)[:, 4:], ref, rtol=1e-14)


# ------------------------------------------------------------ kinematics
def test_hand_kinematics_match_mujoco_site(arm, kawato):
    rng = np.random.default_rng(8)
    data = mujoco.MjData(arm.model)
    site = mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_SITE, "hand")
    jacp = np.zeros((3, 2))
    for q in rng.uniform(-3, 3, (10, 2)):
        qd = rng.normal(0, 2, 2)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(arm.model, data)
        mujoco.mj_jacSite(arm.model, data, jacp, None, site)
        np.testing.assert_allclose(arm.hand_position(q), data.site_xpos[site, :2], atol=1e-14)
        np.testing.assert_allclose(arm.hand_jacobian(q), jacp[:2], atol=1e-14)
        np.testing.assert_allclose(arm.hand_velocity(q, qd), jacp[:2] @ qd, atol=1e-13)
        np.testing.assert_allclose(arm.hand_position(q), kawato.hand_position(q), atol=1e-15)
    np.testing.assert_allclose(arm.hand_position(arm.params.q0), [0.08535, 0.48402], atol=1e-5)


# ------------------------------------------------------------ derivatives
def central_jacobians(arm, X, U, dt, field=None, eps=1e-6):
    T = U.shape[0]
    A = np.empty((T, 10, 10))
    B = np.empty((T, 10, 6))
    for i in range(10):
        e = np.zeros(10)
        e[i] = eps
        A[:, :, i] = (arm.step(X + e, U, dt, field) - arm.step(X - e, U, dt, field)) / (2 * eps)
    for i in range(6):
        e = np.zeros(6)
        e[i] = eps
        B[:, :, i] = (arm.step(X, U + e, dt, field) - arm.step(X, U - e, dt, field)) / (2 * eps)
    return A, B


@pytest.mark.parametrize("with_field", [False, True])
def test_linearize_agrees_with_central_differences_of_step(arm, with_field):
    rng = np.random.default_rng(9)
    field = arm_models.CurlField(scale=0.3) if with_field else None
    x0 = np.concatenate([[50 * DEG, 80 * DEG, 0.5, -0.8], rng.uniform(0.2, 0.8, 6)])
    U = rng.uniform(0.2, 0.8, (8, 6))
    X = arm.rollout(x0, U, DT, field)
    A, B = arm.linearize(X, U, DT, field)
    assert A.shape == (8, 10, 10) and B.shape == (8, 10, 6)
    A_fd, B_fd = central_jacobians(arm, X[:-1], U, DT, field)
    np.testing.assert_allclose(A, A_fd, atol=1e-6 * np.abs(A_fd).max())
    np.testing.assert_allclose(B, B_fd, atol=1e-6 * np.abs(B_fd).max())
    # the field enters the derivatives (a field-free linearisation differs)
    if with_field:
        assert np.abs(A - arm.linearize(X, U, DT)[0]).max() > 1e-4
    # (T, n_x) states are accepted too
    A2, _ = arm.linearize(X[:-1], U, DT, field)
    np.testing.assert_allclose(A2, A, rtol=0, atol=1e-12)


def test_linearize_is_one_sided_at_control_bounds(arm):
    x0 = np.concatenate([[50 * DEG, 80 * DEG, 0.0, 0.0], np.full(6, 0.5)])
    U = np.tile([0.0, 1.0, 0.5, 0.5, 0.0, 1.0], (2, 1))
    X = arm.rollout(x0, U, DT)
    _, B = arm.linearize(X, U, DT)
    eps = 1e-6
    for i, sign in ((0, 1), (1, -1)):
        e = np.zeros(6)
        e[i] = sign * eps
        fd = (arm.step(X[:2], U + e, DT) - arm.step(X[:2], U, DT)) / (sign * eps)
        np.testing.assert_allclose(B[:, :, i], fd, atol=1e-5 * np.abs(fd).max())
        assert np.abs(B[:, 4 + i, i]).min() > 0.05  # activation responds to the command


def test_casadi_dynamics_points_to_linearize(arm):
    with pytest.raises(NotImplementedError, match="linearize"):
        arm.casadi_dynamics(DT)


# ---------------------------------------------------------------- fields
def test_field_torque_is_jacobian_transpose_force_like_analytic(arm, kawato):
    rng = np.random.default_rng(10)
    X = random_states(rng, 10)
    X[:, 4:] = 0.0
    field = arm_models.CurlField(scale=0.5)
    q, qd = X[:, :2], X[:, 2:4]
    tau = arm.field_torque(q, qd, field)
    np.testing.assert_allclose(tau, kawato.field_torque(q, qd, field), atol=1e-14)
    F = field(arm.hand_position(q), arm.hand_velocity(q, qd))
    np.testing.assert_allclose(tau, np.einsum("nji,nj->ni", arm.hand_jacobian(q), F), atol=1e-14)
    dqdd = arm.dynamics(X, np.zeros((10, 6)), field)[:, 2:4] - arm.dynamics(X, np.zeros((10, 6)))[:, 2:4]
    np.testing.assert_allclose(dqdd, np.linalg.solve(arm.mass_matrix(q), tau[..., None])[..., 0],
                               rtol=1e-9, atol=1e-10)


def test_constant_field_deflects_reach_to_the_left_of_its_direction(arm):
    # an open-loop shoulder-flexor burst braked by the extensor moves the hand a few
    # centimetres towards the default target (80, 40) deg; measure the hand's deviation
    # along e_perp
    x0 = arm.default_state()
    U = np.zeros((40, 6))
    U[:15, 0] = 0.3
    U[:15, 2] = 0.05
    U[15:23, 1] = 0.3
    p_s = arm.hand_position(x0[:2])
    p_t = arm.hand_position([80 * DEG, 40 * DEG])
    e = (p_t - p_s) / np.linalg.norm(p_t - p_s)
    e_perp = np.array([-e[1], e[0]])

    def deviation(field):
        P = arm.hand_position(arm.rollout(x0, U, DT, field)[:, :2])
        return (P - p_s) @ e_perp, (P - p_s) @ e

    d0, along0 = deviation(None)
    assert along0[-1] > 0.03  # the burst does reach towards the target
    d_left, _ = deviation(arm_models.ConstantField.perpendicular(2.0, p_s, p_t, sign=1))
    d_right, _ = deviation(arm_models.ConstantField.perpendicular(2.0, p_s, p_t, sign=-1))
    assert d_left[-1] - d0[-1] > 0.005
    assert d_right[-1] - d0[-1] < -0.005
    # a constant force cannot act before it has had time to accelerate the arm
    assert abs(d_left[1] - d0[1]) < 1e-3


# ------------------------------------------------------- passivity, energy
def test_passive_energy_is_potential_of_mujoco_passive_force(arm):
    lr = arm.model.actuator_lengthrange
    f0 = arm.model.actuator_gainprm[:, 2]
    prm = arm.model.actuator_biasprm[:, :9]
    lengths = np.linspace(lr[:, 0] - 0.02, lr[:, 1] + 0.02, 400)  # (400, 6)
    h = 1e-7
    V = lambda ls: arm_models._mujoco.passive_muscle_energy(ls, lr, f0, arm.params.muscle_range)  # noqa: E731
    pull = (V(lengths + h) - V(lengths - h)) / (2 * h)
    bias = np.array([[mujoco.mju_muscleBias(l[i], lr[i], 1.0, prm[i]) for i in range(6)]
                     for l in lengths])
    np.testing.assert_allclose(pull, -bias, atol=1e-5 * np.abs(bias).max())
    assert np.abs(bias).max() > 1.0  # the test reaches the passive region


def test_passive_arm_loses_energy_and_comes_to_rest(arm):
    rng = np.random.default_rng(11)
    for x0 in random_states(rng, 3, act=(0.0, 0.0)):
        X = arm.rollout(x0, np.zeros((300, 6)), DT)
        inside = arm.within_joint_limits(X[:, :2])
        E = arm.mechanical_energy(X)
        dE = np.diff(E)[inside[:-1] & inside[1:]]
        assert dE.max() <= 1e-12 * E[0]
        assert E[-1] < 0.5 * E[0]  # joint damping 0.1 N m s/rad: time constant ~ seconds
    x = arm.default_state()
    np.testing.assert_array_equal(arm.rollout(x, np.zeros((50, 6)), DT)[-1], x)


# -------------------------------------------------------------- interface
def test_batched_step_equals_per_sample_and_rollout_equals_steps(arm):
    rng = np.random.default_rng(12)
    X = random_states(rng, 6).reshape(2, 3, 10)
    U = rng.uniform(0, 1, (2, 3, 6))
    Y = arm.step(X, U, DT)
    for i in range(2):
        for j in range(3):
            np.testing.assert_array_equal(Y[i, j], arm.step(X[i, j], U[i, j], DT))
    np.testing.assert_array_equal(arm.step(X[0], U[0, 0], DT)[1], arm.step(X[0, 1], U[0, 0], DT))
    Us = rng.uniform(0, 1, (5, 6))
    Xr = arm.rollout(X[0, 0], Us, DT)
    x = X[0, 0]
    for k in range(5):
        x = arm.step(x, Us[k], DT, t=k * DT)
        np.testing.assert_array_equal(Xr[k + 1], x)


def test_pickle_and_deepcopy_rebuild_the_same_plant(arm):
    X = random_states(np.random.default_rng(13), 3)
    U = np.full((3, 6), 0.4)
    for clone in (pickle.loads(pickle.dumps(arm)), copy.deepcopy(arm)):
        assert clone.model is not arm.model
        np.testing.assert_array_equal(clone.step(X, U, DT), arm.step(X, U, DT))


def test_make_plant_and_state_helpers():
    arm = arm_models.make_plant("mujoco")
    assert isinstance(arm, arm_models.MujocoArm) and isinstance(arm, arm_models.Plant)
    x4 = np.array([0.7, 1.2, 0.1, -0.1])
    np.testing.assert_array_equal(arm.full_state(x4, 0.2), np.r_[x4, np.full(6, 0.2)])
    assert json.loads(json.dumps(arm.config()))["plant"] == "mujoco"


def test_bad_input_raises_and_leaves_plant_unchanged(arm):
    x = arm.default_state()
    u = np.full(6, 0.3)
    before = arm.step(x, u, DT)
    bad = x.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="X contains 1 non-finite"):
        arm.step(bad, u, DT)
    with pytest.raises(ValueError, match="U contains"):
        arm.step(x, np.r_[np.inf, u[1:]], DT)
    with pytest.raises(ValueError, match="full_state"):
        arm.step(x[:4], u, DT)
    with pytest.raises(ValueError, match="trailing dimension of U"):
        arm.step(x, u[:5], DT)
    with pytest.raises(ValueError, match="do not broadcast"):
        arm.step(np.tile(x, (3, 1)), np.tile(u, (2, 1)), DT)
    with pytest.raises(ValueError, match="dt"):
        arm.step(x, u, 0.0)
    with pytest.raises(TypeError, match="field"):
        arm.step(x, u, DT, field=lambda p, v, t: p)
    with pytest.raises(ValueError, match="X must have shape"):
        arm.linearize(np.tile(x, (7, 1)), np.tile(u, (4, 1)), DT)
    with pytest.raises(TypeError, match="params"):
        arm_models.MujocoArm(params=3)
    with pytest.raises(ValueError, match="timestep"):
        arm_models.MujocoParams(timestep=0.01)
    with pytest.raises(ValueError, match="integrator"):
        arm_models.MujocoParams(integrator="RK4")
    np.testing.assert_array_equal(arm.step(x, u, DT), before)


def test_divergence_is_an_error_not_a_silent_reset(arm, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its instability warning to ./MUJOCO_LOG.TXT
    x = arm.default_state()
    x[2] = 1e12  # beyond MuJoCo's velocity bound
    with pytest.raises(FloatingPointError, match="diverged|non-finite"):
        arm.step(x, np.zeros(6), DT)
    # the next call starts clean
    assert np.all(np.isfinite(arm.step(arm.default_state(), np.zeros(6), DT)))


def test_ilqg_plans_a_reach_on_mujoco_with_linearize_as_derivative_source(arm):
    import ilqg_ld

    dt, T = 0.02, 25
    q_target = np.array([80 * DEG, 40 * DEG])

    cost = arm_models.ReachCost(q_target, w_p=1e4, w_v=1e2, w_e=0.1, dt=dt, n_x=arm.n_x,
                                n_u=arm.n_u)
    problem = arm_models.plant_problem(arm, cost, T, dt)
    assert problem.derivative_source == "user" and problem.dt == dt
    res = ilqg_ld.solve(problem, arm.default_state(), np.full((T, 6), 0.1),
                        options=ilqg_ld.SolverOptions(max_iter=80, warn=False))
    costs = [r.cost for r in res.trace if r.accepted]
    assert np.all(np.diff(costs) <= 1e-12)
    assert np.abs(res.X[-1, :2] - q_target).max() < 0.5 * DEG
    assert res.U.min() >= 0.0 and res.U.max() <= 1.0
    np.testing.assert_allclose(arm.rollout(res.X[0], res.U, dt), res.X, atol=1e-12)


def test_motor_noise_is_seeded_and_bounded():
    arm = arm_models.MujocoArm(arm_models.MujocoParams(motor_noise=0.5))
    U = np.full((100, 6), 0.6)
    a = arm.apply_motor_noise(U, np.random.default_rng(3))
    np.testing.assert_array_equal(a, arm.apply_motor_noise(U, np.random.default_rng(3)))
    assert a.min() >= 0 and a.max() <= 1 and a.std() > 0.1
    with pytest.raises(TypeError, match="rng"):
        arm.apply_motor_noise(U, 3)


def test_docstring_examples_run():
    import doctest
    import importlib

    for name in ("arm_models._mujoco", "arm_models._mujoco_model"):
        result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
        assert result.failed == 0 and result.attempted > 0, name


def test_linearize_with_time_varying_field_uses_knot_times(arm):
    field = arm_models.CustomField(
        lambda p, v, t: 3.0 * np.stack([np.sin(20 * np.asarray(t) + 0 * p[..., 0]),
                                        np.cos(20 * np.asarray(t) + 0 * p[..., 1])], -1))
    rng = np.random.default_rng(15)
    x0 = np.concatenate([[50 * DEG, 80 * DEG, 0.2, -0.3], rng.uniform(0.2, 0.8, 6)])
    U = rng.uniform(0.2, 0.8, (4, 6))
    X = arm.rollout(x0, U, DT, field, t0=0.1)
    tk = 0.1 + DT * np.arange(4)
    A, B = arm.linearize(X, U, DT, field, t=0.1)
    A2, B2 = arm.linearize(X, U, DT, field, t=tk)
    np.testing.assert_array_equal(A, A2)
    eps = 1e-6
    e = np.zeros(10)
    e[0] = eps
    fd = (arm.step(X[:-1] + e, U, DT, field, tk) - arm.step(X[:-1] - e, U, DT, field, tk)) / (2 * eps)
    np.testing.assert_allclose(A[:, :, 0], fd, atol=1e-7 * np.abs(fd).max())
    with pytest.raises(ValueError, match="t must be"):
        arm.linearize(X, U, DT, field, t=np.zeros(3))


def test_force_activation_is_the_mean_substep_activation(arm):
    rng = np.random.default_rng(21)
    a = rng.uniform(0, 1, (30, 6))
    u = rng.uniform(0, 1, (30, 6))
    u[:3] = 1.0
    a[3:6] = 0.0
    h = arm.params.timestep
    # reference: MuJoCo evaluates each substep's force at the substep's start activation
    a_mid = arm.activation_step(a, u, h)
    np.testing.assert_allclose(arm.force_activation(a, u, 2 * h), 0.5 * (a + a_mid),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(arm.force_activation(a, u, h), a, rtol=0, atol=0)
    with pytest.raises(ValueError, match="dt"):
        arm.force_activation(a, u, 0.0)


def test_step_acceleration_is_explained_by_force_activation_and_position_weight(arm):
    """The finite-difference acceleration of one 10 ms step (what a learned model is
    trained on) depends on u through the activation within the step; evaluated at
    force_activation, the plant's own acceleration explains it, and position_weight
    reproduces the step's positions."""
    rng = np.random.default_rng(22)
    X = random_states(rng, 200)
    X[:, 2:4] = rng.uniform(-2, 2, (200, 2))
    U = rng.uniform(0, 1, (200, 6))
    Xn = arm.step(X, U, DT)
    qdd_fd = (Xn[:, 2:4] - X[:, 2:4]) / DT
    Xbar = X.copy()
    Xbar[:, 4:] = arm.force_activation(X[:, 4:], U, DT)
    err_start = np.sqrt(np.mean((qdd_fd - arm.dynamics(X, U)[:, 2:4]) ** 2))
    err_mean = np.sqrt(np.mean((qdd_fd - arm.dynamics(Xbar, U)[:, 2:4]) ** 2))
    assert err_mean < 0.35 * err_start
    c = arm.position_weight(DT)
    assert c == pytest.approx(0.75)
    assert arm.position_weight(arm.params.timestep) == pytest.approx(1.0)

    def pos_err(w):
        pred = X[:, :2] + DT * X[:, 2:4] + w * DT**2 * qdd_fd
        return np.sqrt(np.mean((Xn[:, :2] - pred) ** 2))

    # near the best constant weight (the acceleration also changes between the substeps),
    # and far better than explicit Euler's 0
    assert pos_err(c) < min(pos_err(0.6), pos_err(0.9))
    assert pos_err(c) < 0.4 * pos_err(0.0)
