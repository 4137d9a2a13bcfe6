"""ilqg_ld.TrialRegression against a direct least-squares computation, and the
Jacobian offset of LearnedDynamics.linearize."""
import numpy as np
import pytest

from ilqg_ld import TrialRegression


def _trials(C_true, n_tr=8, T=12, n_in=3, seed=0, offset=0.0):
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.standard_normal((T, n_in)), axis=0)
    out = []
    for i in range(n_tr):
        Z = path + 0.1 * rng.standard_normal((T, n_in))
        Y = np.einsum("toi,ti->to", C_true, Z - path) + offset + np.sin(path[:, :2])
        out.append((Z, Y))
    return path, out


def test_recovers_a_time_varying_linear_error_exactly_without_ridge():
    T, n_in = 12, 3
    C_true = np.random.default_rng(1).standard_normal((T, 2, n_in))
    C_true[:] = C_true[0]  # constant over the pooled window, so pooling is exact
    path, trials = _trials(C_true)
    reg = TrialRegression(n_in, 2, T, memory=8, window=2, ridge=0.0)
    for Z, Y in trials:
        reg.add_trial(Z, Y, 1.0)
    C = reg.offsets(lambda Z: np.zeros((Z.shape[0], 2)))
    # direct least squares on the centred pooled rows of step 5
    Zs = np.stack([t[0] for t in trials]); Ys = np.stack([t[1] for t in trials])
    D = (Zs - Zs.mean(0))[:, 3:8].reshape(-1, n_in)
    R = (Ys - Ys.mean(0))[:, 3:8].reshape(-1, 2)
    want = np.linalg.lstsq(D, R, rcond=None)[0].T
    np.testing.assert_allclose(C[5], want, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(C[5], C_true[5], rtol=1e-8)  # the error is exactly linear


def test_ridge_shrinks_towards_no_correction_and_few_trials_give_none():
    T, n_in = 6, 3
    C_true = np.ones((T, 2, n_in))
    _, trials = _trials(C_true, n_tr=6, T=T)
    reg0 = TrialRegression(n_in, 2, T, memory=6, ridge=0.0)
    reg1 = TrialRegression(n_in, 2, T, memory=6, ridge=10.0)
    zero = lambda Z: np.zeros((Z.shape[0], 2))  # noqa: E731
    assert np.all(reg0.offsets(zero) == 0.0)  # no trials yet
    reg0.add_trial(*trials[0], 1.0)
    assert np.all(reg0.offsets(zero) == 0.0)  # one trial: no across-trial variation
    for Z, Y in trials:
        reg1.add_trial(Z, Y, 1.0)
    for Z, Y in trials[1:]:
        reg0.add_trial(Z, Y, 1.0)
    assert np.linalg.norm(reg1.offsets(zero)) < 0.5 * np.linalg.norm(reg0.offsets(zero))


def test_a_changed_dynamics_clears_the_memory():
    reg = TrialRegression(2, 2, 4, memory=3, reset_factor=3.0)
    Z, Y = np.zeros((4, 2)), np.zeros((4, 2))
    for e in (1.0, 1.2, 0.9):
        reg.add_trial(Z, Y, e)
    assert reg.n_trials_ == 3
    reg.add_trial(Z, Y, 10.0)
    assert reg.n_trials_ == 1 and reg.n_resets_ == 1


@pytest.mark.parametrize("bad, match", [((np.zeros((3, 2)), np.zeros((4, 2)), 1.0), "Z"),
                                        ((np.zeros((4, 2)), np.full((4, 2), np.nan), 1.0), "Y"),
                                        ((np.zeros((4, 2)), np.zeros((4, 2)), -1.0), "error")])
def test_bad_trials_are_refused_and_leave_the_memory(bad, match):
    reg = TrialRegression(2, 2, 4)
    reg.add_trial(np.zeros((4, 2)), np.zeros((4, 2)), 1.0)
    with pytest.raises(ValueError, match=match):
        reg.add_trial(*bad)
    assert reg.n_trials_ == 1


def test_linearize_offset_enters_the_velocity_rows():
    import arm_models
    from ilqg_ld import LWPR, LearnedDynamics

    plant = arm_models.KawatoArm()
    model = LearnedDynamics(plant, 0.01, LWPR(10, 2))
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0.5, 1.0, (6, 2)), rng.normal(0, 0.5, (6, 2))])
    U = rng.uniform(0, 1, (5, 6))
    model.learn(X[:-1], U, X[1:])
    off = rng.standard_normal((5, 2, 10))
    A0, B0 = model.linearize(X, U)
    A1, B1 = model.linearize(X, U, jacobian_offset=off)
    np.testing.assert_allclose(A1[:, 2:4] - A0[:, 2:4], 0.01 * off[:, :, :4], atol=1e-15)
    np.testing.assert_allclose(B1[:, 2:4] - B0[:, 2:4], 0.01 * off[:, :, 4:], atol=1e-15)
    np.testing.assert_array_equal(A1[:, :2], A0[:, :2])
