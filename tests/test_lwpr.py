"""LWPR fidelity against the official LWPR C library v1.2.6.

Every reference number below was produced by the official LWPR C library v1.2.6
(Klanke, Vijayakumar & Schaal 2008) on the cross-function protocol: the CROSS target
of Vijayakumar, D'Souza & Schaal (2005) as in the library's ``matlab/test_lwpr_2D.m``,
made deterministic (data from ``default_rng(20250101)``, see ``tests/_cross_data.py``;
20 epochs, epoch e shuffled by ``default_rng(seed + e)``, one ``update`` per sample).
"""
from __future__ import annotations

import numpy as np
import pytest

import ilqg_ld

# settings of the cross-function protocol (the library's matlab/test_lwpr_2D.m)
REF = dict(init_D=25.0, init_alpha=250.0, w_gen=0.2, diag_only=False, meta=True,
           meta_rate=250.0)
# second variant: the settings of the library's example_c/cross.c (diag_only, no meta)
DIAG = dict(init_D=50.0, init_alpha=250.0, w_gen=0.2)

# official LWPR C library v1.2.6, seed 0: RFs and test/train nMSE after these epochs
EPOCHS = [1, 2, 3, 4, 5, 6, 8, 10, 15, 18, 19, 20]
EPOCH_RFS = [25, 30, 34, 34, 36, 38, 38, 38, 38, 39, 40, 40]
EPOCH_TEST = [0.1712, 0.1101, 0.0898, 0.0742, 0.0712, 0.0570, 0.0476, 0.0430, 0.0365,
              0.0342, 0.0332, 0.0322]
EPOCH_TRAIN = [0.2968, 0.1599, 0.1321, 0.1225, 0.1136, 0.1131, 0.0981, 0.0941, 0.0888,
               0.0869, 0.0850, 0.0849]

# official LWPR C library v1.2.6, seed 0: predictions of the final model
POINTS = np.array([[0.0, 0.0], [0.5, 0.5], [-0.3, 0.7], [0.9, -0.1]])
Y_001 = [1.174515, 0.113109, 0.421761, 0.668408]
CONF_001 = [0.141599, 0.132847, 0.138341, 0.276013]
J_001 = [(-0.36636, 0.05928), (-0.70651, -0.07543), (1.89583, 0.19123), (0.40503, 2.62570)]
Y_0 = [1.174250, 0.112884, 0.421575, 0.668110]
J_0 = [(-0.36058, 0.06437), (-0.70746, -0.06648), (1.91229, 0.19040), (0.40391, 2.61168)]


def nmse(model, Xt, Yt, cutoff=0.001):
    return float(np.mean((model.predict(Xt, cutoff) - Yt) ** 2) / Yt.var())


@pytest.fixture(scope="session")
def cross(cross_data):
    return cross_data


def run_protocol(cross, params, seed=0, record=False):
    """The cross protocol with one ``update`` call per sample (see module docstring)."""
    X, Y, Xt, Yt = cross
    model = ilqg_ld.LWPR(2, 1, **params)
    log = {"counts": [], "train_pred": [], "epochs": []}
    for e in range(20):
        order = np.random.default_rng(seed + e).permutation(len(X))
        yp = np.empty(len(X))
        for t, i in enumerate(order):
            yp[t] = model.update(X[i], Y[i])[0]
            if record and e == 0:
                log["counts"].append(int(model.num_rfs[0]))
        if record:
            log["train_pred"].append(yp)
            train = float(np.mean((yp - Y[order, 0]) ** 2) / Y.var())
            log["epochs"].append((int(model.num_rfs[0]), nmse(model, Xt, Yt), train))
    return model, log


@pytest.fixture(scope="session")
def reference(cross):
    return run_protocol(cross, REF, record=True)


def test_cross_protocol_final(reference, cross):
    model, _ = reference
    _, _, Xt, Yt = cross
    assert model.num_rfs.tolist() == [40]
    assert abs(nmse(model, Xt, Yt) - 0.0322454657) < 1e-9  # the C library's figure, 10 digits
    assert abs(nmse(model, Xt, Yt, cutoff=0.0) - 0.03231) < 1e-4
    assert model.n_pruned_.tolist() == [0]
    assert np.mean(model.receptive_fields()["n_reg"]) == 2.0
    assert model.n_updates_ == 10000


def test_cross_protocol_checkpoints(reference):
    _, log = reference
    counts = log["counts"]
    assert counts[:5] == [1, 2, 2, 3, 4]
    assert (counts[9], counts[49], counts[99]) == (8, 14, 16)
    first = log["train_pred"][0]
    nz = np.flatnonzero(first)
    assert nz[0] == 9  # update 10 (1-based)
    assert first[9] == pytest.approx(1.25023, abs=1e-5)
    for e, rfs, test, train in zip(EPOCHS, EPOCH_RFS, EPOCH_TEST, EPOCH_TRAIN):
        got = log["epochs"][e - 1]
        assert got[0] == rfs, f"epoch {e}"
        assert got[1] == pytest.approx(test, abs=6e-5), f"epoch {e}"
        assert got[2] == pytest.approx(train, abs=6e-5), f"epoch {e}"


def test_point_values(reference):
    model, _ = reference
    y, conf = model.predict_conf(POINTS, cutoff=0.001)
    np.testing.assert_allclose(y[:, 0], Y_001, atol=2e-6)
    np.testing.assert_allclose(conf[:, 0], CONF_001, atol=2e-6)
    yj, J = model.predict_jacobian(POINTS, cutoff=0.001)
    np.testing.assert_allclose(yj, y, rtol=1e-13)
    np.testing.assert_allclose(J[:, 0], J_001, atol=2e-5)
    y0, J0 = model.predict_jacobian(POINTS, cutoff=0.0)
    np.testing.assert_allclose(y0[:, 0], Y_0, atol=2e-6)
    np.testing.assert_allclose(J0[:, 0], J_0, atol=2e-5)
    np.testing.assert_allclose(model.predict(POINTS), y0, rtol=1e-13)


def test_fit_reproduces_protocol(reference, cross):
    X, Y, Xt, _ = cross
    model = ilqg_ld.LWPR(2, 1, **REF).fit(X, Y, n_epochs=20, seed=0)
    np.testing.assert_array_equal(model.predict(Xt), reference[0].predict(Xt))


def test_diag_only_variant(cross):
    X, Y, Xt, Yt = cross
    model = ilqg_ld.LWPR(2, 1, **DIAG).fit(X, Y, n_epochs=20, seed=0)
    assert model.num_rfs.tolist() == [48]
    assert abs(nmse(model, Xt, Yt) - 0.03550) < 1e-4


def test_confidence_covers_noise(reference, cross):
    # held-out noisy samples of the same process (cross + N(0, 0.1^2)), fresh seed
    model, _ = reference
    rng = np.random.default_rng(12345)
    Xh = rng.uniform(-1, 1, (2000, 2))
    f = np.maximum.reduce([np.exp(-10 * Xh[:, 0] ** 2), np.exp(-50 * Xh[:, 1] ** 2),
                           1.25 * np.exp(-5 * (Xh ** 2).sum(1))])
    Yh = f + 0.1 * rng.standard_normal(2000)
    y, conf = model.predict_conf(Xh, cutoff=0.001)
    inside = np.abs(Yh - y[:, 0]) <= 2 * conf[:, 0]
    coverage = inside.mean()
    # conf is one standard deviation, so a 2-sigma band of a well-calibrated Gaussian
    # would cover about 95 %; the bounds leave room on both sides
    assert 0.93 <= coverage <= 0.995, coverage
    # and on the noiseless grid, the official LWPR C library v1.2.6's figures: mean conf
    # 0.1595, 100 % coverage
    _, _, Xt, Yt = cross
    yt, ct = model.predict_conf(Xt, cutoff=0.001)
    assert ct.mean() == pytest.approx(0.1595, abs=5e-4)
    assert np.all(np.abs(yt - Yt) <= 2 * ct)


def test_far_from_data(reference):
    # official LWPR C library v1.2.6, reference model outside the data: cutoff 0 gives the
    # linear extrapolation of the least-distant RFs, cutoff > 0 gives 0 with conf 1e20
    model, _ = reference
    y, c, w = model.predict_conf(np.array([[1.5, 0.0], [3.0, 3.0]]), return_w_max=True)
    assert y[0, 0] == pytest.approx(1.008, abs=1e-3)
    assert c[0, 0] == pytest.approx(24.6, rel=1e-2)
    assert y[1, 0] == pytest.approx(-0.373, abs=1e-3)
    assert c[1, 0] == pytest.approx(2.7e24, rel=5e-2)
    assert np.all(w < 0.01)
    y, c = model.predict_conf(np.array([1.5, 0.0]), cutoff=0.001)
    assert y[0] == 0.0 and c[0] == 1e20
    # far beyond: every activation underflows; documented zeros, no NaN
    far = np.array([[1e3, -1e3], [1e150, 0.0]])
    y, c, w = model.predict_conf(far, return_w_max=True)
    yj, J = model.predict_jacobian(far)
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(c)) and np.all(np.isfinite(J))
    assert np.all(y == 0.0) and np.all(c == 1e20) and np.all(w == 0.0)


def check_jacobian(model, Xq, h=1e-6):
    _, J = model.predict_jacobian(Xq, cutoff=0.0)
    n = Xq.shape[1]
    fd = np.empty_like(J)
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        fd[:, :, j] = (model.predict(Xq + e) - model.predict(Xq - e)) / (2 * h)
    scale = np.maximum(np.abs(J), 1e-3 * np.abs(J).max())
    return np.max(np.abs(J - fd) / scale)


def test_jacobian_matches_central_differences(reference):
    model, _ = reference
    g = np.linspace(-0.95, 0.95, 12)
    Xq = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    assert check_jacobian(model, Xq) < 1e-6


@pytest.mark.parametrize("kernel", ["gaussian", "bisquare"])
def test_jacobian_multi_input_multi_output(kernel):
    # 4 inputs (scaled), 2 outputs, diagonal metric, norm_in/norm_out active
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (1500, 4)) * [1.0, 2.0, 0.5, 3.0]
    Y = np.stack([np.sin(2 * X[:, 0]) + 0.3 * X[:, 1], X[:, 2] * X[:, 3]], 1)
    model = ilqg_ld.LWPR(4, 2, init_D=[4.0, 2.0, 6.0, 1.0], norm_in=[1.0, 2.0, 0.5, 3.0],
                         norm_out=[1.0, 2.0], kernel=kernel, w_gen=0.2)
    model.fit(X, Y, n_epochs=2)
    Xq = rng.uniform(-0.8, 0.8, (30, 4)) * [1.0, 2.0, 0.5, 3.0]
    y, _ = model.predict_jacobian(Xq)
    if kernel == "bisquare":
        keep = np.all(np.abs(y) > 0, axis=1)  # drop points outside every RF support
        Xq = Xq[keep]
    assert len(Xq) > 10
    assert check_jacobian(model, Xq) < 1e-6


def test_slope_and_projection_paths_agree(reference, cross):
    # predict/predict_jacobian evaluate RFs through their slopes, predict_conf
    # through the PLS projections (both are library paths); equal to rounding
    model, _ = reference
    Xq = cross[2]
    for cutoff in (0.0, 0.001):
        y_slope = model.predict(Xq, cutoff)
        y_proj, _ = model.predict_conf(Xq, cutoff)
        np.testing.assert_allclose(y_slope, y_proj, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(model.predict_jacobian(Xq, cutoff)[0], y_slope)


def test_batched_equals_per_point(reference, cross):
    model, _ = reference
    Xq = cross[2][::37]
    Y, C = model.predict_conf(Xq, cutoff=0.001)
    Yj, J = model.predict_jacobian(Xq)
    for t, x in enumerate(Xq):
        y1, c1 = model.predict_conf(x, cutoff=0.001)
        assert y1.shape == (1,) and c1.shape == (1,)
        np.testing.assert_array_equal(y1, Y[t])
        np.testing.assert_array_equal(c1, C[t])
        yj1, J1 = model.predict_jacobian(x)
        assert J1.shape == (1, 2)
        np.testing.assert_array_equal(J1, J[t])
        np.testing.assert_array_equal(yj1, Yj[t])
        np.testing.assert_array_equal(model.predict(x), model.predict(Xq[t:t + 1])[0])


def test_partial_fit_equals_update_stream(cross):
    X, Y, Xt, _ = cross
    a = ilqg_ld.LWPR(2, 1, **REF)
    b = ilqg_ld.LWPR(2, 1, **REF)
    c = ilqg_ld.LWPR(2, 1, **REF)  # one row per partial_fit call (the single-sample kernel)
    for e in range(2):
        order = np.random.default_rng(e).permutation(len(X))
        for i in order:
            a.update(X[i], Y[i])
            yc = c.partial_fit(X[i:i + 1], Y[i:i + 1])
            assert yc is c
        b.partial_fit(X[order], Y[order])
    assert_same_state(a, b)
    assert_same_state(a, c)
    np.testing.assert_array_equal(a.predict(Xt), b.predict(Xt))


def model_state(model):
    st = model.__getstate__()["_state"]
    return {k: v for k, v in st.items()}


def assert_same_state(a, b):
    sa, sb = model_state(a), model_state(b)
    assert sa.keys() == sb.keys()
    for key in sa:
        if isinstance(sa[key], np.ndarray):
            np.testing.assert_array_equal(sa[key], sb[key], err_msg=key)
        else:
            assert sa[key] == sb[key], key


def test_prediction_is_side_effect_free(reference, cross):
    model, _ = reference
    before = model_state(model)
    model.predict_jacobian(cross[2][:50])
    model.predict_conf(cross[2][:50], cutoff=0.001)
    model.receptive_fields()
    after = model_state(model)
    for key in before:
        if isinstance(before[key], np.ndarray):
            np.testing.assert_array_equal(before[key], after[key])


def test_duplicate_order_invariance():
    # property test (a project convention): duplicated samples fed in either order give
    # the same model
    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, (200, 2))
    Y = np.sin(3 * X[:, :1])
    Xd = np.repeat(X, 2, axis=0)
    Yd = np.repeat(Y, 2, axis=0)
    a = ilqg_ld.LWPR(2, 1, w_gen=0.2).partial_fit(Xd, Yd)
    b = ilqg_ld.LWPR(2, 1, w_gen=0.2)
    for i in range(len(Xd)):
        j = i ^ 1  # swap the members of each identical pair
        b.update(Xd[j], Yd[j])
    assert_same_state(a, b)


def test_one_input_model():
    # nIn = 1: R stays 1 and R' = 0 occurs in the first samples, an edge case of the
    # official LWPR C library's update (src/lwpr_aux.c)
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (600, 1))
    Y = np.sin(3 * X) + 0.05 * rng.standard_normal((600, 1))
    model = ilqg_ld.LWPR(1, 1, init_D=20.0).fit(X, Y, n_epochs=5)
    Xq = np.linspace(-0.9, 0.9, 50)[:, None]
    assert np.max(np.abs(model.predict(Xq) - np.sin(3 * Xq))) < 0.1
    assert np.all(model.receptive_fields()["n_reg"] == 1)
    assert check_jacobian(model, Xq) < 1e-6


def test_pruning_removes_wider_rf():
    # the official LWPR C library v1.2.6 (src/lwpr_aux.c) prunes the RF with the smaller
    # trace(D), the wider one (its MATLAB code and documentation remove the narrower)
    model = ilqg_ld.LWPR(1, 1, init_D=1.0, update_D=False, w_gen=0.1, w_prune=0.5,
                         kernel="gaussian")
    model.update(np.array([0.0]), np.array([0.0]))
    model.update(np.array([3.0]), np.array([0.0]))  # w = exp(-4.5) < w_gen: new RF
    assert model.num_rfs.tolist() == [2]
    # make RF 1 (centre 3) wide: D = 0.1, so both fire above w_prune at x = 1.0
    st = model._state
    from ilqg_ld.learners import _lwpr_kernels as K

    st["F"][0, 1, K.FD] = 0.1
    st["F"][0, 1, K.FM] = np.sqrt(0.1)
    st["Q"][0, 1, K.QDG] = 0.1
    model.update(np.array([1.0]), np.array([0.0]))
    assert model.num_rfs.tolist() == [1]
    assert model.n_pruned_.tolist() == [1]
    np.testing.assert_array_equal(model.rf_centers(), [[0.0]])


def test_bisquare_pruning_swap_remove_stays_consistent():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (3000, 2))
    Y = np.sin(2 * X[:, :1]) * np.cos(2 * X[:, 1:])
    model = ilqg_ld.LWPR(2, 1, init_D=10.0, w_prune=0.7, w_gen=0.3, kernel="bisquare")
    model.partial_fit(X, Y)
    assert model.n_pruned_[0] > 0
    rf = model.receptive_fields()
    assert len(rf["centre"]) == model.num_rfs[0]
    assert np.all(np.isfinite(model.predict(X[:100])))


@pytest.mark.slow
def test_ten_seed_spread(cross):
    # official LWPR C library v1.2.6, seeds 0, 1000, ..., 9000: nMSE 0.0355 +- 0.0037
    # (std), min 0.0322, max 0.0433; 37-46 RFs
    _, _, Xt, Yt = cross
    res = []
    for seed in range(0, 10000, 1000):
        model = ilqg_ld.LWPR(2, 1, **REF).fit(cross[0], cross[1], n_epochs=20,
                                              seed=seed)
        res.append((nmse(model, Xt, Yt), int(model.num_rfs[0])))
    err = np.array([r[0] for r in res])
    rfs = [r[1] for r in res]
    assert err.mean() == pytest.approx(0.0355, abs=5e-4)
    assert err.std() == pytest.approx(0.0037, abs=5e-4)
    assert err.min() == pytest.approx(0.0322, abs=1e-4)
    assert err.max() == pytest.approx(0.0433, abs=1e-4)
    assert min(rfs) == 37 and max(rfs) == 46


@pytest.mark.slow
def test_ten_seed_spread_diag_variant(cross):
    # official LWPR C library v1.2.6, same 10 seeds: nMSE 0.0375 +- 0.0024, 46-52 RFs
    _, _, Xt, Yt = cross
    res = [ilqg_ld.LWPR(2, 1, **DIAG).fit(cross[0], cross[1], n_epochs=20, seed=s)
           for s in range(0, 10000, 1000)]
    err = np.array([nmse(m, Xt, Yt) for m in res])
    rfs = [int(m.num_rfs[0]) for m in res]
    assert err.mean() == pytest.approx(0.0375, abs=5e-4)
    assert err.std() == pytest.approx(0.0024, abs=5e-4)
    assert min(rfs) == 46 and max(rfs) == 52


def test_the_stored_cross_data_follow_the_documented_generator():
    # the stored arrays are the generator's: inputs bit for bit, targets to an ulp or two
    # (NumPy's exp rounds differently on different CPUs, so the stored files are the reference)
    from _cross_data import NAMES, load, regenerate

    stored = dict(zip(NAMES, load()))
    fresh = regenerate()
    for name in ("X_train", "X_test"):
        np.testing.assert_array_equal(fresh[name], stored[name])
    for name in ("Y_train", "Y_test"):
        np.testing.assert_allclose(fresh[name], stored[name], rtol=1e-15, atol=1e-16)
