"""arm_models.MotorNoise: levels, streams, common random numbers, and the study switch."""
import numpy as np
import pytest
from scipy.stats import norm

import scenarios
from arm_models import MotorNoise
from scenarios import _setup as S
from scenarios._trial import execute


def test_apply_is_the_documented_formula():
    nz = MotorNoise(0.3, 0.02, correlation_s=0.0)
    d = nz.draws(4, (1, 2), 10, 3, 0.01)
    u = np.array([0.0, 0.5, 0.99])
    lo, hi = np.zeros(3), np.ones(3)
    for k in range(10):
        want = np.clip(u * (1 + 0.3 * d.eta[k]) + 0.02 * d.nu[k], lo, hi)
        np.testing.assert_array_equal(nz.apply(u, d, k, lo, hi), want)


def test_streams_are_keyed_and_reproducible():
    nz = MotorNoise(0.3, 0.02, correlation_s=0.05)
    a = nz.draws(0, (1, 3), 50, 6, 0.01)
    np.testing.assert_array_equal(a.eta, nz.draws(0, (1, 3), 50, 6, 0.01).eta)
    assert not np.array_equal(a.eta, nz.draws(0, (1, 4), 50, 6, 0.01).eta)
    assert not np.array_equal(a.eta, nz.draws(1, (1, 3), 50, 6, 0.01).eta)


def test_white_noise_scales_with_the_step_and_ou_is_unit_variance():
    white = MotorNoise(0.1, 0.0, correlation_s=0.0)
    d = white.draws(0, (1,), 20000, 2, 0.0025)
    assert np.std(d.eta) == pytest.approx(2.0, rel=0.03)  # sqrt(0.01 / 0.0025)
    ou = MotorNoise(0.1, 0.0, correlation_s=0.05)
    d = ou.draws(0, (1,), 20000, 2, 0.01)
    assert np.std(d.eta) == pytest.approx(1.0, rel=0.05)
    rho = np.corrcoef(d.eta[:-1, 0], d.eta[1:, 0])[0, 1]
    assert rho == pytest.approx(np.exp(-0.01 / 0.05), abs=0.02)


def test_clipped_mean_matches_the_truncation_formula():
    # E[clip(X, 0, 1)] for X ~ N(mu, s^2): the bias of noise at the command bounds
    nz = MotorNoise(0.0, 0.2, correlation_s=0.0)
    d = nz.draws(0, (9,), 200000, 1, 0.01)
    mu, s = 0.05, 0.2
    got = np.mean([nz.apply(np.array([mu]), d, k, np.zeros(1), np.ones(1))[0]
                   for k in range(0, 200000, 4)])
    a, b = -mu / s, (1 - mu) / s
    want = mu * (norm.cdf(b) - norm.cdf(a)) + s * (norm.pdf(a) - norm.pdf(b)) + (1 - norm.cdf(b))
    assert got == pytest.approx(want, abs=3e-3)


@pytest.mark.parametrize("kw, match", [({"signal_dependent": -0.1}, "signal_dependent"),
                                       ({"constant": float("nan")}, "constant"),
                                       ({"reference_dt": 0.0}, "reference_dt")])
def test_bad_levels_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        MotorNoise(**kw)


def test_noise_settings_validate_and_switch_off():
    with pytest.raises(ValueError, match="noise.learner_sees"):
        scenarios.NoiseSettings(learner_sees="sensed")
    with pytest.raises(TypeError, match="noise.enabled"):
        scenarios.NoiseSettings(enabled="yes")
    assert scenarios.NoiseSettings(enabled=False).motor_noise() is None
    assert scenarios.NoiseSettings(signal_dependent=0.0, constant=0.0).motor_noise() is None


def test_common_random_numbers_give_identical_executions():
    study = scenarios.Study.default()
    plant = S.make_plant(study)
    task = S.make_task(study, plant)
    res, _ = scenarios._trial.plan(S.analytic_problem(task), task.x0,
                                   np.full((study.n_steps, plant.n_u), 0.1),
                                   S.solver_options(study))
    nz = study.noise.motor_noise()
    d = S.noise_draws(study, plant.n_u, S.NOISE_TRIAL, 3)
    X1, U1 = execute(plant, res, task.x0, study.dt, None, motor_noise=nz, noise_draws=d)
    X2, U2 = execute(plant, res, task.x0, study.dt, None, motor_noise=nz,
                     noise_draws=S.noise_draws(study, plant.n_u, S.NOISE_TRIAL, 3))
    np.testing.assert_array_equal(X1, X2)
    X0, _ = execute(plant, res, task.x0, study.dt, None)
    assert np.abs(X1 - X0).max() > 1e-4  # the noise acts
    # another learner's settings do not change the draws
    other = study.replace(learner={"fast_inputs": "all"})
    np.testing.assert_array_equal(d.eta, S.noise_draws(other, plant.n_u, S.NOISE_TRIAL, 3).eta)


@pytest.mark.parametrize("field", [None, "curl:0.25"])
def test_probe_executions_are_the_sequential_executions(field):
    from scenarios._trial import execute_probes

    study = scenarios.Study.default()
    plant = S.make_plant(study)
    task = S.make_task(study, plant)
    fld = None if field is None else S.make_field(study.replace(field=field).field, task)
    res, _ = scenarios._trial.plan(S.analytic_problem(task, fld), task.x0,
                                   np.full((study.n_steps, plant.n_u), 0.1),
                                   S.solver_options(study))
    nz = study.noise.motor_noise()
    draws = [S.noise_draws(study, plant.n_u, S.NOISE_PROBE, 7, m) for m in range(4)]
    Xb, Ub = execute_probes(plant, res, task.x0, study.dt, fld, nz, draws)
    assert Xb.shape == (4, study.n_steps + 1, plant.n_x) and Ub.shape == (4, study.n_steps, 6)
    for m, d in enumerate(draws):
        X, U = execute(plant, res, task.x0, study.dt, fld, motor_noise=nz, noise_draws=d)
        np.testing.assert_allclose(Xb[m], X, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Ub[m], U, rtol=0, atol=1e-12)
    assert np.abs(Xb[0] - Xb[1]).max() > 1e-4  # different draws, different executions
    with pytest.raises(ValueError, match="draws"):
        execute_probes(plant, res, task.x0, study.dt, fld, nz, [])
    short = S.noise_draws(study.replace(horizon_s=0.3), plant.n_u, S.NOISE_PROBE, 7, 0)
    with pytest.raises(ValueError, match="shape"):
        execute_probes(plant, res, task.x0, study.dt, fld, nz, [short])


def test_probe_draws_setting_is_validated():
    assert scenarios.NoiseSettings().probe_draws == 20
    with pytest.raises(ValueError, match="noise.probe_draws"):
        scenarios.NoiseSettings(probe_draws=-1)
    with pytest.raises(TypeError, match="noise.probe_draws"):
        scenarios.NoiseSettings(probe_draws=2.5)
