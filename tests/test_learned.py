"""LearnedDynamics: step, linearisation against finite differences, learning, bad input."""
from __future__ import annotations

import numpy as np
import pytest

import arm_models
import ilqg_ld
from scenarios._babble import babble
from _zero_learner import ZeroLearner

DT = 0.01


def _fd_jacobians(step, X, U, h=1e-6):
    T, n_x = X.shape
    n_u = U.shape[1]
    A = np.empty((T, n_x, n_x))
    B = np.empty((T, n_x, n_u))
    for i in range(n_x):
        e = np.zeros(n_x)
        e[i] = h
        A[:, :, i] = (step(X + e, U) - step(X - e, U)) / (2 * h)
    for i in range(n_u):
        e = np.zeros(n_u)
        e[i] = h
        B[:, :, i] = (step(X, U + e) - step(X, U - e)) / (2 * h)
    return A, B


def _interior_trajectory(arm, rng, T=20):
    X = np.zeros((T + 1, arm.n_x))
    X[:, :2] = np.radians([50.0, 60.0]) + 0.2 * rng.standard_normal((T + 1, 2))
    X[:, 2:4] = rng.standard_normal((T + 1, 2))
    if arm.n_act:
        X[:, 4:] = rng.uniform(0.1, 0.9, (T + 1, arm.n_act))
    U = rng.uniform(0.1, 0.9, (T, arm.n_u))
    return X, U


def test_learned_model_predicts_babbling_better_than_zero(kawato_model):
    arm, model, data = kawato_model
    assert all(n > 0 for n in model.num_rfs)
    assert model.n_updates_ == data.n_samples
    Y = (data.X_next[:, 2:4] - data.X[:, 2:4]) / DT
    nmse = np.mean((model.acceleration(data.X, data.U) - Y) ** 2) / np.var(Y)
    assert nmse < 0.6  # a real fit, far from predicting 0 (nMSE 1)


def test_step_is_explicit_euler_on_predicted_acceleration(kawato_model):
    arm, model, _ = kawato_model
    X, U = _interior_trajectory(arm, np.random.default_rng(1))
    X = X[:-1]
    nxt = model.step(X, U)
    np.testing.assert_allclose(nxt[:, :2], X[:, :2] + DT * X[:, 2:4], rtol=0, atol=1e-15)
    np.testing.assert_allclose(nxt[:, 2:4], X[:, 2:4] + DT * model.acceleration(X, U),
                               rtol=0, atol=1e-13)
    # batched over extra leading axes equals row by row
    nxt3 = model.step(np.stack([X, X]), np.stack([U, U]))
    np.testing.assert_array_equal(nxt3[1], nxt)


def test_linearize_matches_central_differences_kawato(kawato_model):
    arm, model, _ = kawato_model
    X, U = _interior_trajectory(arm, np.random.default_rng(2))
    A, B = model.linearize(X, U)
    assert A.shape == (20, 4, 4) and B.shape == (20, 4, 6)
    A_fd, B_fd = _fd_jacobians(model.step, X[:-1], U)
    np.testing.assert_allclose(A, A_fd, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(B, B_fd, rtol=1e-5, atol=1e-7)


def test_linearize_matches_central_differences_activation_plant():
    arm = arm_models.TodorovLiArm()
    lo, hi = np.radians([20.0, 20.0]), np.radians([100.0, 100.0])
    data = babble(arm, 1500, dt=DT, seed=0, q_low=lo, q_high=hi)
    model = ilqg_ld.LearnedDynamics(arm, DT)
    model.learn(data.X, data.U, data.X_next)
    assert model.n_in == 10 and model.input_names[4] == "abar1"
    X, U = _interior_trajectory(arm, np.random.default_rng(3), T=10)
    # keep the command away from the activation's rise/fall switch u == a (a kink)
    U = np.clip(X[:-1, 4:] + np.where(np.arange(6) % 2, 0.2, -0.2), 0.05, 0.95)
    A, B = model.linearize(X, U)
    A_fd, B_fd = _fd_jacobians(model.step, X[:-1], U)
    np.testing.assert_allclose(A, A_fd, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(B, B_fd, rtol=1e-5, atol=1e-6)
    # activations follow the plant's analytic activation step exactly
    np.testing.assert_allclose(model.step(X[:-1], U)[:, 4:],
                               arm.activation_step(X[:-1, 4:], U, DT), rtol=0, atol=1e-15)


class _SchemeUnaware:
    """The MuJoCo arm without force_activation / position_weight (the old scheme)."""

    def __init__(self, plant):
        self._p = plant

    def __getattr__(self, name):
        if name in ("force_activation", "position_weight"):
            raise AttributeError(name)
        return getattr(self._p, name)


def test_mujoco_model_scheme_reproduces_the_plant_step():
    """With the plant's own acceleration as the 'learned' map, the model's step matches
    MuJoCo's 10 ms step (two substeps) far better with the force activation and the
    position weight than with a_k and explicit Euler; its Jacobians match central
    differences of its step."""
    arm = arm_models.MujocoArm()
    rng = np.random.default_rng(7)
    X, U = _interior_trajectory(arm, rng, T=40)
    X, U = X[:-1], U
    model = ilqg_ld.LearnedDynamics(arm, DT, learner=arm_models.PlantPrior(arm))
    old = ilqg_ld.LearnedDynamics(_SchemeUnaware(arm), DT, learner=arm_models.PlantPrior(arm))
    assert model.position_weight == pytest.approx(0.75) and old.position_weight == 0.0
    assert model.input_names[4] == "abar1" and old.input_names[4] == "a1"
    assert model.config()["activation_input"] == "force_activation"
    Xn = arm.step(X, U, DT)

    def rms(a, b):
        return float(np.sqrt(np.mean((a - b) ** 2)))

    new_q, old_q = rms(model.step(X, U)[:, :2], Xn[:, :2]), rms(old.step(X, U)[:, :2], Xn[:, :2])
    new_v, old_v = (rms(model.step(X, U)[:, 2:4], Xn[:, 2:4]),
                    rms(old.step(X, U)[:, 2:4], Xn[:, 2:4]))
    assert new_q < 0.4 * old_q and new_v < 0.4 * old_v
    np.testing.assert_allclose(model.step(X, U)[:, 4:], Xn[:, 4:], rtol=0, atol=1e-14)
    # keep the commands away from the activation's rise/fall switch u == a (a kink)
    Xl, Ul = X[:10], np.clip(X[:10, 4:] + np.where(np.arange(6) % 2, 0.2, -0.2), 0.05, 0.95)
    A, B = model.linearize(Xl, Ul)
    A_fd, B_fd = _fd_jacobians(model.step, Xl, Ul)
    np.testing.assert_allclose(A, A_fd, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(B, B_fd, rtol=1e-5, atol=1e-6)
    Xr, _ = model.rollout_closed_loop(Xl[0], np.vstack([Xl, Xl[-1:]]), Ul, np.zeros_like(Ul),
                                      np.zeros((10, 6, 10)), np.ones(1))
    x = Xl[0]
    for t in range(10):
        x = model.step(x, Ul[t])
    np.testing.assert_allclose(Xr[0, -1], x, rtol=0, atol=1e-12)


def test_position_weight_of_the_plant_is_checked():
    class Odd(_SchemeUnaware):
        def position_weight(self, dt):
            return 2.0

    with pytest.raises(ValueError, match=r"plant.position_weight\(dt\)"):
        ilqg_ld.LearnedDynamics(Odd(arm_models.KawatoArm()), DT)


def test_fused_rollout_equals_step_loop(kawato_model):
    arm, model, _ = kawato_model
    rng = np.random.default_rng(4)
    X, U = _interior_trajectory(arm, rng, T=15)
    K = 0.1 * rng.standard_normal((15, 6, 4))
    k = 0.05 * rng.standard_normal((15, 6))
    alphas = np.array([1.0, 0.3, 0.01])
    Xr, Ur = model.rollout_closed_loop(X[0], X, U, k, K, alphas)
    for i, a in enumerate(alphas):
        x = X[0].copy()
        for t in range(15):
            u = np.clip(U[t] + a * k[t] + K[t] @ (x - X[t]), 0.0, 1.0)
            np.testing.assert_allclose(Ur[i, t], u, atol=1e-12)
            x = model.step(x, u)
        np.testing.assert_allclose(Xr[i, -1], x, atol=1e-10)


def test_learning_reduces_error_on_learned_data(kawato_model):
    arm, _, data = kawato_model
    model = ilqg_ld.LearnedDynamics(arm, DT)
    model.learn(data.X, data.U, data.X_next)
    X, U = _interior_trajectory(arm, np.random.default_rng(5), T=50)
    Xn = arm.step(X[:-1], U, DT)
    before = model.prediction_error(X[:-1], U, Xn)
    for _ in range(3):
        model.learn(X[:-1], U, Xn)
    assert model.prediction_error(X[:-1], U, Xn) < 0.7 * before


def test_confidence_coverage_and_config(kawato_model):
    arm, model, data = kawato_model
    conf = model.confidence(data.X[:10], data.U[:10])
    assert conf.shape == (10, 2) and np.all(conf > 0)
    w = model.w_max(data.X[:10], data.U[:10])
    assert w.shape == (10, 2) and np.all((w >= 0) & (w <= 1))
    # far away from every babbling sample, w_max (and so coverage) collapses
    far = data.X[:5].copy()
    far[:, 2:4] = 60.0
    assert model.coverage(data.X[:200], data.U[:200]) > model.coverage(far, data.U[:5])
    cfg = model.config()
    assert cfg["inputs"][4] == "u1" and cfg["target"] == "finite_difference"


def test_sensor_noise_is_seeded(kawato_model):
    arm, _, data = kawato_model
    Ys = []
    for _ in range(2):
        m = ilqg_ld.LearnedDynamics(arm, DT, sensor_noise=0.5, seed=11)
        Ys.append(m.targets(data.X[:50], data.X_next[:50]))
    np.testing.assert_array_equal(Ys[0], Ys[1])
    clean = (data.X_next[:50, 2:4] - data.X[:50, 2:4]) / DT
    assert 0.3 < np.std(Ys[0] - clean) < 0.7


def test_bad_input_is_rejected_and_model_unchanged(kawato_model):
    arm, model, data = kawato_model
    before = model.acceleration(data.X[:20], data.U[:20])
    n = model.n_updates_
    bad = data.X[:5].copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="X"):
        model.learn(bad, data.U[:5], data.X_next[:5])
    with pytest.raises(ValueError, match="U"):
        model.learn(data.X[:5], data.U[:4], data.X_next[:5])
    with pytest.raises(ValueError, match="rows"):
        model.linearize(data.X[:10], data.U[:5])
    with pytest.raises(ValueError, match="target"):
        ilqg_ld.LearnedDynamics(arm, DT, target="oracle")
    with pytest.raises(ValueError, match="dt"):
        ilqg_ld.LearnedDynamics(arm, 0.0)
    with pytest.raises(TypeError, match="lwpr_options"):
        ilqg_ld.LearnedDynamics(arm, DT, learner=model.learner, lwpr_options={"w_gen": 0.2})
    with pytest.raises(ValueError, match="exact"):
        ilqg_ld.LearnedDynamics(arm, DT, target="exact").learn(data.X[:5], data.U[:5],
                                                               data.X_next[:5])
    assert model.n_updates_ == n
    np.testing.assert_array_equal(model.acceleration(data.X[:20], data.U[:20]), before)


def test_custom_learner_plugs_in():
    class Linear:
        """A fixed linear map z -> W z: the smallest Learner."""

        def __init__(self):
            self.W = np.arange(20.0).reshape(2, 10) / 10
            self.num_rfs = [1, 1]

        def update(self, x, y):
            return self.predict(x)

        def partial_fit(self, X, Y):
            return self

        def predict(self, X):
            return np.asarray(X) @ self.W.T

        def predict_jacobian(self, X):
            X = np.atleast_2d(X)
            return self.predict(X), np.broadcast_to(self.W, (X.shape[0], 2, 10))

    arm = arm_models.KawatoArm()
    assert isinstance(Linear(), ilqg_ld.Learner)
    model = ilqg_ld.LearnedDynamics(arm, DT, learner=Linear())
    X, U = _interior_trajectory(arm, np.random.default_rng(6), T=5)
    A, B = model.linearize(X, U)
    np.testing.assert_allclose(A[:, 2:4, :], DT * np.broadcast_to(Linear().W[:, :4], (5, 2, 4))
                               + np.eye(4)[2:4])
    np.testing.assert_allclose(B[:, 2:4, :], DT * np.broadcast_to(Linear().W[:, 4:], (5, 2, 6)))
    assert model.coverage(X[:-1], U) is None


def test_two_rate_learner_linearize_config_and_defaults(kawato_model):
    arm, _, data = kawato_model
    slow_opts = ilqg_ld.default_lwpr_options(arm)
    fast_opts = ilqg_ld.default_fast_lwpr_options(arm)
    assert slow_opts["init_D"] == [10.0, 10.0, 4.0, 4.0] + [10.0] * 6
    assert fast_opts["init_D"] == [30.0, 30.0, 4.0, 4.0] + [10.0] * 6
    assert fast_opts["norm_out"] == [5.0, 5.0]
    assert {k: v for k, v in fast_opts.items() if k not in ("init_D", "norm_out")} == \
        {k: v for k, v in slow_opts.items() if k not in ("init_D", "norm_out")}
    tr = ilqg_ld.TwoRateLearner(ilqg_ld.LWPR(10, 2, **slow_opts),
                                ilqg_ld.LWPR(10, 2, **fast_opts))
    model = ilqg_ld.LearnedDynamics(arm, DT, tr)
    model.learn(data.X, data.U, data.X_next)
    tr.consolidate()
    # the fast model learns a perturbation of the babbled plant
    field = arm_models.ConstantField(2.0, [0.0, 1.0])
    X_next = arm.step(data.X[:800], data.U[:800], DT, field, 0.0)
    model.learn(data.X[:800], data.U[:800], X_next)
    assert np.all(tr.fast.num_rfs > 0)
    X, U = _interior_trajectory(arm, np.random.default_rng(12))
    A, B = model.linearize(X, U)
    A_fd, B_fd = _fd_jacobians(model.step, X[:-1], U)
    np.testing.assert_allclose(A, A_fd, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(B, B_fd, rtol=1e-5, atol=1e-7)
    # w_max / coverage come from the slow model, confidence from both
    w = model.w_max(X[:-1], U)
    np.testing.assert_array_equal(
        w, tr.slow.predict_conf(model.inputs(X[:-1], U), return_w_max=True)[2])
    assert model.confidence(X[:-1], U).shape == (20, 2)
    cfg = model.config()
    assert cfg["learner"] == "two-rate-lwpr" and cfg["learn_slow"] is False
    assert cfg["lwpr_options"]["init_D"] == slow_opts["init_D"]
    assert cfg["fast_lwpr_options"]["norm_out"] == [5.0, 5.0]
    import json
    json.dumps(cfg)
    assert ilqg_ld.LearnedDynamics(arm, DT).config()["learner"] == "lwpr"


def test_config_is_composed_from_the_learners_descriptions():
    """LearnedDynamics.config() reads the learners' config() hooks: an InputSubset's indices
    become input names, and a learner without the hook is named by its class."""
    arm = arm_models.KawatoArm()
    fast = ilqg_ld.InputSubset(ilqg_ld.LWPR(2, 2, norm_out=[5.0, 5.0]), (0, 1), 10)
    tr = ilqg_ld.TwoRateLearner(ilqg_ld.LWPR(10, 2, w_gen=0.3), fast)
    desc = tr.config()
    assert desc["kind"] == "two_rate" and desc["slow"]["params"]["w_gen"] == 0.3
    assert desc["fast"] == {"kind": "input_subset", "indices": [0, 1], "n_in": 10,
                            "learner": fast.learner.config()}
    cfg = ilqg_ld.LearnedDynamics(arm, DT, tr).config()
    assert cfg["learner"] == "two-rate-lwpr" and cfg["fast_inputs"] == ["q1", "q2"]
    assert cfg["fast_lwpr_options"]["norm_out"] == [5.0, 5.0]
    assert cfg["lwpr_options"]["w_gen"] == 0.3 and cfg["learn_slow"] is True

    class Plain(ZeroLearner):  # a Learner without the config hook
        pass

    cfg = ilqg_ld.LearnedDynamics(arm, DT, Plain(10)).config()
    assert cfg["learner"] == "Plain" and cfg["lwpr_options"] is None
    assert "fast_inputs" not in cfg
    cfg = ilqg_ld.LearnedDynamics(arm, DT, ilqg_ld.TwoRateLearner(Plain(10), Plain(10))).config()
    assert cfg["learner"] == "TwoRateLearner" and "fast_inputs" not in cfg


def test_n_updates_is_a_deprecated_alias(kawato_model):
    _, model, _ = kawato_model
    with pytest.warns(DeprecationWarning, match="n_updates_"):
        assert model.n_updates == model.n_updates_ > 0


def test_exact_target_is_the_plant_at_the_learner_inputs():
    # target="exact" learns plant.dynamics where the learner sees the step: at the force
    # activation abar on MuJoCo (not at a_k), at the state itself on the Kawato arm; the
    # babbling (scenarios._setup.build_model) and the trials (run_trial) share this method
    rng = np.random.default_rng(11)
    mj = arm_models.MujocoArm()
    X, U = _interior_trajectory(mj, rng, T=12)
    model = ilqg_ld.LearnedDynamics(mj, DT, learner=arm_models.PlantPrior(mj), target="exact")
    Xa = X[:-1].copy()
    Xa[:, 4:] = mj.force_activation(Xa[:, 4:], U, DT)
    np.testing.assert_allclose(model.exact_qddot(X[:-1], U),
                               np.asarray(mj.dynamics(Xa, U))[:, 2:4], rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.exact_qddot(X[:-1], U), model.acceleration(X[:-1], U),
                               rtol=0, atol=1e-12)
    assert np.abs(model.exact_qddot(X[:-1], U)
                  - np.asarray(mj.dynamics(X[:-1], U))[:, 2:4]).max() > 1e-3
    kaw = arm_models.KawatoArm()
    Uk = rng.uniform(0, 1, (8, 6))
    Xk = kaw.rollout(kaw.default_state(), Uk, DT)[:-1]
    field = arm_models.ConstantField(2.0, [1.0, -0.5])
    np.testing.assert_array_equal(
        ilqg_ld.LearnedDynamics(kaw, DT, target="exact").exact_qddot(Xk, Uk, field),
        np.asarray(kaw.dynamics(Xk, Uk, field))[:, 2:4])
