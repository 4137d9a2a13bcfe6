"""RBFNetwork: batch fit against numpy.linalg.lstsq, delta rules, analytic Jacobians against FD."""
from __future__ import annotations

import numpy as np
import pytest
from _learner_contract import CONTRACT_CHECKS, Case, check_jacobian_fd

import ilqg_ld
from ilqg_ld.learners._rbf import RBFNetwork

RNG = np.random.default_rng(5)
X = RNG.uniform(-1, 1, (400, 2))
Y = np.c_[np.sin(3 * X[:, 0]) * X[:, 1], np.exp(-X[:, 0] ** 2 - X[:, 1] ** 2)]
Q = RNG.uniform(-0.9, 0.9, (10, 2))


@pytest.mark.parametrize("variant", [{}, {"normalized": True}, {"linear_tail": True}])
@pytest.mark.parametrize("check", CONTRACT_CHECKS, ids=lambda c: c.__name__)
def test_contract(check, variant, tmp_path):
    check(Case(make=lambda: RBFNetwork(2, 2, n_centers=30, **variant), X=X, Y=Y,
               structural=("n_in", "n_centers", "normalized")), tmp_path)


def design(m, Xr):
    """[1, phi] (+ x~) built directly from the model's centres and widths."""
    Xt = Xr / m.x_scale_
    d2 = (((Xt[:, None, :] - m.centers_[None]) / m.widths_) ** 2).sum(-1)
    phi = np.exp(-0.5 * d2)
    if m.normalized:
        phi = phi / phi.sum(1, keepdims=True)
    cols = [np.ones((len(Xr), 1)), phi] + ([Xt] if m.linear_tail else [])
    return np.concatenate(cols, 1)


@pytest.mark.parametrize("centers", ["kmeans", "random", "grid"])
def test_fit_without_ridge_is_lstsq(centers):
    m = RBFNetwork(2, 2, n_centers=25, centers=centers, ridge=0.0, x_scale=1.0).fit(X, Y)
    F = design(m, X)
    coef = np.linalg.lstsq(F, Y, rcond=None)[0]
    np.testing.assert_allclose(F @ m.coef_, F @ coef, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(m.predict(Q), design(m, Q) @ m.coef_, rtol=1e-12)


def test_ridge_is_the_augmented_system():
    m = RBFNetwork(2, 2, n_centers=40, ridge=1e-3, linear_tail=True).fit(X, Y)
    F = design(m, X)
    J = m.centers_.shape[0]
    lam = 1e-3 * np.sum(F[:, 1:1 + J] ** 2) / J
    pen = np.zeros(F.shape[1])
    pen[1:1 + J] = 1.0
    A = F.T @ F + lam * np.diag(pen)
    np.testing.assert_allclose(m.coef_, np.linalg.solve(A, F.T @ Y), rtol=1e-7, atol=1e-9)


def test_grid_centres_and_spacing_widths():
    m = RBFNetwork(2, 1, centers="grid", grid_size=4, x_scale=1.0).fit(X, Y[:, :1])
    assert m.centers_.shape == (16, 2)
    span = X.max(0) - X.min(0)
    np.testing.assert_allclose(m.widths_, span / 3)
    with pytest.raises(ValueError, match="grid"):
        RBFNetwork(10, 1, centers="grid", grid_size=5).fit(np.zeros((3, 10)), np.zeros((3, 1)))


def test_kmeans_is_seeded():
    a = RBFNetwork(2, 2, n_centers=20, seed=1).fit(X, Y)
    b = RBFNetwork(2, 2, n_centers=20, seed=1).fit(X, Y)
    c = RBFNetwork(2, 2, n_centers=20, seed=2).fit(X, Y)
    np.testing.assert_array_equal(a.centers_, b.centers_)
    assert not np.array_equal(a.centers_, c.centers_)


@pytest.mark.parametrize("variant", [{}, {"normalized": True}, {"linear_tail": True},
                                     {"normalized": True, "linear_tail": True}])
def test_jacobian_matches_finite_differences(variant):
    m = RBFNetwork(2, 2, n_centers=30, **variant).fit(X, Y)
    check_jacobian_fd(m, Q, x_scale=m.x_scale_, min_checked=len(Q))


def test_nlms_with_unit_rate_interpolates_the_sample():
    m = RBFNetwork(2, 2, n_centers=30, learning_rate=1.0).fit(X, Y)
    x, y = np.array([0.3, -0.2]), np.array([2.0, -1.0])
    m.update(x, y)
    np.testing.assert_allclose(m.predict(x), y, rtol=1e-7)


def test_plain_delta_rule_step():
    m = RBFNetwork(2, 2, n_centers=30, learning_rate=0.1, normalize_step=False).fit(X, Y)
    coef = m.coef_.copy()
    x, y = np.array([0.3, -0.2]), np.array([2.0, -1.0])
    f = design(m, x[None])[0]
    m.partial_fit(x[None], y[None])
    np.testing.assert_allclose(m.coef_, coef + 0.1 * np.outer(f, y - f @ coef), rtol=1e-12)


def test_local_error_moves_only_active_units():
    m = RBFNetwork(1, 1, centers="grid", grid_size=21, normalized=True, error="local",
                   learning_rate=0.5, x_scale=1.0).fit(X[:, :1], np.zeros((400, 1)))
    far = m.predict(np.array([[-0.9]]))
    for _ in range(50):
        m.update(np.array([0.8]), np.array([1.0]))
    assert m.predict(np.array([[0.8]]))[0, 0] > 0.9
    np.testing.assert_allclose(m.predict(np.array([[-0.9]])), far, atol=1e-6)


def test_variance_is_bayesian_linear_regression():
    m = RBFNetwork(2, 2, n_centers=25, ridge=1e-4).fit(X, Y)
    F = design(m, X)
    J = 25
    lam = 1e-4 * np.sum(F[:, 1:1 + J] ** 2) / J
    pen = np.r_[0.0, np.ones(J)]
    Ainv = np.linalg.inv(F.T @ F + lam * np.diag(pen))
    p_eff = np.trace(F @ Ainv @ F.T)
    s2 = np.sum((Y - F @ m.coef_) ** 2, 0) / (len(X) - p_eff)
    Fq = design(m, Q)
    ref = np.sqrt(s2[None] * (1 + np.einsum("bp,pq,bq->b", Fq, Ainv, Fq))[:, None])
    np.testing.assert_allclose(m.predict_conf(Q)[1], ref, rtol=1e-6)


def test_far_from_all_centres_the_jacobian_vanishes():
    m = RBFNetwork(2, 2, n_centers=20, x_scale=1.0).fit(X, Y)
    f, J = m.predict_jacobian(np.array([[40.0, 40.0]]))
    np.testing.assert_allclose(f[0], m.coef_[0])
    np.testing.assert_array_equal(J, 0.0)


def test_bad_hyperparameters_name_themselves():
    for kw, name in [({"centers": "sobol"}, "centers"), ({"n_centers": 0}, "n_centers"),
                     ({"width_factor": 0.0}, "width_factor"), ({"error": "mixed"}, "error"),
                     ({"widths": [1.0, -1.0]}, "widths"), ({"normalized": 1}, "normalized")]:
        with pytest.raises((ValueError, TypeError), match=name):
            RBFNetwork(2, 2, **kw).fit(X, Y)


def test_exported_and_registered():
    assert ilqg_ld.RBFNetwork is RBFNetwork
    assert ilqg_ld.learners.learner_class("rbf") is RBFNetwork


def test_rf_centers_are_the_centres_in_raw_units():
    m = RBFNetwork(2, 2, n_centers=12, x_scale=[2.0, 0.5]).fit(X * [2.0, 0.5], Y)
    np.testing.assert_allclose(m.rf_centers(1), m.centers_ * [2.0, 0.5])
    assert RBFNetwork(2, 2).rf_centers().shape == (0, 2)
    with pytest.raises(ValueError, match="output"):
        m.rf_centers(2)
