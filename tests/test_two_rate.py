"""TwoRateLearner: stages, residual learning, Jacobian vs finite differences, bad input, io."""
from __future__ import annotations

import pickle

import numpy as np
import pytest

import ilqg_ld
from _zero_learner import ZeroLearner

N_IN = 3


def _plant(X):
    return np.stack([np.sin(2 * X[:, 0]) + X[:, 1] * X[:, 2], np.cos(X[:, 1]) - X[:, 2]], axis=1)


def _residual(X):
    # smooth, small correction (a "force field" on top of the plant)
    return np.stack([0.3 + 0.2 * X[:, 0], 0.4 - 0.5 * X[:, 1] ** 2], axis=1)


def _lwpr(**kw):
    opts = dict(init_D=4.0, update_D=False, init_alpha=50.0, w_gen=0.2, diag_only=True)
    opts.update(kw)
    return ilqg_ld.LWPR(N_IN, 2, **opts)


def _fresh():
    return ilqg_ld.TwoRateLearner(_lwpr(), _lwpr(init_D=4.0, init_lambda=0.995,
                                                 final_lambda=0.995))


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (3000, N_IN))
    return X, _plant(X)


@pytest.fixture(scope="module")
def babbled(data):
    X, Y = data
    tr = _fresh()
    tr.partial_fit(X, Y)
    return tr


def _state(tr):
    return pickle.dumps((tr.slow, tr.fast, tr.learn_slow))


def test_babbling_trains_slow_only_then_consolidate_trains_fast(data, babbled):
    X, Y = data
    tr = pickle.loads(pickle.dumps(babbled))
    assert tr.learn_slow and tr.slow.n_updates_ == X.shape[0]
    assert np.all(tr.fast.num_rfs == 0)
    np.testing.assert_array_equal(tr.num_rfs, tr.slow.num_rfs)
    # untrained fast model contributes exactly nothing
    Q = X[:50]
    np.testing.assert_array_equal(tr.predict(Q), tr.slow.predict(Q))
    _, J = tr.predict_jacobian(Q)
    np.testing.assert_array_equal(J, tr.slow.predict_jacobian(Q)[1])
    _, C = tr.predict_conf(Q)
    np.testing.assert_array_equal(C, tr.slow.predict_conf(Q)[1])
    slow_before = pickle.dumps(tr.slow)
    assert tr.consolidate() is tr and tr.learn_slow is False
    tr.partial_fit(X[:500], Y[:500] + _residual(X[:500]))
    assert pickle.dumps(tr.slow) == slow_before  # frozen
    assert tr.fast.n_updates_ == 500
    np.testing.assert_array_equal(tr.num_rfs, tr.slow.num_rfs + tr.fast.num_rfs)
    yp = tr.update(X[500], Y[500] + _residual(X[500:501])[0])
    assert yp.shape == (2,) and tr.fast.n_updates_ == 501


def test_fast_model_learns_the_residual_of_the_slow_model(data, babbled):
    X, Y = data
    tr = pickle.loads(pickle.dumps(babbled)).consolidate()
    rng = np.random.default_rng(1)
    Xp = rng.uniform(-1, 1, (4000, N_IN))
    tr.partial_fit(Xp, _plant(Xp) + _residual(Xp))
    Xq = rng.uniform(-0.8, 0.8, (500, N_IN))
    # slow + fast approaches slow + r: the fast model learned the residual (the slow
    # model's own error on its training data is small next to r)
    err = np.sqrt(np.mean((tr.predict(Xq) - (tr.slow.predict(Xq) + _residual(Xq))) ** 2, axis=0))
    size = np.sqrt(np.mean(_residual(Xq) ** 2, axis=0))
    assert np.all(err < 0.25 * size), (err, size)
    # ... and so it beats the slow model alone on the perturbed plant
    want = _plant(Xq) + _residual(Xq)
    e_two = np.sqrt(np.mean((tr.predict(Xq) - want) ** 2))
    e_slow = np.sqrt(np.mean((tr.slow.predict(Xq) - want) ** 2))
    assert e_two < 0.5 * e_slow, (e_two, e_slow)
    np.testing.assert_allclose(tr.predict(Xq), tr.slow.predict(Xq) + tr.fast.predict(Xq),
                               rtol=0, atol=1e-15)


def test_jacobian_matches_central_differences_and_conf(data, babbled):
    X, Y = data
    tr = pickle.loads(pickle.dumps(babbled)).consolidate()
    tr.partial_fit(X[:800], Y[:800] + _residual(X[:800]))
    Xq = np.random.default_rng(2).uniform(-0.7, 0.7, (20, N_IN))
    Yj, J = tr.predict_jacobian(Xq)
    assert J.shape == (20, 2, N_IN)
    np.testing.assert_array_equal(Yj, tr.predict(Xq))
    h = 1e-6
    J_fd = np.empty_like(J)
    for i in range(N_IN):
        e = np.zeros(N_IN)
        e[i] = h
        J_fd[:, :, i] = (tr.predict(Xq + e) - tr.predict(Xq - e)) / (2 * h)
    rel = np.max(np.abs(J - J_fd)) / np.max(np.abs(J))
    assert rel < 1e-6, rel
    Yc, C = tr.predict_conf(Xq)
    np.testing.assert_allclose(Yc, Yj, rtol=0, atol=1e-12)
    assert C.shape == (20, 2) and np.all(C > 0) and np.all(np.isfinite(C))
    Cs = tr.slow.predict_conf(Xq)[1]
    Cf = tr.fast.predict_conf(Xq)[1]
    np.testing.assert_allclose(C, np.sqrt(Cs ** 2 + Cf ** 2), rtol=1e-14)
    _, _, W = tr.predict_conf(Xq, return_w_max=True)
    np.testing.assert_array_equal(W, tr.slow.predict_conf(Xq, return_w_max=True)[2])
    np.testing.assert_array_equal(tr.max_activation(Xq), W)
    np.testing.assert_array_equal(tr.rf_centers(1), tr.slow.rf_centers(1))
    assert tr.receptive_fields(0)["centre"].shape == (tr.slow.num_rfs[0], N_IN)


def test_constructor_validation():
    with pytest.raises(TypeError, match="slow"):
        ilqg_ld.TwoRateLearner(object(), _lwpr())
    with pytest.raises(TypeError, match="fast"):
        ilqg_ld.TwoRateLearner(_lwpr(), "model")
    with pytest.raises(ValueError, match="fast"):
        ilqg_ld.TwoRateLearner(_lwpr(), ilqg_ld.LWPR(N_IN + 1, 2))
    with pytest.raises(ValueError, match="fast"):
        ilqg_ld.TwoRateLearner(_lwpr(), ilqg_ld.LWPR(N_IN, 1))
    m = _lwpr()
    with pytest.raises(ValueError, match="different"):
        ilqg_ld.TwoRateLearner(m, m)
    with pytest.raises(TypeError, match="learn_slow"):
        ilqg_ld.TwoRateLearner(_lwpr(), _lwpr(), learn_slow=1)
    assert isinstance(_fresh(), ilqg_ld.Learner)


@pytest.mark.parametrize("stage", ["babbling", "consolidated"])
def test_bad_input_leaves_both_models_unchanged(data, babbled, stage):
    X, Y = data
    tr = pickle.loads(pickle.dumps(babbled))
    if stage == "consolidated":
        tr.consolidate()
        tr.partial_fit(X[:200], Y[:200] + 0.1)
    before = _state(tr)
    Xbad = X[:10].copy()
    Xbad[3, 1] = np.nan
    cases = [
        (lambda: tr.partial_fit(Xbad, Y[:10]), ValueError, "X"),
        (lambda: tr.partial_fit(X[:10], Y[:9]), ValueError, "Y"),
        (lambda: tr.partial_fit(X[:10, :2], Y[:10]), ValueError, "X"),
        (lambda: tr.partial_fit(X[:10], np.full((10, 2), np.inf)), ValueError, "Y"),
        (lambda: tr.partial_fit("abc", Y[:10]), TypeError, "X"),
        (lambda: tr.update(X[0, :2], Y[0]), ValueError, "x"),
        (lambda: tr.update(X[0], [1.0, np.nan]), ValueError, "y"),
        (lambda: tr.predict(X[:3, :2]), ValueError, "X"),
        (lambda: tr.predict_jacobian(Xbad), ValueError, "X"),
    ]
    for call, exc, name in cases:
        with pytest.raises(exc, match=rf"\b{name}\b"):
            call()
        assert _state(tr) == before


def test_pickle_and_save_load_round_trip(tmp_path, data, babbled):
    X, Y = data
    tr = pickle.loads(pickle.dumps(babbled)).consolidate()
    tr.partial_fit(X[:300], Y[:300] + _residual(X[:300]))
    path = tmp_path / "model.npz"
    tr.save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["model.npz"]  # no temp file left
    for other in (pickle.loads(pickle.dumps(tr)), ilqg_ld.TwoRateLearner.load(path)):
        assert other.learn_slow is False
        Xq = X[2000:2100]
        np.testing.assert_array_equal(other.predict(Xq), tr.predict(Xq))
        # both continue learning identically
        a = pickle.loads(pickle.dumps(tr))
        a.partial_fit(X[300:600], Y[300:600])
        other.partial_fit(X[300:600], Y[300:600])
        np.testing.assert_array_equal(other.predict(Xq), a.predict(Xq))
        np.testing.assert_array_equal(other.predict_jacobian(Xq)[1], a.predict_jacobian(Xq)[1])
    # babbling stage and an empty fast model survive too
    fresh = _fresh()
    fresh.save(path)
    back = ilqg_ld.TwoRateLearner.load(path)
    assert back.learn_slow is True and np.all(back.num_rfs == 0)
    back.partial_fit(X[:100], Y[:100])
    ref = _fresh().partial_fit(X[:100], Y[:100])
    np.testing.assert_array_equal(back.predict(X[:20]), ref.predict(X[:20]))


def test_load_rejects_corrupt_and_foreign_files(tmp_path, babbled):
    good = tmp_path / "good.npz"
    babbled.save(good)
    lw = tmp_path / "lwpr.npz"
    babbled.slow.save(lw)
    with pytest.raises(ValueError, match="not an ilqg_ld TwoRateLearner file"):
        ilqg_ld.TwoRateLearner.load(lw)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file at all")
    with pytest.raises(ValueError, match="TwoRateLearner"):
        ilqg_ld.TwoRateLearner.load(junk)
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(good.read_bytes()[:2000])
    with pytest.raises(ValueError, match="TwoRateLearner"):
        ilqg_ld.TwoRateLearner.load(trunc)
    with pytest.raises(FileNotFoundError):
        ilqg_ld.TwoRateLearner.load(tmp_path / "missing.npz")
    # a tampered state array is caught by the LWPR state checks
    with np.load(good, allow_pickle=False) as d:
        members = {k: d[k] for k in d.files}
    members["slow.cnt"] = members["slow.cnt"] + 10 ** 6
    bad = tmp_path / "bad.npz"
    np.savez(bad, **members)
    with pytest.raises(ValueError, match="slow model"):
        ilqg_ld.TwoRateLearner.load(bad)
    import json
    header = json.loads(str(members["header"][()]))
    header["version"] = 99
    members["header"] = np.array(json.dumps(header))
    np.savez(bad, **members)
    with pytest.raises(ValueError, match="version"):
        ilqg_ld.TwoRateLearner.load(bad)
    with pytest.raises(TypeError, match="LWPR"):
        ilqg_ld.TwoRateLearner(_lwpr(), _Plain()).save(tmp_path / "x.npz")


class _Plain(ZeroLearner):
    """A minimal non-LWPR learner (predicts 0)."""

    def __init__(self, n_in=N_IN):
        super().__init__(n_in)


def test_gp_base_and_input_subset_round_trip(tmp_path, data):
    # the studies' default learner: a GP slow model and a fast LWPR behind an InputSubset
    X, Y = data
    gp = ilqg_ld.GaussianProcess(N_IN, 2, max_points=150, n_fit=600, n_hyper=80)
    fast = ilqg_ld.InputSubset(ilqg_ld.LWPR(2, 2, init_D=4.0, init_lambda=0.995,
                                            final_lambda=0.995), (0, 2), N_IN)
    tr = ilqg_ld.TwoRateLearner(gp, fast).partial_fit(X[:800], Y[:800]).consolidate()
    tr.partial_fit(X[800:1100], Y[800:1100] + _residual(X[800:1100]))
    path = tmp_path / "gp_two_rate.npz"
    tr.save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["gp_two_rate.npz"]
    back = ilqg_ld.TwoRateLearner.load(path)
    assert isinstance(back.slow, ilqg_ld.GaussianProcess) and back.fast.indices == (0, 2)
    assert back.learn_slow is False and back.slow.n_fitted_ == 600
    Xq = X[2000:2050]
    np.testing.assert_array_equal(back.predict(Xq), tr.predict(Xq))
    np.testing.assert_array_equal(back.predict_jacobian(Xq)[1], tr.predict_jacobian(Xq)[1])
    a = pickle.loads(pickle.dumps(tr))
    for m in (a, back):  # both continue learning (the fast model) identically
        m.partial_fit(X[1100:1300], Y[1100:1300])
    np.testing.assert_array_equal(back.predict(Xq), a.predict(Xq))
    # a corrupt GP part and an unknown part kind fail clearly
    from ilqg_ld.io import read_npz, write_npz

    header, arrays = read_npz(path, "model")
    bad = tmp_path / "bad.npz"
    write_npz(bad, header, {k: v for k, v in arrays.items()
                                            if k != "slow._alpha"})
    with pytest.raises(ValueError, match="slow model of the TwoRateLearner.*corrupt "
                                         "GaussianProcess"):
        ilqg_ld.TwoRateLearner.load(bad)
    write_npz(bad, {**header, "fast": {**header["fast"], "kind": "gp"}}, arrays)
    with pytest.raises(ValueError, match="fast model.*kind 'gp'"):
        ilqg_ld.TwoRateLearner.load(bad)


def test_version_1_files_load_and_unsaveable_models_are_named(tmp_path, babbled):
    from ilqg_ld.io import read_npz, write_npz

    path = tmp_path / "v2.npz"
    babbled.save(path)
    header, arrays = read_npz(path, "model")
    assert header["version"] == 3 and header["slow"]["kind"] == "lwpr"
    v1 = {**header, "version": 1, "slow": header["slow"]["model"],
          "fast": header["fast"]["model"]}
    write_npz(tmp_path / "v1.npz", v1, arrays)
    old = ilqg_ld.TwoRateLearner.load(tmp_path / "v1.npz")
    Xq = np.random.default_rng(3).uniform(-1, 1, (20, N_IN))
    np.testing.assert_array_equal(old.predict(Xq), babbled.predict(Xq))
    import arm_models

    prior = ilqg_ld.TwoRateLearner(arm_models.PlantPrior(arm_models.KawatoArm()),
                                   ilqg_ld.LWPR(10, 2), learn_slow=False)
    with pytest.raises(TypeError, match="slow model; got PlantPrior"):
        prior.save(tmp_path / "prior.npz")
    assert not (tmp_path / "prior.npz").exists()


FAMILY_PARTS = {
    "lwr": lambda n: ilqg_ld.LWR(n, 2, bandwidth=0.6),
    "knn": lambda n: ilqg_ld.KNNRegressor(n, 2, n_neighbors=6, weights="distance"),
    "rbf": lambda n: ilqg_ld.RBFNetwork(n, 2, n_centers=30),
    "rfwr": lambda n: ilqg_ld.RFWR(n, 2, init_D=4.0),
    "blwr": lambda n: ilqg_ld.BayesianLWR(n, 2, init_h=4.0),
    "cmac": lambda n: ilqg_ld.CMAC(n, 2, n_tilings=4, quantum=0.25),
}


@pytest.mark.parametrize("slow_kind, fast_kind, subset", [
    ("lwr", "rfwr", False), ("rbf", "knn", True), ("blwr", "cmac", False),
    ("cmac", "lwr", True), ("knn", "blwr", True), ("rfwr", "rbf", False)])
def test_family_parts_round_trip(slow_kind, fast_kind, subset, tmp_path, data):
    """A TwoRateLearner of family learners (the study kind "two-rate" with [learner.slow]
    and [learner.fast] tables) saves and loads: same predictions and Jacobians, same
    further learning, part kinds in the header, no temporary file left behind."""
    X, Y = data
    idx = (0, 2)
    fast = (ilqg_ld.InputSubset(FAMILY_PARTS[fast_kind](len(idx)), idx, N_IN) if subset
            else FAMILY_PARTS[fast_kind](N_IN))
    tr = ilqg_ld.TwoRateLearner(FAMILY_PARTS[slow_kind](N_IN), fast)
    tr.partial_fit(X[:400], Y[:400])
    tr.consolidate()
    tr.partial_fit(X[400:600], Y[400:600] + _residual(X[400:600]))
    path = tmp_path / "two_rate.npz"
    tr.save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["two_rate.npz"]
    from ilqg_ld.io import read_npz

    header, _ = read_npz(path, "model")
    assert header["version"] == 3 and header["slow"]["kind"] == slow_kind
    if subset:
        assert header["fast"]["kind"] == "input_subset"
        assert header["fast"]["inner"] == fast_kind
    else:
        assert header["fast"]["kind"] == fast_kind
    back = ilqg_ld.TwoRateLearner.load(path)
    assert type(back.slow) is type(tr.slow) and type(back.fast) is type(tr.fast)
    assert back.learn_slow is False
    if subset:
        assert back.fast.indices == idx and type(back.fast.learner) is type(tr.fast.learner)
    Xq = X[2000:2030]
    np.testing.assert_array_equal(back.predict(Xq), tr.predict(Xq))
    np.testing.assert_array_equal(back.predict_jacobian(Xq)[1], tr.predict_jacobian(Xq)[1])
    a = pickle.loads(pickle.dumps(tr))
    for m in (a, back):  # both continue learning (the fast model) identically
        m.partial_fit(X[600:700], Y[600:700] + _residual(X[600:700]))
    np.testing.assert_array_equal(back.predict(Xq), a.predict(Xq))
    # an unlearned fast family model (the babbling stage) survives too
    fresh = ilqg_ld.TwoRateLearner(FAMILY_PARTS[slow_kind](N_IN), FAMILY_PARTS[fast_kind](N_IN))
    fresh.partial_fit(X[:300], Y[:300])
    fresh.save(path)
    again = ilqg_ld.TwoRateLearner.load(path)
    assert again.learn_slow is True and not again.fast._is_fitted()
    np.testing.assert_array_equal(again.predict(Xq), fresh.predict(Xq))


def test_family_part_errors_name_the_part(tmp_path, data):
    X, Y = data
    tr = ilqg_ld.TwoRateLearner(FAMILY_PARTS["lwr"](N_IN), FAMILY_PARTS["rfwr"](N_IN))
    tr.partial_fit(X[:300], Y[:300])
    path = tmp_path / "tr.npz"
    tr.save(path)
    from ilqg_ld.io import read_npz, write_npz

    header, arrays = read_npz(path, "model")
    bad = tmp_path / "bad.npz"
    write_npz(bad, header, {k: v for k, v in arrays.items() if k != "slow.X_"})
    with pytest.raises(ValueError, match="slow model of the TwoRateLearner.*incomplete"):
        ilqg_ld.TwoRateLearner.load(bad)
    write_npz(bad, {**header, "slow": {**header["slow"], "kind": "input_subset"}}, arrays)
    with pytest.raises(ValueError, match="slow model.*kind 'input_subset'"):
        ilqg_ld.TwoRateLearner.load(bad)
    write_npz(bad, {**header, "fast": {**header["fast"], "kind": "lwr"}}, arrays)
    with pytest.raises(ValueError, match="fast model of the TwoRateLearner"):
        ilqg_ld.TwoRateLearner.load(bad)
    class MyLWR(ilqg_ld.LWR):  # not a registered class: it would load as an LWR
        pass

    with pytest.raises(TypeError, match="slow model; got MyLWR"):
        ilqg_ld.TwoRateLearner(MyLWR(N_IN, 2), FAMILY_PARTS["lwr"](N_IN)).save(tmp_path / "x.npz")
    with pytest.raises(TypeError, match="fast model; got _Plain"):
        ilqg_ld.TwoRateLearner(FAMILY_PARTS["lwr"](N_IN), _Plain()).save(tmp_path / "x.npz")
    assert not (tmp_path / "x.npz").exists()


def test_version_2_input_subset_parts_are_lwpr(tmp_path, data):
    X, Y = data
    fast = ilqg_ld.InputSubset(ilqg_ld.LWPR(2, 2, init_D=4.0), (0, 2), N_IN)
    tr = ilqg_ld.TwoRateLearner(_lwpr(), fast).partial_fit(X[:500], Y[:500]).consolidate()
    tr.partial_fit(X[500:700], Y[500:700] + _residual(X[500:700]))
    path = tmp_path / "v3.npz"
    tr.save(path)
    from ilqg_ld.io import read_npz, write_npz

    header, arrays = read_npz(path, "model")
    assert header["fast"]["inner"] == "lwpr"
    v2 = {**header, "version": 2,
          "fast": {k: v for k, v in header["fast"].items() if k != "inner"}}
    write_npz(tmp_path / "v2.npz", v2, arrays)
    back = ilqg_ld.TwoRateLearner.load(tmp_path / "v2.npz")
    assert isinstance(back.fast.learner, ilqg_ld.LWPR)
    np.testing.assert_array_equal(back.predict(X[:20]), tr.predict(X[:20]))
