"""CMAC: discrete form against a direct table computation, one-step fit, generalisation,
hashing, the continuous form's exact Jacobian against FD, the secant against its definition,
and the API contract."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import ilqg_ld
from _lwl_checks import (assert_jacobian_matches_fd, assert_unchanged, check_as_internal_model,
                         check_bad_input_leaves_model_unchanged, check_params,
                         check_pickle_copy, check_save_load, fd_jacobian, snapshot)


def direct_addresses(x, rho, delta, lo, hi):
    """Addresses by explicit loops: tiling t, tile index per input, row-major flat index."""
    n = len(x)
    ncell = [math.ceil((hi[m] - lo[m]) / (rho * delta[m]) - 1e-12) + 1 for m in range(n)]
    out = []
    for t in range(rho):
        flat = 0
        for m in range(n):
            xm = min(max(x[m], lo[m]), hi[m])
            off = (t * delta[m]) % (rho * delta[m])
            i = int(math.floor((xm - lo[m] + off) / (rho * delta[m])))
            flat = flat * ncell[m] + i
        out.append(t * int(np.prod(ncell)) + flat)
    return out


@pytest.mark.parametrize("n", [1, 2])
def test_discrete_against_direct_table(n):
    rng = np.random.default_rng(n)
    rho, delta = 4, [0.1, 0.15][:n]
    lo, hi = [-1.0, -0.5][:n], [1.0, 0.7][:n]
    m = ilqg_ld.CMAC(n, 2, n_tilings=rho, quantum=delta, low=lo, high=hi, learning_rate=0.7)
    X = rng.uniform(-1.1, 1.1, (40, n))
    Y = rng.standard_normal((40, 2))
    table = {}
    for x, y in zip(X, Y):
        addr = direct_addresses(x, rho, delta, lo, hi)
        assert m.addresses(x[None])[0].tolist() == addr
        y_now = sum(table.get(a, np.zeros(2)) for a in addr)
        np.testing.assert_allclose(m.predict(x), y_now, rtol=0, atol=1e-13)
        for a in addr:
            table[a] = table.get(a, np.zeros(2)) + 0.7 / rho * (y - y_now)
        m.update(x, y)
    W = m.__dict__["_state"]["W"]
    for a, v in table.items():
        np.testing.assert_allclose(W[a], v, rtol=0, atol=1e-13)
    assert np.count_nonzero(np.any(W != 0, 1)) == len(table)


@pytest.mark.parametrize("kw", [{}, {"continuous": True}, {"continuous": True, "normalize": True},
                                {"continuous": True, "shape": "cosine"},
                                {"table_size": 101}])
def test_one_step_fit_with_rate_one(kw):
    rng = np.random.default_rng(0)
    m = ilqg_ld.CMAC(2, 1, n_tilings=5, quantum=0.07, learning_rate=1.0, **kw)
    X = rng.uniform(-1, 1, (30, 2))
    for x in X:
        y = rng.standard_normal(1)
        yp = m.update(x, y)
        np.testing.assert_allclose(m.predict(x), y, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(yp, y, rtol=1e-10, atol=1e-12)


def test_generalisation_decays_linearly_over_rho_quanta():
    rho, delta = 6, 0.05
    m = ilqg_ld.CMAC(1, 1, n_tilings=rho, quantum=delta, low=0.0, high=2.0, learning_rate=0.8)
    x0 = 0.0 + (17 + 0.5) * delta
    m.update([x0], [1.0])
    for k in range(rho + 2):
        for sign in (1, -1):
            y = m.predict([x0 + sign * k * delta])[0]
            np.testing.assert_allclose(y, 0.8 / rho * max(rho - k, 0), rtol=1e-12, atol=1e-15)


def test_hashed_equals_direct_without_collisions():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (300, 2))
    Y = np.sin(3 * X)
    direct = ilqg_ld.CMAC(2, 2, n_tilings=4, quantum=0.1).fit(X, Y, n_epochs=2)
    hashed = ilqg_ld.CMAC(2, 2, n_tilings=4, quantum=0.1, table_size=2 ** 20).fit(X, Y,
                                                                                  n_epochs=2)
    Xq = np.vstack([X, rng.uniform(-1, 1, (200, 2))])
    # injective on the cells involved: distinct direct cells map to distinct hashed cells
    pairs = set(zip(direct.addresses(Xq).ravel().tolist(), hashed.addresses(Xq).ravel().tolist()))
    assert len({a for a, _ in pairs}) == len({b for _, b in pairs}) == len(pairs)
    np.testing.assert_array_equal(hashed.predict(Xq), direct.predict(Xq))
    assert hashed.n_cells_ == 2 ** 20 and 0 < hashed.load_factor_ < 0.01


def _same_cells(model):
    return lambda x: tuple(model.addresses(x[None])[0].tolist())


@pytest.mark.parametrize("kw", [{}, {"normalize": True}, {"shape": "cosine"},
                                {"shape": "triangular"}, {"table_size": 5000}])
def test_continuous_jacobian_matches_finite_differences(kw):
    rng = np.random.default_rng(2)
    X = rng.uniform(-1, 1, (400, 3)) * [1.0, 2.0, 0.5]
    Y = np.stack([np.sin(2 * X[:, 0]) + X[:, 1] * X[:, 2], X[:, 1] ** 2], 1)
    m = ilqg_ld.CMAC(3, 2, n_tilings=6, quantum=0.08, norm_in=[1.0, 2.0, 0.5],
                     norm_out=[1.0, 3.0], continuous=True, **kw).fit(X, Y, n_epochs=3)
    Xq = rng.uniform(-0.9, 0.9, (15, 3)) * [1.0, 2.0, 0.5]
    assert_jacobian_matches_fd(m, Xq, [1.0, 2.0, 0.5], active=_same_cells(m), min_checked=10)
    # clamped inputs: zero columns
    y, J = m.predict_jacobian([1.5, 0.0, 0.0])
    np.testing.assert_array_equal(J[:, 0], 0.0)


def test_continuous_value_is_continuous_across_tile_boundaries():
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 1, (300, 1))
    m = ilqg_ld.CMAC(1, 1, n_tilings=4, quantum=0.05, low=0.0, high=1.0,
                     continuous=True).fit(X, np.sin(6 * X), n_epochs=5)
    disc = ilqg_ld.CMAC(1, 1, n_tilings=4, quantum=0.05, low=0.0, high=1.0).fit(
        X, np.sin(6 * X), n_epochs=5)
    eps = 1e-7
    jumps, djumps = [], []
    for b in np.arange(0.2, 0.8, 0.05):   # every multiple of Delta is a boundary of a tiling
        jumps.append(abs(m.predict([b + eps])[0] - m.predict([b - eps])[0]))
        djumps.append(abs(disc.predict([b + eps])[0] - disc.predict([b - eps])[0]))
    J = np.abs(m.predict_jacobian(np.linspace(0, 1, 400)[:, None])[1]).max()
    assert max(jumps) <= 3 * eps * J
    assert max(djumps) > 1e-3        # the discrete form jumps there


@pytest.mark.parametrize("step", ["tile", "quantum"])
def test_discrete_secant_is_its_definition(step):
    rng = np.random.default_rng(4)
    X = rng.uniform(-1, 1, (300, 2)) * [2.0, 1.0]
    m = ilqg_ld.CMAC(2, 1, n_tilings=4, quantum=[0.1, 0.2], norm_in=[2.0, 1.0], norm_out=0.5,
                     secant_step=step).fit(X, X[:, :1] * X[:, 1:], n_epochs=3)
    Xq = rng.uniform(-1, 1, (10, 2)) * [2.0, 1.0]
    _, J = m.predict_jacobian(Xq)
    s = np.array([0.4, 0.8]) if step == "tile" else np.array([0.1, 0.2])
    s_raw = s * [2.0, 1.0]
    for t, x in enumerate(Xq):
        for j in range(2):
            e = np.zeros(2)
            e[j] = s_raw[j] / 2
            np.testing.assert_allclose(J[t, :, j], (m.predict(x + e) - m.predict(x - e)) / s_raw[j],
                                       rtol=1e-12, atol=1e-14)
    # the secant is not the derivative of the (piecewise constant) value: FD gives zeros
    J_fd, same = fd_jacobian(m.predict, Xq[0], [2.0, 1.0], active=_same_cells(m))
    assert same and np.all(J_fd == 0)
    assert np.count_nonzero(J) > J.size // 2


def test_secant_approximates_the_slope_of_linear_data():
    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, (3000, 2))
    Y = X @ np.array([[1.0], [-0.5]])
    m = ilqg_ld.CMAC(2, 1, n_tilings=8, quantum=0.05).fit(X, Y, n_epochs=5)
    _, J = m.predict_jacobian(rng.uniform(-0.7, 0.7, (50, 2)))
    np.testing.assert_allclose(J.mean(0), [[1.0, -0.5]], atol=0.1)


def test_large_direct_table_refused_and_empty_model():
    with pytest.raises(ValueError, match="table_size"):
        ilqg_ld.CMAC(10, 2).predict(np.zeros(10))
    m = ilqg_ld.CMAC(2, 1)
    np.testing.assert_array_equal(m.predict(np.zeros((3, 2))), 0.0)
    np.testing.assert_array_equal(m.predict_jacobian(np.zeros(2))[1], 0.0)
    np.testing.assert_array_equal(m.max_activation(np.zeros(2)), 0.0)
    assert snapshot(m) is None


@pytest.fixture(scope="module")
def trained():
    rng = np.random.default_rng(6)
    X = rng.uniform(-1, 1, (200, 2))
    return ilqg_ld.CMAC(2, 2, n_tilings=4, quantum=0.1, continuous=True,
                        table_size=997).fit(X, np.sin(2 * X), n_epochs=2), X


def test_bad_input_and_coverage(trained):
    import pickle

    model, X = trained
    m = pickle.loads(pickle.dumps(model))
    check_bad_input_leaves_model_unchanged(m, 2, 2)
    cov = m.max_activation(np.array([[0.0, 0.0], [5.0, 5.0]]))
    assert cov.shape == (2, 2) and cov[0, 0] == 1.0


@pytest.mark.parametrize("name, value, exc", [
    ("n_tilings", 0, ValueError), ("quantum", 0.0, ValueError), ("learning_rate", 2.0, ValueError),
    ("offsets", "x", ValueError), ("shape", "x", ValueError), ("high", -2.0, ValueError),
    ("continuous", 1, TypeError), ("table_size", 0, ValueError)])
def test_bad_hyperparameters_name_the_argument(name, value, exc):
    m = ilqg_ld.CMAC(2, 1, **{name: value})
    if name == "n_tilings":
        with pytest.raises(ValueError, match=name):
            ilqg_ld.CMAC(2, 1, n_tilings=1, continuous=True).predict(np.zeros(2))
    with pytest.raises(exc, match=name):
        m.update(np.zeros(2), [0.0])
    assert snapshot(m) is None


def test_pickle_save_load_params_determinism(trained, tmp_path):
    model, X = trained
    Y = np.sin(2 * X)
    check_pickle_copy(model, X[:10])
    check_save_load(model, X[:20], Y[:20], X[:10], tmp_path)
    check_params(ilqg_ld.CMAC, (2, 2), {"n_tilings": 3, "quantum": 0.2, "table_size": 50},
                 X[:10], Y[:10])
    a = ilqg_ld.CMAC(2, 2, offsets="asymmetric").fit(X, Y, n_epochs=2, seed=3)
    b = ilqg_ld.CMAC(2, 2, offsets="asymmetric").fit(X, Y, n_epochs=2, seed=3)
    assert_unchanged(snapshot(a), b)
    c = ilqg_ld.CMAC(2, 2)
    for x, y in zip(X, Y):
        c.update(x, y)
    assert_unchanged(snapshot(c), ilqg_ld.CMAC(2, 2).partial_fit(X, Y))
    assert a.config()["kind"] == "cmac"


def test_usable_as_the_internal_model_of_an_arm():
    check_as_internal_model(ilqg_ld.CMAC(10, 2, norm_in=[1, 1, 4, 4] + [1] * 6,
                                         norm_out=[30, 30], quantum=0.25, table_size=2 ** 16,
                                         low=[0, 0, -2, -2] + [0] * 6,
                                         high=[2, 2, 2, 2] + [1] * 6, continuous=True,
                                         normalize=True))
