"""BayesianLWR: the EM fixed point against the closed-form posterior, the mean-field variances,
kernel opening on a line, outlier rejection, the exact Jacobian against FD, and the API contract."""
from __future__ import annotations

import numpy as np
import pytest

import ilqg_ld
from ilqg_ld.learners._blwr import em_local_model
from _lwl_checks import (assert_jacobian_matches_fd, assert_unchanged, check_as_internal_model,
                         check_bad_input_leaves_model_unchanged, check_params,
                         check_pickle_copy, check_save_load, snapshot)

FIXED = dict(update_h=False, update_w=False, update_psi=False)


def closed_form(Xl, Y, h, psi_y, psi_z, sigma_b0):
    """Exact posterior of b in y = b' xbar + N(0, s / w_i), w_i = prod_m q_im, b_m ~ N(0,
    psi_zm sigma_b0) (m >= 1), flat intercept prior."""
    n, d = Xl.shape
    Xb = np.hstack([np.ones((n, 1)), Xl])
    w = np.prod(1.0 / (1.0 + h * Xl ** 2), axis=1)
    mus, covs = [], []
    for k in range(Y.shape[1]):
        s = psi_y[k] + psi_z[:, k].sum()
        L0 = np.diag(np.r_[0.0, 1.0 / (psi_z[1:, k] * sigma_b0)])
        A = L0 + (Xb * w[:, None]).T @ Xb / s
        mus.append(np.linalg.solve(A, (Xb * w[:, None]).T @ Y[:, k] / s))
        covs.append(np.linalg.inv(A))
    return np.stack(mus, 1), np.stack(covs)


@pytest.fixture(scope="module")
def lin_gauss():
    rng = np.random.default_rng(0)
    Xl = rng.uniform(-1, 1, (150, 3))
    Y = np.stack([np.sin(2 * Xl[:, 0]) + Xl[:, 1], Xl @ [0.5, -1.0, 2.0] + 0.3], 1)
    Y += 0.1 * rng.standard_normal(Y.shape)
    return Xl, Y


def test_em_fixed_point_is_the_closed_form_posterior_mean(lin_gauss):
    Xl, Y = lin_gauss
    h = np.array([2.0, 0.5, 1.0])
    psi_y = np.array([0.02, 0.05])
    psi_z = np.full((4, 2), 0.01)
    mu_exact, cov = closed_form(Xl, Y, h, psi_y, psi_z, 10.0)
    res = em_local_model(Xl, Y, h, mu=np.zeros((4, 2)), psi_y=psi_y, psi_z=psi_z, sigma_b0=10.0,
                         max_iter=5000, tol=1e-13, **FIXED)
    np.testing.assert_allclose(res["mu"], mu_exact, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(res["Sigma_b"], cov, rtol=1e-8, atol=1e-12)
    # mean-field variances never exceed the exact marginal variances
    ratio = res["var_b"].T / np.diagonal(cov, axis1=1, axis2=2)
    assert np.all(ratio <= 1 + 1e-12) and np.all(ratio > 0)
    # the closed-form option reaches the same fixed point at once
    res2 = em_local_model(Xl, Y, h, psi_y=psi_y, psi_z=psi_z, sigma_b0=10.0, max_iter=2,
                          exact_mean=True, **FIXED)
    np.testing.assert_allclose(res2["mu"], mu_exact, rtol=1e-10, atol=1e-12)


def test_model_with_fixed_bandwidths_stores_the_closed_form(lin_gauss):
    """Through the class: one model (w_gen tiny, no truncation), fixed h, w and psi."""
    Xl, Y = lin_gauss
    m = ilqg_ld.BayesianLWR(3, 2, init_h=[2.0, 0.5, 1.0], w_gen=1e-12, trunc=0.0,
                            sigma_b0=10.0, max_iter=5000, tol=1e-13, norm_out=[2.0, 1.0],
                            **FIXED).fit(Xl, Y)
    assert m.n_models_ == 1
    lm = m.local_models()
    c = lm["centre"][0]
    mu, _ = closed_form(Xl - c, Y / [2.0, 1.0], np.array([2.0, 0.5, 1.0]), lm["psi_y"][0],
                        lm["psi_z"][0], 10.0)
    np.testing.assert_allclose(lm["mu"][0], mu, rtol=1e-8, atol=1e-10)


def test_kernel_opens_monotonically_on_a_line():
    x = np.linspace(-1, 1, 100)[:, None]
    res = em_local_model(x, 2 * x + 1, np.array([10.0]), max_iter=300)
    hist = res["h_history"][:, 0]
    assert np.all(np.diff(hist) <= 0) and hist[-1] < 1e-3 * hist[0]


@pytest.mark.parametrize("likelihood", ["marginal", "complete"])
def test_outlier_is_down_weighted(likelihood):
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, (200, 1))
    y = x + 0.01 * rng.standard_normal((200, 1))
    y_out = y.copy()
    y_out[7] += 50 * 0.01
    kw = dict(likelihood=likelihood, update_h=False)
    with_out = em_local_model(x, y_out, np.array([1.0]), **kw)
    without = em_local_model(np.delete(x, 7, 0), np.delete(y, 7, 0), np.array([1.0]), **kw)
    assert with_out["w"][7] < 0.01 and np.median(with_out["w"]) > 0.3
    np.testing.assert_allclose(with_out["mu"], without["mu"], atol=1e-3)


@pytest.fixture(scope="module")
def trained():
    rng = np.random.default_rng(2)
    X = rng.uniform(-1, 1, (250, 2)) * [2.0, 0.5]
    Y = np.stack([np.sin(1.5 * X[:, 0]) + X[:, 1], X[:, 0] * X[:, 1]], 1) * [3.0, 1.0]
    m = ilqg_ld.BayesianLWR(2, 2, init_h=4.0, norm_in=[2.0, 0.5], norm_out=[3.0, 1.0],
                            max_iter=30).fit(X, Y + 0.05 * rng.standard_normal(Y.shape))
    return m, X, Y


def test_jacobian_matches_finite_differences(trained):
    m, X, _ = trained
    assert m.n_models_ >= 3
    Xq = np.random.default_rng(3).uniform(-1.2, 1.2, (15, 2)) * [2.0, 0.5]
    assert_jacobian_matches_fd(m, Xq, [2.0, 0.5], min_checked=15)


def test_prediction_and_variance_against_direct_blend(trained):
    m, X, Y = trained
    lm = m.local_models()
    x = np.array([0.3, -0.1])
    xn = x / [2.0, 0.5]
    d = xn - lm["centre"]
    w = np.prod(1 / (1 + lm["h"] * d ** 2), axis=1)
    xb = np.hstack([np.ones((len(d), 1)), d])
    yk = np.einsum("ri,rik->rk", xb, lm["mu"])
    y = w @ yk / w.sum()
    s = lm["psi_y"] + lm["psi_z"].sum(1)
    sig2 = s + np.einsum("ri,rkij,rj->rk", xb, lm["Sigma_b"], xb)
    var = w @ (sig2 + (yk - y) ** 2) / w.sum()
    np.testing.assert_allclose(m.predict(x), y * [3.0, 1.0], rtol=1e-12)
    Yv, v = m.predict_var(x)
    np.testing.assert_allclose(v, var * [9.0, 1.0], rtol=1e-12)
    _, conf, wmax = m.predict_conf(x[None], return_w_max=True)
    np.testing.assert_allclose(conf[0], np.sqrt(var) * [3.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(wmax[0, 0], w.max(), rtol=1e-12)
    # far from the data: no underflow to 0/0
    y_far, J_far = m.predict_jacobian(np.array([1e6, 1e6]))
    assert np.all(np.isfinite(y_far)) and np.all(np.isfinite(J_far))


def test_partial_fit_adds_models_where_uncovered(trained):
    import pickle

    m, X, Y = trained
    m2 = pickle.loads(pickle.dumps(m))
    r0 = m2.n_models_
    m2.partial_fit(np.array([[10.0, 3.0]]), np.array([[1.0, 2.0]]))
    assert m2.n_models_ == r0 + 1 and m2.n_updates_ == m.n_updates_ + 1
    # heavy-tailed weights: the other models still contribute a little
    np.testing.assert_allclose(m2.predict(np.array([10.0, 3.0])), [1.0, 2.0], atol=0.05)
    y = m2.update(np.array([0.2, 0.1]), np.array([0.0, 0.0]))
    assert y.shape == (2,)


def test_bad_input_and_empty_model(trained):
    import pickle

    m = pickle.loads(pickle.dumps(trained[0]))
    check_bad_input_leaves_model_unchanged(m, 2, 2)
    e = ilqg_ld.BayesianLWR(2, 1)
    np.testing.assert_array_equal(e.predict(np.zeros((2, 2))), 0.0)
    assert snapshot(e) is None
    with pytest.raises(ValueError, match="x"):
        e.update([np.inf, 0.0], [1.0])
    assert snapshot(e) is None


@pytest.mark.parametrize("name, value, exc", [
    ("init_h", 0.0, ValueError), ("w_gen", 1.0, ValueError), ("max_iter", 0, ValueError),
    ("h_clip", (1.0, 0.5), ValueError), ("likelihood", "x", ValueError),
    ("noise_prior", (1.0, -1.0), ValueError), ("update_h", 1, TypeError)])
def test_bad_hyperparameters_name_the_argument(name, value, exc):
    m = ilqg_ld.BayesianLWR(2, 1, **{name: value})
    with pytest.raises(exc, match=name):
        m.update(np.zeros(2), [0.0])
    assert snapshot(m) is None


def test_pickle_save_load_params_determinism(trained, tmp_path):
    m, X, Y = trained
    check_pickle_copy(m, X[:10])
    check_save_load(m, X[:5] + 0.01, Y[:5], X[:10], tmp_path)
    check_params(ilqg_ld.BayesianLWR, (2, 2), {"n_in": 3, "norm_out": 2.0}, X[:10], Y[:10])
    a = ilqg_ld.BayesianLWR(2, 2, max_iter=10).fit(X[:60], Y[:60])
    b = ilqg_ld.BayesianLWR(2, 2, max_iter=10).fit(X[:60], Y[:60])
    assert_unchanged(snapshot(a), b)
    assert a.config()["kind"] == "blwr"


def test_usable_as_the_internal_model_of_an_arm():
    check_as_internal_model(ilqg_ld.BayesianLWR(10, 2, norm_in=[1, 1, 4, 4] + [1] * 6,
                                                norm_out=[30, 30], init_h=1.0, max_iter=20),
                            n_samples=200)
