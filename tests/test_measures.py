"""Per-trial measures against hand-computed geometry (project-defined measures)."""
from __future__ import annotations

import numpy as np
import pytest

from scenarios import _measures as M

# A reach along +y: e = (0, 1), e_perp = e rotated +90 deg = (-1, 0), so "left" is -x.
PS = np.array([0.0, 0.4])
PT = np.array([0.0, 0.6])


def _bowed(amplitude, n=51):
    s = np.linspace(0.0, 1.0, n)
    return np.stack([-amplitude * np.sin(np.pi * s), 0.4 + 0.2 * s], axis=1)


def test_reach_frame_left_normal():
    e, e_perp = M.reach_frame(PS, PT)
    np.testing.assert_allclose(e, [0.0, 1.0])
    np.testing.assert_allclose(e_perp, [-1.0, 0.0])
    with pytest.raises(ValueError, match="differ"):
        M.reach_frame(PS, PS)


def test_mpd_sign_and_size():
    # bowing to -x is to the left of a +y reach: positive MPD
    assert M.mpd(_bowed(0.03), PS, PT) == pytest.approx(0.03)
    assert M.mpd(_bowed(-0.02), PS, PT) == pytest.approx(-0.02)
    # the signed value of largest magnitude, not the largest value
    hand = _bowed(0.01)
    hand[40, 0] = 0.05  # 5 cm to the right
    assert M.mpd(hand, PS, PT) == pytest.approx(-0.05)


def test_deviation_from_path_is_time_aligned_and_signed():
    ref = _bowed(0.03)
    hand = _bowed(0.05)
    assert M.deviation_from_path(hand, ref, PS, PT) == pytest.approx(0.02)
    assert M.deviation_from_path(ref, hand, PS, PT) == pytest.approx(-0.02)
    # a pure along-track time shift has no perpendicular component
    shifted = ref.copy()
    shifted[:, 1] += 0.01
    assert M.deviation_from_path(shifted, ref, PS, PT) == pytest.approx(0.0, abs=1e-15)
    assert M.path_gap(shifted, ref) == pytest.approx(0.01)
    with pytest.raises(ValueError, match="time-aligned"):
        M.deviation_from_path(hand[:-1], ref, PS, PT)


def test_endpoint_joint_speed_and_cost():
    hand = _bowed(0.03)
    hand[-1] = PT + [0.003, -0.004]
    assert M.endpoint_error(hand, PT) == pytest.approx(0.005)
    X = np.zeros((3, 4))
    X[-1] = [1.0, 2.0, 0.3, 0.4]
    assert M.joint_error(X, [1.0, 1.0]) == pytest.approx(1.0)
    assert M.final_speed(X) == pytest.approx(0.5)
    U = np.full((2, 6), 0.5)
    # w_p*1 + w_v*0.25 + w_e*dt*sum(u^2) = 10 + 0.25*2 + 0.1*0.01*3
    assert M.trajectory_cost(X, U, [1.0, 1.0], (10.0, 2.0, 0.1), 0.01) == pytest.approx(10.503)
    with pytest.raises(ValueError, match="rows"):
        M.trajectory_cost(X, U[:1], [1.0, 1.0], (1, 1, 1), 0.01)


def test_coactivation_and_bounds():
    U = np.zeros((4, 6))
    U[:, 0] = 0.6  # SF
    U[:, 1] = 0.2  # SE -> min 0.2 per step
    U[:2, 4] = 1.0  # BF alone: no co-activation
    assert M.coactivation_index(U, 0.01) == pytest.approx(4 * 0.2 * 0.01)
    assert M.bound_share(U, 0.0, 1.0) == pytest.approx((24 - 8) / 24)  # only the 0.6/0.2 entries are interior


def test_peak_speed_error():
    hand = _bowed(0.03)
    # peak speed of a sine-bowed path with uniform y is at the ends (x speed max), so
    # check it against a direct computation instead of a closed form
    speed = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    k = int(np.argmax(speed))
    d = -hand[:, 0]
    got = M.perpendicular_error_at_peak_speed(hand, PS, PT, 0.01)
    assert got == pytest.approx(0.5 * (d[k] + d[k + 1]))


def test_fit_exponential_recovers_time_constant():
    j = np.arange(20.0)
    y = 0.002 + 0.05 * np.exp(-j / 3.0)
    fit = M.fit_exponential(y)
    assert fit["ok"]
    assert fit["tau_trials"] == pytest.approx(3.0, rel=1e-4)
    assert fit["a"] == pytest.approx(0.002, abs=1e-6)
    assert fit["r2"] == pytest.approx(1.0, abs=1e-9)


def test_fit_r2_is_the_coefficient_of_determination():
    j = np.arange(12.0)
    y = 0.01 + 0.04 * np.exp(-j / 2.0) + np.random.default_rng(0).normal(0, 2e-3, j.size)
    fit = M.fit_exponential(y)
    pred = fit["a"] + fit["b"] * np.exp(-j / fit["tau_trials"])
    direct = 1 - np.sum((y - pred) ** 2) / np.sum((y - y.mean()) ** 2)
    assert fit["r2"] == pytest.approx(direct, rel=1e-12)
    assert M.learning_curve_fit(y)["accepted"]


@pytest.mark.parametrize("y, reason", [
    ([0.05, 0.004, 0.006, 0.003, 0.005, 0.004], "a step"),        # back after one trial
    ([0.02, 0.001, 0.03, 0.002, 0.025, 0.001, 0.02], "R^2"),      # no learning curve
    ([0.02, 0.02, 0.02, 0.02], "flat"),
    ([0.03, 0.02, 0.01], "needs >= 4"),
    ([0.03, np.nan, 0.01, 0.0], "non-finite"),
    (0.05 - 0.001 * np.arange(10.0), "no decay within the phase"),  # a straight line
])
def test_learning_curve_fit_refuses_what_is_not_an_exponential(y, reason):
    fit = M.learning_curve_fit(y)
    assert not fit["accepted"] and reason in fit["reason"]


class _Fixed:
    """A non-learning 'learner' whose values come from its predict_jacobian."""

    num_rfs = [0, 0]

    def update(self, x, y):
        return y

    def partial_fit(self, X, Y):
        return self

    def predict(self, Z):
        return self.predict_jacobian(Z)[0]


def test_model_quality_is_zero_for_an_exact_learner_and_large_for_a_biased_one():
    import arm_models
    import ilqg_ld

    plant = arm_models.KawatoArm()

    class Exact(_Fixed):
        """A 'learner' that knows the plant: model_quality must report ~0 error."""

        def __init__(self, bias=0.0):
            self.bias = bias

        def predict_jacobian(self, Z):
            Z = np.atleast_2d(Z)
            y = plant.dynamics(Z[:, :4], Z[:, 4:])[:, 2:4]
            J = np.empty((len(Z), 2, 10))
            for i in range(10):
                d = np.zeros(10)
                d[i] = 1e-6
                J[:, :, i] = (plant.dynamics((Z + d)[:, :4], (Z + d)[:, 4:])[:, 2:4]
                              - plant.dynamics((Z - d)[:, :4], (Z - d)[:, 4:])[:, 2:4]) / 2e-6
            return y * (1 + self.bias), J * (1 + self.bias)

    rng = np.random.default_rng(0)
    U = rng.uniform(0, 1, (20, 6))
    X = plant.rollout(plant.default_state(), U, 0.01)
    exact = ilqg_ld.LearnedDynamics(plant, 0.01, Exact())
    q = M.model_quality(exact, plant, X, U)
    assert q["n_points"] == 20
    assert q["value_rel_rmse"] < 1e-12
    assert q["jacobian_rel_error_state"] < 1e-6 and q["jacobian_rel_error_command"] < 1e-6
    biased = ilqg_ld.LearnedDynamics(plant, 0.01, Exact(bias=0.2))
    qb = M.model_quality(biased, plant, X, U)
    assert abs(qb["value_rel_rmse"] - 0.2) < 1e-9
    assert abs(qb["jacobian_rel_error_command"] - 0.2) < 1e-6


def test_model_quality_takes_one_sided_derivatives_at_the_command_bounds():
    # the plant clips u to [0, 1]; the reference Jacobian is that of the casadi model (not
    # clipped), which the planner linearises: a learner equal to it has zero error even where
    # muscles are silent (u = 0) or saturated (u = 1), as on effort-optimal reaches
    import arm_models
    import ilqg_ld

    plant = arm_models.KawatoArm()
    dt = 0.01
    f = plant.casadi_dynamics(dt)

    class Analytic(_Fixed):
        def predict_jacobian(self, Z):
            import casadi as ca

            Z = np.atleast_2d(Z)
            x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 6)
            acc = (f(x, u)[2:4] - x[2:4]) / dt
            jf = ca.Function("j", [x, u], [acc, ca.jacobian(acc, ca.vertcat(x, u))])
            out = [jf(z[:4], z[4:]) for z in Z]
            return (np.array([np.asarray(a).ravel() for a, _ in out]),
                    np.array([np.asarray(j) for _, j in out]))

    rng = np.random.default_rng(1)
    U = rng.uniform(0, 1, (12, 6))
    U[:, [0, 3]] = 0.0
    U[:, 5] = 1.0
    X = plant.rollout(plant.default_state(), U, dt)
    q = M.model_quality(ilqg_ld.LearnedDynamics(plant, dt, Analytic()), plant, X, U)
    assert q["value_rel_rmse"] < 1e-9
    assert q["jacobian_rel_error_state"] < 1e-6 and q["jacobian_rel_error_command"] < 1e-6
