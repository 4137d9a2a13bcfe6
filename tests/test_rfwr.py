"""RFWR: local models against batch weighted least squares, exact Jacobians against finite
differences, the metric gradient against finite differences, and the API contract."""
from __future__ import annotations

import numpy as np
import pytest

import ilqg_ld
from _lwl_checks import (assert_jacobian_matches_fd, assert_unchanged, check_as_internal_model,
                         check_bad_input_leaves_model_unchanged, check_params,
                         check_pickle_copy, check_save_load, snapshot)


def cross(X):
    return np.maximum.reduce([np.exp(-10 * X[:, 0] ** 2), np.exp(-50 * X[:, 1] ** 2),
                              1.25 * np.exp(-5 * (X ** 2).sum(1))])


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (400, 2))
    Y = np.stack([cross(X), X[:, 0] * X[:, 1]], 1) + 0.05 * rng.standard_normal((400, 2))
    return X * [2.0, 0.5], Y * [3.0, 1.0]


@pytest.fixture(scope="module")
def trained(data):
    X, Y = data
    return ilqg_ld.RFWR(2, 2, init_D=25.0, init_alpha=100.0, w_gen=0.2, diag_only=False,
                        norm_in=[2.0, 0.5], norm_out=[3.0, 1.0]).fit(X, Y, n_epochs=4, seed=1)


@pytest.fixture(scope="module")
def trained_diag(data):
    X, Y = data
    return ilqg_ld.RFWR(2, 2, init_D=[20.0, 30.0], w_gen=0.2, norm_in=[2.0, 0.5],
                        norm_out=[3.0, 1.0]).fit(X, Y, n_epochs=4, seed=1)


@pytest.mark.parametrize("lam", [1.0, 0.99])
def test_local_model_is_batch_weighted_least_squares(lam):
    """Augmented RLS with fixed forgetting equals the forgetting-weighted batch WLS solution
    including the prior term lambda^m P0^-1 (beta0: intercept = creating target)."""
    rng = np.random.default_rng(0)
    n, nout, m = 3, 2, 60
    X = rng.uniform(-1, 1, (m + 1, n))
    Y = X @ rng.standard_normal((n, nout)) + np.sin(X[:, :nout] * 3) + 0.1
    p0 = 1e4
    D = 0.3 * np.eye(n)
    model = ilqg_ld.RFWR(n, nout, init_D=0.3, update_D=False, w_gen=1e-8, w_prune=1.0,
                         init_lambda=lam, final_lambda=lam, tau_lambda=1.0, init_P=p0)
    model.partial_fit(X, Y)
    rf = model.receptive_fields()
    assert rf["centre"].shape[0] == 1
    c = X[0]
    Xh = np.hstack([X[1:] - c, np.ones((m, 1))])
    w = np.exp(-0.5 * np.einsum("ij,jk,ik->i", X[1:] - c, D, X[1:] - c))
    f = lam ** np.arange(m - 1, -1, -1) * w
    beta0 = np.zeros((n + 1, nout))
    beta0[n] = Y[0]
    A = (Xh * f[:, None]).T @ Xh + lam ** m / p0 * np.eye(n + 1)
    b = (Xh * f[:, None]).T @ Y[1:] + lam ** m / p0 * beta0
    beta = np.linalg.solve(A, b)
    np.testing.assert_allclose(rf["beta"][0], beta, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(rf["P"][0], np.linalg.inv(A), rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(rf["W"][0], f.sum(), rtol=1e-12)


def test_press_identity_of_each_rls_step():
    """After each RLS step the posterior error is e_cv (1 - h), h = w xh' P_new xh."""
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (30, 2))
    Y = np.sin(2 * X) + 0.1 * rng.standard_normal((30, 2))
    model = ilqg_ld.RFWR(2, 2, init_D=0.5, update_D=False, w_gen=1e-8, w_prune=1.0,
                         init_P=1e3)
    model.update(X[0], Y[0])
    for x, y in zip(X[1:], Y[1:]):
        old = model.receptive_fields()
        model.update(x, y)
        new = model.receptive_fields()
        xh = np.append(x - old["centre"][0], 1.0)
        e_cv = y - old["beta"][0].T @ xh
        e = y - new["beta"][0].T @ xh
        h = new["w"][0] * xh @ new["P"][0] @ xh
        np.testing.assert_allclose(e, e_cv * (1 - h), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("diag", [True, False])
def test_metric_gradient_terms_against_finite_differences(diag):
    """dw/dM (dJ1/dw = 1, no penalty) and dJ2/dM (w/W' = 1) against FD of w(M) and
    (gamma/N) sum D^2 with D = M'M, upper-triangular (or diagonal) M."""
    from ilqg_ld.learners import _rfwr_kernels as K

    rng = np.random.default_rng(2)
    n = 4
    M = np.triu(rng.uniform(0.5, 2.0, (n, n)))
    if diag:
        M = np.diag(np.diag(M))
    dx = rng.uniform(-0.5, 0.5, n)
    gamma = 0.3

    def w_of(Mx):
        return np.exp(-0.5 * dx @ Mx.T @ Mx @ dx)

    def j2_of(Mx):
        return gamma / n * np.sum((Mx.T @ Mx) ** 2)

    D = M.T @ M
    w = w_of(M)
    G_w = np.zeros((n, n))
    G_p = np.zeros((n, n))
    K.metric_gradient(M, D, dx, -0.5 * w, 1.0, 0.0, 0.0, 1, diag, G_w)
    K.metric_gradient(M, D, dx, -0.5 * w, 0.0, 1.0, gamma / n, 1, diag, G_p)
    # the update passes a workspace row longer than N as dx: only N entries count
    G_pad = np.zeros((n, n))
    K.metric_gradient(M, D, np.append(dx, 99.0), -0.5 * w, 1.0, 0.0, 0.0, 1, diag, G_pad)
    np.testing.assert_array_equal(G_pad, G_w)
    for r in range(n):
        for m in range(r, n):
            if diag and m != r:
                assert G_w[r, m] == 0 and G_p[r, m] == 0
                continue
            E = np.zeros((n, n))
            E[r, m] = 1e-6
            fd_w = (w_of(M + E) - w_of(M - E)) / 2e-6
            fd_p = (j2_of(M + E) - j2_of(M - E)) / 2e-6
            np.testing.assert_allclose(G_w[r, m], fd_w, rtol=1e-6, atol=1e-10)
            np.testing.assert_allclose(G_p[r, m], fd_p, rtol=1e-6, atol=1e-10)


@pytest.mark.parametrize("which", ["trained", "trained_diag"])
def test_jacobian_matches_finite_differences(which, request, data):
    """Exact for the stored state (cutoff 0: the active set is every trustworthy RF)."""
    model = request.getfixturevalue(which)
    Xq = np.random.default_rng(5).uniform(-1, 1, (20, 2)) * [2.0, 0.5]
    assert_jacobian_matches_fd(model, Xq, [2.0, 0.5], min_checked=20)
    # batched (LWPR's diagonal blend for >= 16 rows) and per-row paths agree
    Y, J = model.predict_jacobian(Xq)
    for t in range(3):
        y1, J1 = model.predict_jacobian(Xq[t])
        np.testing.assert_allclose(J1, J[t], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(y1, Y[t], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(model.predict(Xq), Y, rtol=1e-12, atol=1e-14)


def test_prediction_is_the_blend_of_trustworthy_local_models(trained):
    """predict against a direct NumPy blend of the stored RFs; conf is finite and positive."""
    rf = trained.receptive_fields()
    Xq = np.random.default_rng(6).uniform(-1, 1, (7, 2)) * [2.0, 0.5]
    xn = Xq / [2.0, 0.5]
    d = xn[:, None, :] - rf["centre"][None]
    q = np.einsum("bki,kij,bkj->bk", d, rf["D"], d)
    w = np.exp(-0.5 * q) * rf["trustworthy"]
    yk = np.einsum("bki,kio->bko", d, rf["beta"][:, :2]) + rf["beta"][None, :, 2]
    y = (w[..., None] * yk).sum(1) / w.sum(1)[:, None] * [3.0, 1.0]
    np.testing.assert_allclose(trained.predict(Xq), y, rtol=1e-12)
    Yc, conf, wmax = trained.predict_conf(Xq, return_w_max=True)
    np.testing.assert_allclose(Yc, y, rtol=1e-12)
    assert np.all(np.isfinite(conf)) and np.all(conf > 0)
    np.testing.assert_allclose(wmax[:, 0], np.exp(-0.5 * q).max(1), rtol=1e-12)


def test_learns_the_cross_function(trained, data):
    rng = np.random.default_rng(9)
    Xt = rng.uniform(-1, 1, (500, 2))
    err = trained.predict(Xt * [2.0, 0.5])[:, 0] / 3.0 - cross(Xt)
    assert np.mean(err ** 2) / np.var(cross(Xt)) < 0.2
    assert trained.n_updates_ == 1600 and trained.num_rfs[0] > 5


def test_far_from_data_and_untrained():
    m = ilqg_ld.RFWR(2, 1)
    np.testing.assert_array_equal(m.predict(np.zeros((3, 2))), 0.0)
    y, conf = m.predict_conf(np.zeros(2))
    assert conf[0] == 1e20
    assert m.num_rfs.tolist() == [0]
    with pytest.raises(AttributeError):
        m.n_updates_


def test_bad_input_leaves_model_unchanged(trained):
    import pickle

    m = pickle.loads(pickle.dumps(trained))
    check_bad_input_leaves_model_unchanged(m, 2, 2)
    with pytest.raises(ValueError, match="cutoff"):
        m.predict(np.zeros(2), cutoff=1.0)


def test_bad_first_update_leaves_model_empty():
    m = ilqg_ld.RFWR(2, 1)
    with pytest.raises(ValueError, match="x"):
        m.update([np.nan, 0.0], [1.0])
    assert snapshot(m) is None


@pytest.mark.parametrize("name, value, exc", [
    ("init_D", -1.0, ValueError), ("init_D", [[1.0, 0.5], [0.5, 1.0]], ValueError),
    ("w_gen", 1.0, ValueError), ("init_lambda", 0.0, ValueError), ("kernel", "box", ValueError),
    ("safeguard", "x", ValueError), ("prune_rule", "x", ValueError), ("diag_only", 1, TypeError),
    ("norm_in", [1.0, 0.0], ValueError), ("init_P", "a", TypeError)])
def test_bad_hyperparameters_name_the_argument(name, value, exc):
    m = ilqg_ld.RFWR(2, 1, **{name: value})
    with pytest.raises(exc, match=name):
        m.update(np.zeros(2), [0.0])
    assert snapshot(m) is None


def test_pickle_save_load(trained, data, tmp_path):
    X, Y = data
    Xq = X[:20]
    check_pickle_copy(trained, Xq)
    check_save_load(trained, X[:50], Y[:50], Xq, tmp_path)


def test_params_and_determinism(data):
    X, Y = data
    check_params(ilqg_ld.RFWR, (2, 2), {"n_in": 3, "norm_in": 2.0, "kernel": "bisquare",
                                        "diag_only": False}, X[:30], Y[:30])
    a = ilqg_ld.RFWR(2, 2, w_gen=0.2).fit(X, Y, n_epochs=2, seed=4)
    b = ilqg_ld.RFWR(2, 2, w_gen=0.2).fit(X, Y, n_epochs=2, seed=4)
    assert_unchanged(snapshot(a), b)
    c = ilqg_ld.RFWR(2, 2, w_gen=0.2)
    for x, y in zip(X, Y):
        c.update(x, y)
    d = ilqg_ld.RFWR(2, 2, w_gen=0.2).partial_fit(X, Y)
    assert_unchanged(snapshot(c), d)
    assert a.config() == {"kind": "rfwr", "params": {k: v for k, v in a.get_params().items()
                                                     if k not in ("n_in", "n_out")}}


def test_usable_as_the_internal_model_of_an_arm():
    check_as_internal_model(ilqg_ld.RFWR(10, 2, norm_in=[1, 1, 4, 4] + [1] * 6,
                                         norm_out=[30, 30], init_D=4.0, w_gen=0.2))


def test_bisquare_jacobian_where_the_active_set_is_fixed(data):
    X, Y = data
    m = ilqg_ld.RFWR(2, 2, init_D=10.0, w_gen=0.3, kernel="bisquare", norm_in=[2.0, 0.5],
                     norm_out=[3.0, 1.0]).fit(X, Y, n_epochs=3, seed=2)
    rf = m.receptive_fields()

    def active(x):
        d = x / [2.0, 0.5] - rf["centre"]
        q = np.einsum("ki,kij,kj->k", d, rf["D"], d)
        return tuple(np.flatnonzero((q < 4.0) & rf["trustworthy"]).tolist())

    Xq = np.random.default_rng(7).uniform(-1, 1, (20, 2)) * [2.0, 0.5]
    assert_jacobian_matches_fd(m, Xq, [2.0, 0.5], active=active, min_checked=10)


@pytest.mark.parametrize("options", [
    {"safeguard": "rfwr_m"}, {"prune_rule": "lwpr_c"}, {"metric_gate": "any"},
    {"clip_transient": False}, {"w_prune": 0.5}, {"w_prune": 0.5, "prune_rule": "lwpr_c"}])
def test_options_learn_and_stay_finite(options, data):
    X, Y = data
    m = ilqg_ld.RFWR(2, 2, init_D=40.0, w_gen=0.3, norm_in=[2.0, 0.5], norm_out=[3.0, 1.0],
                     **options).fit(X, Y, n_epochs=2, seed=0)
    Yp, J = m.predict_jacobian(X[:20])
    assert np.isfinite(Yp).all() and np.isfinite(J).all() and m.num_rfs[0] > 3
    if options.get("w_prune") == 0.5:
        assert m.n_pruned_ > 0
    rf = m.receptive_fields()
    # a pruned store stays consistent: D = M'M for every remaining RF
    np.testing.assert_allclose(rf["D"], np.einsum("kai,kaj->kij", rf["M"], rf["M"]),
                               rtol=1e-12, atol=1e-12)


def test_centred_form_approximates_batch_least_squares():
    """rfwr.m's centred form recentres each sample with the running mean, so its local model
    is only close to batch WLS (spec check: relative error < 1e-3 after 500 samples, lambda 1)."""
    rng = np.random.default_rng(8)
    n, m = 3, 500
    X = rng.uniform(-1, 1, (m + 1, n))
    Y = (X @ [[1.0], [-2.0], [0.5]]) + np.sin(2 * X[:, :1]) + 0.05 * rng.standard_normal((m + 1, 1))
    model = ilqg_ld.RFWR(n, 1, init_D=0.3, update_D=False, w_gen=1e-8, w_prune=1.0,
                         init_lambda=1.0, final_lambda=1.0, tau_lambda=1.0,
                         local_model="centred").partial_fit(X, Y)
    rf = model.receptive_fields()
    c = X[0]
    w = np.exp(-0.5 * 0.3 * ((X[1:] - c) ** 2).sum(1))
    Z = np.hstack([X[1:], np.ones((m, 1))])
    coef = np.linalg.lstsq(Z * np.sqrt(w)[:, None], Y[1:, 0] * np.sqrt(w), rcond=None)[0]
    slope = rf["beta"][0, :n, 0]
    assert np.linalg.norm(slope - coef[:n]) / np.linalg.norm(coef[:n]) < 1e-3
    # its prediction at the weighted mean of x is the weighted mean of y, as batch WLS's
    xbar = (w[:, None] * X[1:]).sum(0) / w.sum()
    np.testing.assert_allclose(rf["mean_x"][0], xbar, rtol=1e-10)
    np.testing.assert_allclose(rf["beta"][0, n, 0], (w * Y[1:, 0]).sum() / w.sum(), rtol=1e-10)


def test_centred_form_jacobian_and_save(data, tmp_path):
    X, Y = data
    m = ilqg_ld.RFWR(2, 2, init_D=25.0, w_gen=0.2, local_model="centred", norm_in=[2.0, 0.5],
                     norm_out=[3.0, 1.0]).fit(X, Y, n_epochs=3, seed=1)
    Xq = np.random.default_rng(9).uniform(-1, 1, (20, 2)) * [2.0, 0.5]
    assert_jacobian_matches_fd(m, Xq, [2.0, 0.5], min_checked=20)
    Yb, Jb = m.predict_jacobian(Xq)
    y1, J1 = m.predict_jacobian(Xq[0])
    np.testing.assert_allclose(J1, Jb[0], rtol=1e-12, atol=1e-14)
    rf = m.receptive_fields()
    xn = Xq / [2.0, 0.5]
    d = xn[:, None, :] - rf["centre"][None]
    w = np.exp(-0.5 * np.einsum("bki,kij,bkj->bk", d, rf["D"], d)) * rf["trustworthy"]
    yk = np.einsum("bki,kio->bko", xn[:, None, :] - rf["mean_x"][None], rf["beta"][:, :2]) \
        + rf["beta"][None, :, 2]
    np.testing.assert_allclose(m.predict(Xq), (w[..., None] * yk).sum(1) / w.sum(1)[:, None]
                               * [3.0, 1.0], rtol=1e-12)
    check_save_load(m, X[:30], Y[:30], Xq, tmp_path)


@pytest.mark.parametrize("diag", [True, False])
def test_metric_curvature_against_finite_differences_of_the_gradient(diag):
    """d2w/dM_rm^2 and d2J2/dM_rm^2 (meta-learning) against central differences of the exact
    gradient terms (themselves checked against FD above)."""
    from ilqg_ld.learners import _rfwr_kernels as K

    rng = np.random.default_rng(12)
    n = 3
    M = np.triu(rng.uniform(0.5, 2.0, (n, n)))
    if diag:
        M = np.diag(np.diag(M))
    dx = rng.uniform(-0.5, 0.5, n)
    pen = 0.7

    def grad(Mx, part):
        w = np.exp(-0.5 * dx @ Mx.T @ Mx @ dx)
        G = np.zeros((n, n))
        if part == "w":
            K.metric_gradient(Mx, Mx.T @ Mx, dx, -0.5 * w, 1.0, 0.0, 0.0, 1, diag, G)
        else:
            K.metric_gradient(Mx, Mx.T @ Mx, dx, -0.5 * w, 0.0, 1.0, pen, 1, diag, G)
        return G

    w = np.exp(-0.5 * dx @ M.T @ M @ dx)
    Hw = np.zeros((n, n))
    Hp = np.zeros((n, n))
    K.metric_curvature(M, M.T @ M, dx, -0.5 * w, 0.25 * w, 1.0, 0.0, 0.0, 0.0, 1, diag, Hw)
    K.metric_curvature(M, M.T @ M, dx, -0.5 * w, 0.25 * w, 0.0, 0.0, 1.0, pen, 1, diag, Hp)
    for r in range(n):
        for m in range(r, n):
            if diag and m != r:
                continue
            E = np.zeros((n, n))
            E[r, m] = 1e-6
            for part, Hc in (("w", Hw), ("p", Hp)):
                fd = (grad(M + E, part)[r, m] - grad(M - E, part)[r, m]) / 2e-6
                np.testing.assert_allclose(Hc[r, m], fd, rtol=1e-6, atol=1e-9)


def test_meta_learning_adapts_the_rates_and_stays_finite(cross_data):
    Xtr, Ytr, Xte, Yte = cross_data
    m = ilqg_ld.RFWR(2, 1, init_D=25.0, w_gen=0.2, init_alpha=250.0, diag_only=False,
                     meta=True).fit(Xtr, Ytr.reshape(-1, 1), n_epochs=5, seed=0)
    rf = m.receptive_fields()
    assert np.isfinite(rf["M"]).all() and np.isfinite(rf["log_alpha"]).all()
    upper = np.triu(np.ones((2, 2), dtype=bool))
    assert np.any(np.abs(rf["alpha"][:, upper] - 250.0) > 1.0)
    # alpha = exp(b) after each meta step (unless the step safeguard halved it since)
    assert np.mean(np.isclose(rf["alpha"][:, upper], np.exp(rf["log_alpha"][:, upper]),
                              rtol=1e-12)) > 0.8
    P = m.predict(Xte)[:, 0]
    assert np.mean((P - Yte.ravel()) ** 2) / np.var(Yte) < 0.2
