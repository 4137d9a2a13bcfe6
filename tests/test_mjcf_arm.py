"""MujocoArm(xml=...): a user's planar two-joint muscle arm as a plant (toy MJCF; MyoSuite's
arm26 port when myo-sim is installed)."""
from __future__ import annotations

import pickle
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import arm_models
import ilqg_ld

import mujoco  # a hard dependency: an import failure must fail, not skip

TOY = str(resources.files("arm_models").joinpath("assets", "toy_arm.xml"))
DT = 0.01


def myo_elbow_xml():
    """Path of myo-sim's myoelbow_2dof6muscles.xml, or None (pip install .[myosuite])."""
    try:
        import myo_sim
    except ImportError:
        return None
    hits = sorted(Path(myo_sim.__file__).parent.rglob("myoelbow_2dof6muscles.xml"))
    return str(hits[0]) if hits else None


MYO = myo_elbow_xml()
needs_myo = pytest.mark.skipif(MYO is None, reason="myo-sim (MyoSuite's models) is not installed: "
                                                   "pip install '.[myosuite]'")


@pytest.fixture(scope="module")
def arm():
    return arm_models.MujocoArm(xml=TOY, hand_site="hand", joints=["shoulder", "elbow"])


def random_states(rng, n):
    q = rng.uniform(np.radians([-20, 30]), np.radians([80, 120]), (n, 2))
    return np.concatenate([q, rng.normal(0, 1, (n, 2)), rng.uniform(0.1, 0.9, (n, 4))], axis=1)


def test_built_from_the_model(arm):
    assert isinstance(arm, arm_models.MujocoArm) and type(arm).__name__ == "MjcfArm"
    assert isinstance(arm, arm_models.Plant)
    assert arm_models.make_plant("mujoco", xml=TOY, hand_site="hand").params == arm.params
    assert (arm.n_x, arm.n_u, arm.n_act) == (8, 4, 4)
    p = arm.params
    np.testing.assert_allclose(p.q_min, np.radians([-60, 0]))
    np.testing.assert_allclose(p.q_max, np.radians([120, 150]))
    np.testing.assert_allclose(p.q0, np.radians([30, 75]))
    assert p.muscles == ("SF", "SE", "EF", "EE")
    assert p.l1 == pytest.approx(0.3) and p.l2 == pytest.approx(0.3)
    np.testing.assert_array_equal(arm.u_min, np.full(4, 0.01))
    # x-z plane seen from -y: e_x = world x, e_y = world z
    np.testing.assert_allclose(arm.plane, [[1, 0, 0], [0, 0, 1]], atol=1e-12)


def test_hand_kinematics(arm):
    q = np.radians([20.0, 90.0])
    c1, s1, c12, s12 = np.cos(q[0]), np.sin(q[0]), np.cos(q.sum()), np.sin(q.sum())
    np.testing.assert_allclose(arm.hand_position(q), [0.3 * (c1 + c12), 0.3 * (s1 + s12)],
                               atol=1e-12)
    rng = np.random.default_rng(0)
    Q = rng.uniform(-1, 1, (4, 2))
    J = arm.hand_jacobian(Q)
    eps = 1e-6
    for i in range(2):
        e = np.zeros(2)
        e[i] = eps
        np.testing.assert_allclose(J[..., i], (arm.hand_position(Q + e) - arm.hand_position(Q - e))
                                   / (2 * eps), atol=1e-8)
    pts = arm.joint_positions(q)
    np.testing.assert_allclose(pts[1], 0.3 * np.array([c1, s1]), atol=1e-12)
    np.testing.assert_allclose(pts[2], arm.hand_position(q), atol=1e-12)


def test_step_rollout_and_batch_agree(arm):
    rng = np.random.default_rng(1)
    X, U = random_states(rng, 6), rng.uniform(0.0, 1.0, (6, 4))
    single = np.stack([arm.step(x, u, DT) for x, u in zip(X, U)])
    assert np.array_equal(arm.step(X, U, DT), single)
    Ut = rng.uniform(0.01, 1.0, (8, 4))
    R = arm.rollout(X[0], Ut, DT)
    for k in range(8):
        assert np.array_equal(arm.step(R[k], Ut[k], DT), R[k + 1])
    # the raw model, 5 substeps of 2 ms
    m = mujoco.MjModel.from_xml_path(TOY)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = X[0, :2], X[0, 2:4], X[0, 4:], U[0]
    for _ in range(5):
        mujoco.mj_step(m, d)
    np.testing.assert_array_equal(single[0], np.concatenate([d.qpos, d.qvel, d.act]))


def test_activation_model_matches_mujoco(arm):
    rng = np.random.default_rng(2)
    X, U = random_states(rng, 5), rng.uniform(0.01, 1.0, (5, 4))
    np.testing.assert_allclose(arm.activation_step(X[:, 4:], U, DT), arm.step(X, U, DT)[:, 4:],
                               rtol=0, atol=1e-15)
    assert arm.position_weight(DT) == pytest.approx(0.6)  # (n + 1) / (2 n), n = 5


def test_field_is_a_point_force_at_the_hand_site(arm):
    rng = np.random.default_rng(3)
    x, u = random_states(rng, 1)[0], rng.uniform(0.01, 1.0, 4)
    field = arm_models.CurlField(scale=0.5)
    tau = arm.field_torque(x[:2], x[2:4], field)
    J = arm.hand_jacobian(x[:2])
    F = field.force(arm.hand_position(x[:2]), J @ x[2:4], 0.0)
    np.testing.assert_allclose(tau, J.T @ F, atol=1e-12)
    # xfrc_applied (force and moment at the site's body) gives the joint torque J^T F
    dq = arm.dynamics(x, u, field)[2:4] - arm.dynamics(x, u)[2:4]
    np.testing.assert_allclose(dq, np.linalg.solve(arm.mass_matrix(x[:2]), tau), rtol=1e-9)
    assert not np.allclose(arm.step(x, u, DT, field), arm.step(x, u, DT))


def test_derivatives_against_central_differences(arm):
    rng = np.random.default_rng(4)
    X, U = random_states(rng, 3), rng.uniform(0.05, 0.95, (3, 4))
    for field in (None, arm_models.CurlField(scale=0.3)):
        A, B = arm.linearize(X, U, DT, field)
        for k in range(3):
            Z = np.concatenate([X[k], U[k]])
            J = np.empty((8, 12))
            for i in range(12):
                e = np.zeros(12)
                e[i] = 1e-6
                J[:, i] = (arm.step((Z + e)[:8], (Z + e)[8:], DT, field)
                           - arm.step((Z - e)[:8], (Z - e)[8:], DT, field)) / 2e-6
            np.testing.assert_allclose(np.concatenate([A[k], B[k]], axis=1), J,
                                       atol=1e-5 * np.abs(J).max())


def test_gravity_switch(arm):
    flat = arm_models.MujocoArm(xml=TOY, hand_site="hand", gravity=False)
    x = arm.default_state(np.radians([0.0, 10.0]))
    u = arm.u_min
    # gravity pulls the horizontal upper arm down (negative shoulder acceleration)
    assert arm.dynamics(x, u)[2] - flat.dynamics(x, u)[2] < -10.0
    assert flat.params.gravity is False and tuple(flat.model.opt.gravity) == (0, 0, 0)


def test_plant_problem_uses_the_batched_mujoco_problem(arm):
    cost = arm_models.ReachCost(np.radians([50.0, 40.0]), 1e3, 1.0, 1.0, DT, 8, 4)
    prob = arm_models.plant_problem(arm, cost, 10, DT)
    assert prob.rollout is not None and prob.derivative_source == "user"
    x0 = arm.default_state(np.radians([30.0, 60.0]))
    U = np.full((10, 4), 0.3)
    np.testing.assert_array_equal(prob.simulate(x0, U), arm.rollout(x0, U, DT))


def test_errors_name_the_missing_names():
    with pytest.raises(ValueError, match=r"hand_site: no site named 'wrist'.*'hand'"):
        arm_models.MujocoArm(xml=TOY, hand_site="wrist")
    with pytest.raises(ValueError, match=r"joints: no joint named 'r_elbow_flex'"):
        arm_models.MujocoArm(xml=TOY, hand_site="hand", joints=["shoulder", "r_elbow_flex"])
    with pytest.raises(ValueError, match="joints must be listed in the model's order"):
        arm_models.MujocoArm(xml=TOY, hand_site="hand", joints=["elbow", "shoulder"])
    with pytest.raises(ValueError, match="hand_site: name the site"):
        arm_models.MujocoArm(xml=TOY)
    with pytest.raises(FileNotFoundError, match="no such MJCF file"):
        arm_models.MujocoArm(xml="/nonexistent/arm.xml", hand_site="hand")
    motor = Path(TOY).read_text().replace('<muscle name="EE" tendon="EE" force="300" '
                                          'lengthrange="0 0.0785398"/>',
                                          '<motor name="EE" joint="elbow" ctrlrange="-1 1"/>')
    with pytest.raises(ValueError, match=r"'EE' is not a <muscle>"):
        arm_models.MujocoArm(xml=motor, hand_site="hand")
    free = """<mujoco><worldbody><body><freejoint name="fly"/><geom size=".1"/>
      <site name="hand"/></body></worldbody></mujoco>"""
    with pytest.raises(ValueError, match="'fly' is a free joint"):
        arm_models.MujocoArm(xml=free, hand_site="hand", joints=["fly", "fly"])


def test_pickle_round_trip(arm):
    back = pickle.loads(pickle.dumps(arm))
    assert back.params == arm.params
    x, u = arm.default_state(), np.full(4, 0.4)
    assert np.array_equal(back.step(x, u, DT), arm.step(x, u, DT))


def test_cli_set_accepts_unquoted_lists_and_builds_the_plant():
    from scenarios import cli

    assert cli._toml_scalar("[r_shoulder_elev,r_elbow_flex]") == ["r_shoulder_elev",
                                                                 "r_elbow_flex"]
    assert cli._toml_scalar('["a", "b"]') == ["a", "b"]
    assert cli._toml_scalar("[1, 2]") == [1, 2]
    assert cli._toml_scalar("/some/path.xml") == "/some/path.xml"
    args = cli.build_parser().parse_args(
        ["reach", "--plant", "mujoco", "--set", f"plant_options.xml={TOY}",
         "--set", "plant_options.hand_site=hand", "--set", "plant_options.joints=[shoulder,elbow]",
         "--start", "20,90", "--target", "55,60"])
    study = cli.study_from_args(args, "reaching")
    assert dict(study.plant_options) == {"xml": TOY, "hand_site": "hand",
                                         "joints": ("shoulder", "elbow")} or \
        study.plant_options["joints"] in (["shoulder", "elbow"], ("shoulder", "elbow"))
    plant = arm_models.make_plant(study.plant, **dict(study.plant_options))
    assert plant.params.joints == ("shoulder", "elbow")


@needs_myo
def test_myosuite_arm26_port_loads_as_a_plant():
    arm = arm_models.MujocoArm(xml=MYO, hand_site="wrist",
                               joints=["r_shoulder_elev", "r_elbow_flex"])
    assert (arm.n_x, arm.n_u) == (10, 6)
    assert arm.params.muscles == ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA")
    np.testing.assert_allclose(arm.u_min, 0.001)
    q = np.radians([20.0, 90.0])
    J = arm.hand_jacobian(q)
    e = np.array([1e-6, 0.0])
    np.testing.assert_allclose(J[:, 0], (arm.hand_position(q + e) - arm.hand_position(q - e)) / 2e-6,
                               atol=1e-8)
    x = arm.default_state(q)
    U = np.full((5, 6), 0.2)
    R = arm.rollout(x, U, DT)
    assert np.array_equal(arm.step(R[:-1], U, DT), R[1:])


@needs_myo
def test_myosuite_arm26_hold_controls():
    """The arm26 port's shoulder muscles cannot hold the issue's start posture (20, 90) deg
    against gravity (the closest hold is returned, residual at the shoulder), but hold a
    hanging posture; a direct check with mj_forward."""
    arm = arm_models.MujocoArm(xml=MYO, hand_site="wrist",
                               joints=["r_shoulder_elev", "r_elbow_flex"])
    start = arm.hold_controls(np.radians([20.0, 90.0]))
    assert not start.feasible and start.residual[0] > 5.0 and abs(start.residual[1]) < 1e-6
    q = np.radians([-20.0, 60.0])
    h = arm.hold_controls(q)
    assert h.feasible and np.all(h.u >= arm.u_min) and np.all(h.u <= arm.u_max)
    d = mujoco.MjData(arm.model)
    d.qpos[:], d.act[:], d.ctrl[:] = q, h.act, h.u
    mujoco.mj_forward(arm.model, d)
    assert np.abs(d.qacc).max() < 1e-6


@needs_myo
@pytest.mark.slow
def test_myosuite_reach_analytic_planner():
    """The issue's reach (20, 90) -> (55, 60) deg from the default initial controls."""
    import scenarios

    arm = arm_models.MujocoArm(xml=MYO, hand_site="wrist",
                               joints=["r_shoulder_elev", "r_elbow_flex"])
    study = scenarios.Study.default("reaching", "mujoco")
    qt = np.radians([55.0, 60.0])
    cost = arm_models.ReachCost.from_weights(study.weights, qt, DT, arm.n_x, arm.n_u)
    prob = arm_models.plant_problem(arm, cost, study.n_steps, DT)
    x0 = arm.default_state(np.radians([20.0, 90.0]))
    r = ilqg_ld.solve(prob, x0, arm.initial_controls(x0, study.n_steps, study.u_init),
                      options=ilqg_ld.SolverOptions(warn=False, line_search="serial"))
    assert np.all(r.U >= arm.u_min) and np.all(r.U <= arm.u_max)
    err = np.linalg.norm(arm.hand_position(r.X[-1, :2]) - arm.hand_position(qt))
    assert err < 0.01  # measured figure in docs/design_notes/arms.rst


def test_initial_controls_hold_the_start_against_gravity(arm):
    """Default ("auto" with gravity): every step holds the start posture; the first step of
    a rollout from the held state does not move the arm."""
    x0 = arm.default_state(np.radians([30.0, 80.0]))
    U = arm.initial_controls(x0, 7, 0.1)
    h = arm.hold_controls(x0[:2])
    assert U.shape == (7, arm.n_u) and h.feasible
    np.testing.assert_array_equal(U, np.tile(h.u, (7, 1)))
    xh = x0.copy()
    xh[4:] = h.act
    x1 = arm.step(xh, U[0], DT)
    np.testing.assert_allclose(x1[:4], xh[:4], atol=1e-9)
    # against the old constant start the arm would fall
    x1c = arm.step(x0, np.full(arm.n_u, 0.1), DT)
    assert abs(x1c[2]) > 1e-3


def test_initial_controls_constant_and_without_gravity():
    flat = arm_models.MujocoArm(xml=TOY, hand_site="hand", gravity=False)
    x0 = flat.default_state(np.radians([30.0, 80.0]))
    # "auto" without gravity: u_init, clipped to ctrlrange (0.01..1)
    np.testing.assert_array_equal(flat.initial_controls(x0, 3, 0.0), np.full((3, 4), 0.01))
    const = arm_models.MujocoArm(xml=TOY, hand_site="hand", initial_controls="constant")
    np.testing.assert_array_equal(const.initial_controls(x0, 2, 0.2), np.full((2, 4), 0.2))
    hold = arm_models.MujocoArm(xml=TOY, hand_site="hand", gravity=False,
                                initial_controls="hold")
    assert hold.hold_controls(x0[:2]).feasible
    assert pickle.loads(pickle.dumps(hold))._initial == "hold"
    with pytest.raises(ValueError, match="initial_controls"):
        arm_models.MujocoArm(xml=TOY, hand_site="hand", initial_controls="zero")


def test_scenarios_cold_start_uses_the_plant_initial_controls(arm):
    import scenarios
    from scenarios import _setup as S

    study = scenarios.Study.default("reaching", "mujoco").replace(
        plant_options={"xml": TOY, "hand_site": "hand"}, start_deg=(30.0, 80.0),
        targets_deg=((50.0, 60.0),))
    plant = S.make_plant(study)
    task = S.make_task(study, plant)
    U = S.initial_controls(study, plant, task)
    np.testing.assert_array_equal(U, np.tile(plant.hold_controls(task.x0[:2]).u,
                                             (study.n_steps, 1)))
    kawato = scenarios.Study.default("reaching", "kawato")
    kp = S.make_plant(kawato)
    np.testing.assert_array_equal(S.initial_controls(kawato, kp, S.make_task(kawato, kp)),
                                  np.full((kawato.n_steps, kp.n_u), kawato.u_init))
