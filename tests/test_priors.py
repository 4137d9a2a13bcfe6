"""PlantPrior and InputSubset: values, Jacobians against exact references, bad input."""
from __future__ import annotations

import numpy as np
import pytest

import arm_models
import ilqg_ld
from _derivatives import casadi_jacobians

DT = 0.01


def _kawato_inputs(rng, n):
    q = np.radians([50.0, 60.0]) + 0.3 * rng.standard_normal((n, 2))
    return np.c_[q, rng.standard_normal((n, 2)), rng.uniform(0.05, 0.95, (n, 6))]


def test_plant_prior_is_the_unperturbed_acceleration_with_exact_jacobian():
    arm = arm_models.KawatoArm()
    prior = arm_models.PlantPrior(arm)
    assert isinstance(prior, ilqg_ld.Learner) and prior.n_in == 10 and prior.num_rfs == [0, 0]
    Z = _kawato_inputs(np.random.default_rng(0), 6)
    np.testing.assert_allclose(prior.predict(Z), arm.acceleration(Z[:, :2], Z[:, 2:4], Z[:, 4:]),
                               rtol=0, atol=1e-12)
    Y, J = prior.predict_jacobian(Z)
    assert J.shape == (6, 2, 10)
    np.testing.assert_array_equal(Y, prior.predict(Z))
    f = arm.casadi_continuous()  # exact derivatives of the same right-hand side
    for z, Jz in zip(Z, J):
        A, B = casadi_jacobians(lambda x, u: f(x, u)[2:4], 4, 6, z[:4], z[4:])
        np.testing.assert_allclose(Jz, np.c_[A, B], rtol=1e-6, atol=1e-5)


def test_plant_prior_of_an_activation_plant_and_at_the_command_bounds():
    arm = arm_models.TodorovLiArm()
    prior = arm_models.PlantPrior(arm)
    rng = np.random.default_rng(1)
    Z = np.c_[np.radians([50.0, 60.0]) + 0.2 * rng.standard_normal((4, 2)),
              rng.standard_normal((4, 2)), rng.uniform(0.1, 0.9, (4, 6))]
    np.testing.assert_allclose(prior.predict(Z), arm.acceleration(Z[:, :2], Z[:, 2:4], Z[:, 4:]),
                               rtol=0, atol=1e-12)
    _, J = prior.predict_jacobian(Z)
    h = 1e-6
    for i in range(10):
        e = np.zeros(10)
        e[i] = h
        np.testing.assert_allclose(J[:, :, i], (prior.predict(Z + e) - prior.predict(Z - e)) / (2 * h),
                                   rtol=1e-5, atol=1e-5)
    # commands at the bounds are differenced one-sided (the plant would clip them)
    kaw = arm_models.PlantPrior(arm_models.KawatoArm(control_bounds="raise"))
    Zb = _kawato_inputs(rng, 3)
    Zb[:, 4] = 0.0
    Zb[:, 5] = 1.0
    _, Jb = kaw.predict_jacobian(Zb)
    assert np.all(np.isfinite(Jb))


def test_plant_prior_differences_activations_one_sided_at_their_bounds():
    # MuJoCo clips activations to [0, 1] and its muscle force is linear in them: at a silent
    # (a = 0) or saturated (a = 1) muscle the derivative is the one-sided one from inside the
    # box (a central difference would average it with the flat clipped side and halve it)
    arm = arm_models.MujocoArm()
    rng = np.random.default_rng(4)
    Z = np.c_[np.radians([50.0, 60.0]) + 0.2 * rng.standard_normal((3, 2)),
              rng.standard_normal((3, 2)), rng.uniform(0.2, 0.8, (3, 6))]
    Z[:, [4, 7]] = 0.0
    Z[:, 9] = 1.0
    _, J = arm_models.PlantPrior(arm).predict_jacobian(Z)

    def qdd(Zb):
        return np.asarray(arm.dynamics(Zb, np.zeros((len(Zb), 6))))[:, 2:4]

    h = 1e-6
    for i, side in ((4, 1.0), (7, 1.0), (9, -1.0)):
        e = np.zeros(10)
        e[i] = side * h
        inside = (qdd(Z + e) - qdd(Z)) / (side * h)
        assert np.abs(inside).max() > 1e-3  # the muscle matters
        np.testing.assert_allclose(J[:, :, i], inside, rtol=1e-4, atol=1e-7)


def test_plant_prior_rejects_learning_and_bad_input():
    prior = arm_models.PlantPrior(arm_models.KawatoArm())
    with pytest.raises(TypeError, match="PlantPrior does not learn"):
        prior.update(np.zeros(10), np.zeros(2))
    with pytest.raises(TypeError, match="PlantPrior does not learn"):
        prior.partial_fit(np.zeros((3, 10)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="X"):
        prior.predict(np.zeros((3, 9)))
    with pytest.raises(TypeError, match="plant must be an arm_models plant"):
        arm_models.PlantPrior(object())
    with pytest.raises(ValueError, match="fd_step"):
        arm_models.PlantPrior(arm_models.KawatoArm(), fd_step=0.0)
    assert prior.rf_centers(1).shape == (0, 10)
    Y, conf, w = prior.predict_conf(np.zeros((3, 10)) + 0.5, return_w_max=True)
    assert Y.shape == (3, 2) and not conf.any() and np.all(w == 1.0)


def test_input_subset_sees_only_its_inputs():
    rng = np.random.default_rng(2)
    Z = _kawato_inputs(rng, 300)
    Y = np.c_[np.sin(Z[:, 0]) + Z[:, 1], np.cos(Z[:, 1])]
    inner = ilqg_ld.LWPR(2, 2, init_D=10.0)
    sub = ilqg_ld.InputSubset(inner, (0, 1), 10)
    assert isinstance(sub, ilqg_ld.Learner)
    ref = ilqg_ld.LWPR(2, 2, init_D=10.0)
    sub.partial_fit(Z, Y)
    ref.partial_fit(Z[:, :2], Y)
    np.testing.assert_array_equal(sub.predict(Z[:20]), ref.predict(Z[:20, :2]))
    Ys, J = sub.predict_jacobian(Z[:20])
    Yr, Jr = ref.predict_jacobian(Z[:20, :2])
    np.testing.assert_array_equal(Ys, Yr)
    np.testing.assert_array_equal(J[:, :, :2], Jr)
    assert J.shape == (20, 2, 10) and not np.any(J[:, :, 2:])
    c = sub.rf_centers(0)
    assert c.shape == (int(ref.num_rfs[0]), 10) and np.all(np.isnan(c[:, 2:]))
    np.testing.assert_array_equal(c[:, :2], ref.rf_centers(0))
    _, conf, w = sub.predict_conf(Z[:5], return_w_max=True)
    assert conf.shape == (5, 2) and w.shape == (5, 2)
    n_before = int(np.sum(sub.num_rfs))
    sub.update(Z[0], Y[0])
    assert int(np.sum(sub.num_rfs)) >= n_before


def test_input_subset_rejects_bad_indices():
    inner = ilqg_ld.LWPR(2, 2)
    with pytest.raises(ValueError, match="indices must be distinct"):
        ilqg_ld.InputSubset(inner, (0, 0), 10)
    with pytest.raises(ValueError, match=r"indices\[1\]"):
        ilqg_ld.InputSubset(inner, (0, 10), 10)
    with pytest.raises(ValueError, match="n_in = len"):
        ilqg_ld.InputSubset(inner, (0, 1, 2), 10)
    sub = ilqg_ld.InputSubset(inner, (2, 3), 10)
    with pytest.raises(ValueError, match="X"):
        sub.predict(np.zeros((2, 4)))


def test_prior_plus_subset_model_linearises_like_its_step():
    arm = arm_models.KawatoArm()
    fast = ilqg_ld.InputSubset(ilqg_ld.LWPR(2, 2, init_D=10.0), (0, 1), 10)
    learner = ilqg_ld.TwoRateLearner(arm_models.PlantPrior(arm), fast, learn_slow=False)
    model = ilqg_ld.LearnedDynamics(arm, DT, learner=learner)
    rng = np.random.default_rng(3)
    Z = _kawato_inputs(rng, 200)
    X, U = Z[:, :4], Z[:, 4:]
    field = arm_models.ConstantField(2.0, [0.6, -0.8])
    model.learn(X, U, arm.step(X, U, DT, field))  # the fast model learns the field's residual
    assert model.config()["learner"] == "prior-lwpr"
    assert model.coverage(X, U) == 1.0  # the prior covers every state
    assert model.confidence(X[:3], U[:3]).shape == (3, 2)
    assert model.config()["fast_inputs"] == ["q1", "q2"]
    Xt, Ut = X[:10], U[:10]
    A, B = model.linearize(Xt, Ut)
    h = 1e-6
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        np.testing.assert_allclose(A[:, :, i], (model.step(Xt + e, Ut) - model.step(Xt - e, Ut))
                                   / (2 * h), rtol=1e-5, atol=1e-6)
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        np.testing.assert_allclose(B[:, :, i], (model.step(Xt, Ut + e) - model.step(Xt, Ut - e))
                                   / (2 * h), rtol=1e-5, atol=1e-6)
    # the learned residual moves the prediction towards the plant in the field
    true = (arm.step(Xt, Ut, DT, field)[:, 2:4] - Xt[:, 2:4]) / DT
    prior_err = np.abs(arm.acceleration(Xt[:, :2], Xt[:, 2:4], Ut) - true).mean()
    assert np.abs(model.acceleration(Xt, Ut) - true).mean() < 0.5 * prior_err
    with pytest.raises(TypeError, match="as the slow model; got PlantPrior"):
        learner.save("unused.npz")
