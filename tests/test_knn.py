"""KNNRegressor against scikit-learn and brute-force NumPy; Jacobians against finite differences."""
from __future__ import annotations

import numpy as np
import pytest
from _learner_contract import CONTRACT_CHECKS, Case, check_jacobian_fd

import ilqg_ld
from ilqg_ld.learners._knn import KNNRegressor

RNG = np.random.default_rng(11)
X = RNG.uniform(-1, 1, (250, 3))  # continuous random data: no ties in the neighbour order
Y = np.c_[np.sin(2 * X[:, 0]) + X[:, 1], X[:, 2] ** 2 - X[:, 0]]
Q = RNG.uniform(-0.9, 0.9, (12, 3))


@pytest.mark.parametrize("weights", ["uniform", "distance", "shepard"])
@pytest.mark.parametrize("check", CONTRACT_CHECKS, ids=lambda c: c.__name__)
def test_contract(check, weights, tmp_path):
    check(Case(make=lambda: KNNRegressor(3, 2, weights=weights), X=X, Y=Y), tmp_path)


def brute(Xq, k, weights, p):
    d = np.sqrt(((Xq[:, None, :] - X[None]) ** 2).sum(-1))
    if weights == "shepard":
        idx = np.broadcast_to(np.arange(len(X)), d.shape)
    else:
        idx = np.argsort(d, axis=1)[:, :k]
    dn = np.take_along_axis(d, idx, 1)
    w = np.ones_like(dn) if weights == "uniform" else dn ** -p
    return np.einsum("bm,bmk->bk", w, Y[idx]) / w.sum(1, keepdims=True)


@pytest.mark.parametrize("weights", ["uniform", "distance"])
@pytest.mark.parametrize("k", [1, 5, 12])
def test_matches_scikit_learn_and_brute_force(weights, k):
    from sklearn.neighbors import KNeighborsRegressor

    ref = KNeighborsRegressor(n_neighbors=k, weights=weights, algorithm="brute").fit(X, Y)
    m = KNNRegressor(3, 2, n_neighbors=k, weights=weights, x_scale=1.0).fit(X, Y)
    np.testing.assert_allclose(m.predict(Q), ref.predict(Q), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(m.predict(Q), brute(Q, k, weights, 1.0), rtol=1e-12)


@pytest.mark.parametrize("p", [1.0, 2.0, 3.5])
def test_shepard_is_the_direct_formula(p):
    m = KNNRegressor(3, 2, weights="shepard", power=p, x_scale=1.0).fit(X, Y)
    np.testing.assert_allclose(m.predict(Q), brute(Q, None, "shepard", p), rtol=1e-12)


def test_scaled_inputs_use_normalised_distances():
    xs = np.array([3.0, 0.2, 1.5])
    m = KNNRegressor(3, 2, weights="distance", x_scale=xs).fit(X * xs, Y)
    np.testing.assert_allclose(m.predict(Q * xs), brute(Q, 5, "distance", 1.0), rtol=1e-12)


@pytest.mark.parametrize("weights", ["distance", "shepard"])
def test_exact_match_returns_the_sample_with_zero_jacobian(weights):
    m = KNNRegressor(3, 2, weights=weights, x_scale=1.0).fit(X, Y)
    f, J = m.predict_jacobian(X[:4])
    np.testing.assert_allclose(f, Y[:4], rtol=1e-14)
    np.testing.assert_array_equal(J, 0.0)


@pytest.mark.parametrize("weights,p", [("distance", 1.0), ("distance", 2.0), ("shepard", 2.0),
                                       ("shepard", 3.0)])
def test_weighted_jacobians_match_finite_differences(weights, p):
    m = KNNRegressor(3, 2, weights=weights, power=p).fit(X, Y)
    check_jacobian_fd(m, Q, x_scale=m.x_scale_, active=m.active_set, min_checked=10)


def test_uniform_secant_recovers_a_linear_slope():
    Xl = RNG.uniform(-1, 1, (4000, 2))
    A = np.array([[1.0, -2.0]])
    m = KNNRegressor(2, 1, n_neighbors=8, x_scale=1.0).fit(Xl, Xl @ A.T)
    _, J = m.predict_jacobian(RNG.uniform(-0.7, 0.7, (400, 2)))
    # one secant moves only a few neighbours, so single slopes scatter widely (the staircase);
    # on average over the region they are the true slope to within 10 %
    np.testing.assert_allclose(J[:, 0, :].mean(0), A[0], rtol=0.1)
    assert np.median(np.abs(J[:, 0, :] - A[0]) / np.abs(A[0])) > 0.05
    fit = KNNRegressor(2, 1, n_neighbors=8, x_scale=1.0, jacobian="local_fit").fit(Xl, Xl @ A.T)
    _, Jf = fit.predict_jacobian(RNG.uniform(-0.7, 0.7, (20, 2)))
    np.testing.assert_allclose(Jf[:, 0, :], np.broadcast_to(A[0], (20, 2)), rtol=1e-3)


def test_uniform_secant_is_the_documented_difference():
    m = KNNRegressor(3, 2, n_neighbors=5, x_scale=1.0).fit(X, Y)
    x = Q[0]
    _, J = m.predict_jacobian(x)
    idx = np.argsort(((X - x) ** 2).sum(1))[:5]
    delta = np.maximum(np.mean(np.abs(X[idx] - x), 0), 1e-6)
    for j in range(3):
        e = np.eye(3)[j] * delta[j]
        col = (brute((x + e)[None], 5, "uniform", 1)[0] - brute((x - e)[None], 5, "uniform", 1)[0])
        np.testing.assert_allclose(J[:, j], col / (2 * delta[j]), rtol=1e-12, atol=1e-14)


def test_bad_hyperparameters_name_themselves():
    for kw, name in [({"weights": "gauss"}, "weights"), ({"n_neighbors": 0}, "n_neighbors"),
                     ({"power": -1.0}, "power"), ({"jacobian": "exact"}, "jacobian")]:
        with pytest.raises((ValueError, TypeError), match=name):
            KNNRegressor(3, 2, **kw).fit(X, Y)


def test_exported_and_registered():
    assert ilqg_ld.KNNRegressor is KNNRegressor
    assert ilqg_ld.learners.learner_class("knn") is KNNRegressor
