"""LWPR public contract: parameters, validation, robustness, persistence."""
from __future__ import annotations

import copy
import pickle
import zipfile

import numpy as np
import pytest

import ilqg_ld

# settings of the cross-function protocol of the official LWPR C library v1.2.6
# (its matlab/test_lwpr_2D.m: full metric, meta learning), the source of the
# reference figures below
REF = dict(init_D=25.0, init_alpha=250.0, w_gen=0.2, diag_only=False, meta=True,
           meta_rate=250.0)


@pytest.fixture(scope="module")
def data(cross_data):
    return cross_data


@pytest.fixture(scope="module")
def trained(data):
    return ilqg_ld.LWPR(2, 1, **REF).fit(data[0], data[1], n_epochs=20, seed=0)


def fresh(trained):
    return pickle.loads(pickle.dumps(trained))


def snapshot(model):
    st = model.__dict__.get("_state")
    if st is None:
        return None
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in st.items()}


def assert_unchanged(before, model):
    after = snapshot(model)
    if before is None:
        assert after is None or int(after["mstat"][0]) == 0
        return
    for key, val in before.items():
        if isinstance(val, np.ndarray):
            assert val.shape == after[key].shape and val.tobytes() == after[key].tobytes(), key
        else:
            assert val == after[key], key


def nmse(model, Xt, Yt):
    return float(np.mean((model.predict(Xt, 0.001) - Yt) ** 2) / Yt.var())


# ------------------------------------------------------------------ params
def test_init_stores_only_and_defaults_are_the_library_ones():
    m = ilqg_ld.LWPR(3, 2)
    p = m.get_params()
    assert p == dict(n_in=3, n_out=2, init_D=25.0, init_alpha=50.0, norm_in=1.0,
                     norm_out=1.0, diag_only=True, update_D=True, meta=False,
                     meta_rate=250.0, penalty=1e-6, w_gen=0.1, w_prune=1.0,
                     init_lambda=0.999, final_lambda=0.99999, tau_lambda=0.9999,
                     init_S2=1e-10, add_threshold=0.5, kernel="gaussian",
                     robust_clip=None, max_rfs=None)
    # no validation in __init__ (scikit-learn contract): errors come at first use
    bad = ilqg_ld.LWPR(2, 1, w_gen=5.0)
    assert bad.w_gen == 5.0
    with pytest.raises(ValueError, match="w_gen"):
        bad.update(np.zeros(2), np.zeros(1))
    assert set(vars(ilqg_ld.LWPR(2, 1))) == set(p)


def test_set_params_and_clone():
    m = ilqg_ld.LWPR(2, 1)
    assert m.set_params(w_gen=0.3, meta=True) is m
    assert m.w_gen == 0.3 and m.meta is True
    with pytest.raises(TypeError, match="Invalid parameter 'nope'"):
        m.set_params(nope=1)
    clone = ilqg_ld.LWPR(**m.get_params())
    assert clone.get_params() == m.get_params()
    assert "w_gen=0.3" in repr(m)


@pytest.mark.parametrize("name, value", [
    ("n_in", 3), ("n_out", 2), ("kernel", "bisquare"), ("norm_in", 2.0),
    ("norm_in", [1.0, 2.0]), ("norm_out", 3.0), ("diag_only", True), ("n_in", "2"),
])
def test_structural_params_locked_after_learning(trained, data, name, value):
    m = fresh(trained)
    before = snapshot(m)
    params = m.get_params()
    y0 = m.predict(data[2][:5])
    with pytest.raises(ValueError, match=rf"^{name} is fixed once the model has learned.*reset"):
        m.set_params(w_gen=0.3, **{name: value})
    assert_unchanged(before, m)
    assert m.get_params() == params  # nothing set, not even the valid w_gen
    assert np.array_equal(m.predict(data[2][:5]), y0)
    # equal values are accepted; reset() frees the structure
    m.set_params(n_in=2, n_out=1, kernel="Gaussian", norm_in=[1.0, 1.0], diag_only=False)
    assert np.array_equal(m.predict(data[2][:5]), y0)
    m.reset().set_params(**{name: value})
    m.set_params(**params)
    # non-structural parameters apply to later updates
    m.set_params(w_gen=0.25)
    m.update(data[0][0], data[1][0])


@pytest.mark.parametrize("name, value, exc", [
    ("n_in", 0, ValueError), ("n_in", 2.5, TypeError), ("n_out", "1", TypeError),
    ("init_D", -1.0, ValueError), ("init_D", [[1.0, 2.0], [2.0, 1.0]], ValueError),
    ("init_D", [1.0, 2.0, 3.0], ValueError), ("init_D", [[1.0, 0.5], [0.0, 1.0]], ValueError),
    ("init_alpha", -1.0, ValueError), ("norm_in", [1.0, 0.0], ValueError),
    ("norm_out", np.nan, ValueError), ("diag_only", 1, TypeError),
    ("meta_rate", 0.0, ValueError), ("penalty", -1e-6, ValueError),
    ("w_gen", 1.0, ValueError), ("w_prune", 0.0, ValueError),
    ("init_lambda", 1.5, ValueError), ("tau_lambda", "x", TypeError),
    ("init_S2", 0.0, ValueError), ("add_threshold", -0.5, ValueError),
    ("kernel", "tricube", ValueError), ("kernel", 0, TypeError),
    ("robust_clip", 0.0, ValueError), ("max_rfs", 0, ValueError),
    ("max_rfs", 3.0, TypeError),
])
def test_bad_hyperparameters_name_the_argument(name, value, exc):
    m = ilqg_ld.LWPR(2, 1, **{name: value}) if name not in ("n_in", "n_out") else \
        ilqg_ld.LWPR(**{"n_in": 2, "n_out": 1, name: value})
    with pytest.raises(exc, match=name):
        m.partial_fit(np.zeros((3, 2)), np.zeros((3, 1)))


def test_vector_and_matrix_parameters():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (300, 2))
    Y = X[:, :1] ** 2
    a = ilqg_ld.LWPR(2, 1, init_D=[25.0, 25.0], init_alpha=50.0).partial_fit(X, Y)
    b = ilqg_ld.LWPR(2, 1, init_D=25.0 * np.eye(2), init_alpha=np.full((2, 2), 50.0))
    b.partial_fit(X, Y)
    np.testing.assert_array_equal(a.predict(X), b.predict(X))
    full = ilqg_ld.LWPR(2, 1, init_D=[[20.0, 5.0], [5.0, 10.0]], diag_only=False)
    full.partial_fit(X, Y)
    D = full.receptive_fields()["D"]
    M = full.receptive_fields()["M"]
    np.testing.assert_allclose(D, np.transpose(M, (0, 2, 1)) @ M, rtol=1e-12)
    assert np.all(np.tril(M[0], -1) == 0)


# ------------------------------------------------------------ bad input
BAD_SAMPLES = [
    (np.array([np.nan, 0.0]), np.array([0.0]), ValueError, "x"),
    (np.array([0.0, np.inf]), np.array([0.0]), ValueError, "x"),
    (np.array([0.0, 0.0]), np.array([np.nan]), ValueError, "y"),
    (np.array([0.0, 0.0, 0.0]), np.array([0.0]), ValueError, "x"),
    (np.array([[0.0, 0.0]]), np.array([0.0]), ValueError, "x"),
    (np.array([0.0, 0.0]), np.array([0.0, 1.0]), ValueError, "y"),
    ("ab", np.array([0.0]), TypeError, "x"),
    (np.array([0.0, 0.0]), {"y": 1}, TypeError, "y"),
    ([0.0, float("nan")], [0.0], ValueError, "x"),
]


@pytest.mark.parametrize("x, y, exc, name", BAD_SAMPLES)
def test_bad_update_leaves_state_unchanged(trained, x, y, exc, name):
    m = fresh(trained)
    before = snapshot(m)
    with pytest.raises(exc, match=rf"^{name} "):
        m.update(x, y)
    assert_unchanged(before, m)


def test_bad_first_update_leaves_model_empty():
    m = ilqg_ld.LWPR(2, 1)
    with pytest.raises(ValueError, match="x contains non-finite"):
        m.update(np.array([np.nan, 0.0]), np.array([0.0]))
    assert m.num_rfs.tolist() == [0]


@pytest.mark.parametrize("X, Y, exc, name", [
    (np.full((4, 2), np.nan), np.zeros((4, 1)), ValueError, "X"),
    (np.zeros((4, 3)), np.zeros((4, 1)), ValueError, "X has 3 features"),
    (np.zeros(4), np.zeros((4, 1)), ValueError, "X"),
    (np.zeros((4, 2)), np.zeros((5, 1)), ValueError, "same number of rows"),
    (np.zeros((4, 2)), np.array([[0.0], [np.inf], [0.0], [0.0]]), ValueError, "Y"),
    (np.zeros((4, 2)), np.zeros((4, 2)), ValueError, "Y"),
    (np.zeros((4, 2)), [["a"], ["b"], ["c"], ["d"]], TypeError, "Y"),
])
def test_bad_batches_leave_state_unchanged(trained, X, Y, exc, name):
    m = fresh(trained)
    before = snapshot(m)
    with pytest.raises(exc, match=name):
        m.partial_fit(X, Y)
    assert_unchanged(before, m)
    with pytest.raises(exc, match=name):
        m.fit(X, Y)
    assert_unchanged(before, m)


def test_bad_fit_options(trained, data):
    m = fresh(trained)
    before = snapshot(m)
    for kwargs, exc, name in [({"n_epochs": 0}, ValueError, "n_epochs"),
                              ({"shuffle": "yes"}, TypeError, "shuffle"),
                              ({"seed": -1}, ValueError, "seed"),
                              ({"seed": 1.5}, TypeError, "seed")]:
        with pytest.raises(exc, match=name):
            m.fit(data[0], data[1], **kwargs)
        assert_unchanged(before, m)


def test_renamed_names_keep_deprecated_aliases(trained, data):
    """random_state, rf_centres, n_pruned and n_refused_adds still work, with a warning."""
    m = fresh(trained)
    with pytest.warns(DeprecationWarning, match="seed"):
        m.fit(data[0], data[1], n_epochs=2, random_state=3)
    ref = fresh(trained).fit(data[0], data[1], n_epochs=2, seed=3)
    np.testing.assert_array_equal(m.predict(data[2]), ref.predict(data[2]))
    with pytest.warns(DeprecationWarning), pytest.raises(TypeError, match="seed only"):
        m.fit(data[0], data[1], seed=1, random_state=3)
    for old, new in (("n_pruned", "n_pruned_"), ("n_refused_adds", "n_refused_adds_")):
        with pytest.warns(DeprecationWarning, match=new):
            np.testing.assert_array_equal(getattr(m, old), getattr(m, new))
    with pytest.warns(DeprecationWarning, match="rf_centers"):
        np.testing.assert_array_equal(m.rf_centres(0), m.rf_centers(0))


@pytest.mark.parametrize("method", ["predict", "predict_conf", "predict_jacobian"])
def test_bad_queries(trained, method):
    m = fresh(trained)
    before = snapshot(m)
    f = getattr(m, method)
    with pytest.raises(ValueError, match="X contains"):
        f(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="X has 3 features"):
        f(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="X must have shape"):
        f(np.zeros((2, 2, 2)))
    with pytest.raises(TypeError, match="X must be a numeric array"):
        f("hello")
    for bad in (-1.0, 1.0, 5.0):
        with pytest.raises(ValueError, match="cutoff"):
            f(np.zeros(2), cutoff=bad)
    f(np.zeros(2), cutoff=0.999)
    with pytest.raises(TypeError, match="cutoff"):
        f(np.zeros(2), cutoff="0")
    assert_unchanged(before, m)


def test_accepts_lists_scalars_and_1d_targets():
    m = ilqg_ld.LWPR(2, 1)
    assert m.update([0.1, 0.2], 0.5).shape == (1,)
    m.partial_fit(np.zeros((3, 2)), np.zeros(3))
    assert m.predict([0.0, 0.0]).shape == (1,)
    assert m.predict([[0.0, 0.0]]).shape == (1, 1)
    assert m.predict(np.zeros((0, 2))).shape == (0, 1)


def test_readonly_and_strided_inputs(trained, data):
    # such arrays are copied into the kernels' array type (no new compilation)
    X = np.asfortranarray(data[2][:50])
    ro = data[2][:50].copy()
    ro.flags.writeable = False
    expect = trained.predict(data[2][:50])
    np.testing.assert_array_equal(trained.predict(X), expect)
    np.testing.assert_array_equal(trained.predict(ro), expect)
    np.testing.assert_array_equal(trained.predict_jacobian(ro)[1],
                                  trained.predict_jacobian(data[2][:50])[1])
    a, b = fresh(trained), fresh(trained)
    big = np.zeros((2, 4))
    big[:, ::2] = [[0.1, 0.2], [0.3, 0.4]]
    xs = big[0, ::2]  # strided view
    y_ro = np.array([0.5])
    y_ro.flags.writeable = False
    a.update(xs, y_ro)
    b.update(np.array([0.1, 0.2]), np.array([0.5]))
    np.testing.assert_array_equal(a.predict(data[2]), b.predict(data[2]))


def test_partial_fit_of_every_array_type_learns_the_same(trained, data):
    # the kernels' own array type takes the fast path, the others the general conversion;
    # both learn the same rows to the bit, and the journal records them alike
    X, Y = np.ascontiguousarray(data[0][:40]), np.ascontiguousarray(data[1][:40])
    ro = X.copy()
    ro.flags.writeable = False
    wide = np.zeros((40, 3))
    wide[:, 1] = Y[:, 0]
    variants = [(X, Y), (X, Y[:, 0]), (np.asfortranarray(X), Y), (ro, Y), (X, wide[:, 1:2]),
                (X.astype(">f8"), Y), (X.tolist(), Y[:, 0].tolist())]
    ref = fresh(trained).partial_fit(X, Y)
    want = snapshot(ref)
    jr = ref.__dict__["_journal"]
    for Xv, Yv in variants:
        m = fresh(trained).partial_fit(Xv, Yv)
        assert_unchanged(want, m)
        mj = m.__dict__["_journal"]
        assert mj["n"] == jr["n"] == 40
        np.testing.assert_array_equal(mj["J"][:40], np.hstack([X, Y]))


def test_fast_path_kernels_against_numpy():
    from ilqg_ld.learners import _lwpr_kernels as K

    rng = np.random.default_rng(5)
    X, Y = rng.normal(size=(7, 3)), rng.normal(size=(7, 2))
    assert K.all_finite(X, Y)
    for bad in (np.nan, np.inf, -np.inf):
        for A in (X, Y):
            B = A.copy()
            B[4, 1] = bad
            args = (B, Y) if A is X else (X, B)
            assert not K.all_finite(*args)
    J = np.full((10, 5), -1.0)
    assert K.journal_append(J, 2, X, Y)
    np.testing.assert_array_equal(J[2:9], np.hstack([X, Y]))
    assert (J[:2] == -1.0).all() and (J[9:] == -1.0).all()
    before = J.copy()
    assert not K.journal_append(J, 4, X, Y)  # 4 + 7 > 10 rows: nothing written
    np.testing.assert_array_equal(J, before)


def test_untrained_model():
    m = ilqg_ld.LWPR(2, 3)
    assert m.num_rfs.tolist() == [0, 0, 0]
    with pytest.raises(AttributeError, match="has not learned"):
        m.receptive_fields()
    y, c = m.predict_conf(np.zeros(2))
    assert y.tolist() == [0.0, 0.0, 0.0] and c.tolist() == [1e20] * 3
    assert m.receptive_fields(2)["centre"].shape == (0, 2)


# ----------------------------------------------------------- robustness
def test_outlier_default_is_faithful_and_robust_mode_guards(trained, data):
    # official LWPR C library v1.2.6 (it validates no input): y = 100 at (0, 0) into the
    # trained reference model makes nearby RFs collapse (7 grid points at conf 1e20,
    # nMSE 0.032 -> 0.083)
    _, _, Xt, Yt = data
    base = nmse(trained, Xt, Yt)
    hit = fresh(trained)
    hit.update(np.array([0.0, 0.0]), np.array([100.0]))
    _, conf = hit.predict_conf(Xt, cutoff=0.001)
    assert nmse(hit, Xt, Yt) == pytest.approx(0.083, abs=1e-3)
    assert int(np.sum(conf >= 1e20)) == 7
    # opt-in guard switched on for the same trained model, several outlier sites
    for x in ([0.0, 0.0], [0.5, 0.5], data[0][0], data[0][1], data[0][2]):
        guarded = fresh(trained).set_params(robust_clip=3.0)
        guarded.update(np.asarray(x), np.array([100.0]))
        assert nmse(guarded, Xt, Yt) <= 1.10 * base, x


def test_robust_mode_trained_from_scratch(data):
    X, Y, Xt, Yt = data
    m = ilqg_ld.LWPR(2, 1, robust_clip=3.0, **REF).fit(X, Y, n_epochs=20)
    clean = nmse(m, Xt, Yt)
    # the guard costs little accuracy (official LWPR C library v1.2.6, reference mode: 0.0322)
    assert clean < 0.036
    for x in ([0.0, 0.0], [0.5, 0.5], [-0.3, 0.7]):
        hit = fresh(m)
        hit.update(np.asarray(x), np.array([100.0]))
        assert nmse(hit, Xt, Yt) <= 1.10 * clean


def test_rf_cap_policy(data):
    X, Y, Xt, Yt = data
    m = ilqg_ld.LWPR(2, 1, max_rfs=12, **REF).fit(X, Y, n_epochs=3)
    assert m.num_rfs.tolist() == [12]
    assert m.n_refused_adds_[0] > 0
    assert np.all(np.isfinite(m.predict(Xt)))
    uncapped = ilqg_ld.LWPR(2, 1, **REF).fit(X, Y, n_epochs=3)
    assert uncapped.num_rfs[0] > 12 and uncapped.n_refused_adds_[0] == 0


def test_capacity_growth_many_rfs():
    rng = np.random.default_rng(2)
    X = rng.uniform(-1, 1, (3000, 3))
    Y = np.stack([np.sin(3 * X[:, 0]), np.cos(3 * X[:, 1]) * X[:, 2]], 1)
    m = ilqg_ld.LWPR(3, 2, init_D=40.0, w_gen=0.3).partial_fit(X, Y)
    assert m.num_rfs.min() > 64  # several capacity doublings
    one = ilqg_ld.LWPR(3, 2, init_D=40.0, w_gen=0.3)
    for x, y in zip(X, Y):
        one.update(x, y)
    np.testing.assert_array_equal(m.predict(X[:200]), one.predict(X[:200]))


# ----------------------------------------------------------- persistence
def test_pickle_and_deepcopy_round_trip(trained, data):
    for m2 in (pickle.loads(pickle.dumps(trained)), copy.deepcopy(trained)):
        np.testing.assert_array_equal(m2.predict(data[2]), trained.predict(data[2]))
        assert m2.get_params() == trained.get_params()
    a, b = fresh(trained), pickle.loads(pickle.dumps(trained))
    a.partial_fit(data[0][:300], data[1][:300])
    b.partial_fit(data[0][:300], data[1][:300])
    np.testing.assert_array_equal(a.predict(data[2]), b.predict(data[2]))


def test_save_load_identical_predictions_and_training(trained, data, tmp_path):
    path = tmp_path / "model.npz"
    trained.save(path)
    loaded = ilqg_ld.LWPR.load(path)
    assert loaded.get_params() == trained.get_params()
    for cutoff in (0.0, 0.001):
        np.testing.assert_array_equal(loaded.predict_conf(data[2], cutoff)[1],
                                      trained.predict_conf(data[2], cutoff)[1])
    np.testing.assert_array_equal(loaded.predict_jacobian(data[2])[1],
                                  trained.predict_jacobian(data[2])[1])
    a = fresh(trained)
    order = np.random.default_rng(99).permutation(500)
    ya = a.partial_fit(data[0][order], data[1][order]).predict(data[2])
    yb = loaded.partial_fit(data[0][order], data[1][order]).predict(data[2])
    np.testing.assert_array_equal(ya, yb)
    assert a.num_rfs.tolist() == loaded.num_rfs.tolist()
    assert not list(tmp_path.glob(".lwpr-*"))  # no temporary left behind


def test_save_load_array_params_and_untrained(tmp_path):
    m = ilqg_ld.LWPR(2, 2, init_D=np.array([[4.0, 1.0], [1.0, 3.0]]), diag_only=False,
                     norm_in=[1.0, 2.0], kernel="bisquare", robust_clip=4.0, max_rfs=30)
    m.save(tmp_path / "empty.npz")
    e = ilqg_ld.LWPR.load(tmp_path / "empty.npz")
    np.testing.assert_array_equal(e.init_D, m.init_D)
    assert e.max_rfs == 30 and e.kernel == "bisquare" and e.num_rfs.tolist() == [0, 0]
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (400, 2))
    m.partial_fit(X, np.stack([X[:, 0] * X[:, 1], X[:, 0]], 1))
    m.save(tmp_path / "m.npz")
    m2 = ilqg_ld.LWPR.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(m2.predict(X), m.predict(X))


def test_load_rejects_corrupt_and_foreign_files(trained, tmp_path):
    good = tmp_path / "good.npz"
    trained.save(good)
    raw = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    (tmp_path / "text.npz").write_text("hello")
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    np.save(tmp_path / "plain.npy", np.zeros(3))
    for name in ("trunc.npz", "text.npz", "foreign.npz", "plain.npy"):
        with pytest.raises(ValueError, match="LWPR model file"):
            ilqg_ld.LWPR.load(tmp_path / name)
    with pytest.raises((ValueError, FileNotFoundError)):
        ilqg_ld.LWPR.load(tmp_path / "missing.npz")
    # wrong version / wrong format name / inconsistent arrays
    with np.load(good) as z:
        members = {k: z[k] for k in z.files}
    import json

    header = json.loads(str(members["header"][()]))
    for mutate, msg in [(lambda h, a: h.update(version=99), "version 99"),
                        (lambda h, a: h.update(format="other"), "not an LWPR model file"),
                        (lambda h, a: a.update(cnt=a["cnt"] * 0 + 10 ** 6), "corrupt"),
                        (lambda h, a: a.update(F=a["F"][..., :1]), "corrupt"),
                        (lambda h, a: a.pop("V"), "incomplete")]:
        h, a = copy.deepcopy(header), dict(members)
        mutate(h, a)
        a["header"] = np.array(json.dumps(h))
        bad = tmp_path / "bad.npz"
        np.savez(bad, **a)
        with pytest.raises(ValueError, match=msg):
            ilqg_ld.LWPR.load(bad)
    assert zipfile.is_zipfile(good)


def test_save_is_atomic_on_failure(trained, tmp_path, monkeypatch):
    path = tmp_path / "m.npz"
    trained.save(path)
    before = path.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    def interrupted(fh, *a, **k):
        fh.write(b"partial")
        raise KeyboardInterrupt

    for fail, exc in ((boom, OSError), (interrupted, KeyboardInterrupt)):
        monkeypatch.setattr(np, "savez", fail)
        with pytest.raises(exc):
            trained.save(path)
        assert path.read_bytes() == before
        assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]
    monkeypatch.undo()
    np.testing.assert_array_equal(ilqg_ld.LWPR.load(path).predict(np.zeros((3, 2))),
                                  trained.predict(np.zeros((3, 2))))


def test_introspection(trained):
    rf = trained.receptive_fields()
    k = trained.num_rfs[0]
    assert rf["centre"].shape == (k, 2) and rf["D"].shape == (k, 2, 2)
    np.testing.assert_array_equal(rf["centre"], trained.rf_centers())
    assert rf["trustworthy"].dtype == bool and rf["trustworthy"].all()
    assert np.all(rf["n_data"] > 0)
    # slope = local linear model: y_rf(x) = beta0 + slope . (x - mean_x)
    assert np.all(np.isfinite(rf["slope"]))
    with pytest.raises(ValueError, match="output"):
        trained.receptive_fields(1)
    assert trained.n_features_in_ == 2
    np.testing.assert_allclose(trained.input_mean_, 0.0, atol=0.05)


# ------------------------------------------------------ non-finite guard
def _finite_state(model):
    st = model.__dict__["_state"]
    return all(np.all(np.isfinite(st[k])) for k in ("F", "V", "S", "Q", "mstat"))


OVERFLOWS = [("y=1e300", None, 1e300), ("x=1e300", [1e300, 0.0], 0.0),
             ("y=1e155", None, 1e155), ("x=1e160", [1e160, 1e160], 0.0)]


@pytest.mark.parametrize("label, x, y", OVERFLOWS, ids=[o[0] for o in OVERFLOWS])
@pytest.mark.parametrize("api", ["update", "partial_fit", "partial_fit_one_row"])
def test_overflowing_sample_is_refused_and_model_bitwise_unchanged(trained, data, tmp_path,
                                                                   label, x, y, api):
    m = fresh(trained)
    for i in range(300):  # a non-empty journal: the rollback replays it
        m.update(data[0][i], data[1][i])
    twin = fresh(m)
    x = np.array(data[0][0] if x is None else x, dtype=float)
    before, y0 = snapshot(m), m.predict(data[2])
    with pytest.raises(ValueError, match=r"non-finite \(overflow\): refused, the model is "
                                         r"unchanged"):
        if api == "update":
            m.update(x, np.array([y]))
        elif api == "partial_fit_one_row":
            m.partial_fit(x[None, :], np.array([[y]]))
        else:
            m.partial_fit(np.vstack([data[0][:7], x]), np.vstack([data[1][:7], [[y]]]))
    assert_unchanged(before, m)
    assert np.array_equal(m.predict(data[2]), y0)
    assert _finite_state(m)
    m.save(tmp_path / "m.npz")
    assert np.array_equal(ilqg_ld.LWPR.load(tmp_path / "m.npz").predict(data[2]), y0)
    # the model keeps learning exactly as a copy that never saw the refused sample
    for i in range(300, 340):
        assert np.array_equal(m.update(data[0][i], data[1][i]),
                              twin.update(data[0][i], data[1][i]))
    assert _same_store(m, twin)


def _same_store(a, b):
    sa, sb = a.__getstate__()["_state"], b.__getstate__()["_state"]
    return all(sa[k].tobytes() == sb[k].tobytes() for k in ("F", "V", "S", "I", "Q", "cnt",
                                                              "mstat"))


def test_refusal_after_store_growth_and_journal_wrap(data):
    """The rollback restores the capacity the store had, across growths and checkpoints."""
    X, Y = data[0], data[1]
    m = ilqg_ld.LWPR(2, 1, **REF)
    for i in range(450):          # grows the store from 16 to 32 RF slots
        m.update(X[i], Y[i])
    before = snapshot(m)
    assert before["F"].shape[1] >= 32
    with pytest.raises(ValueError, match="refused"):   # replays 450 rows from the empty store
        m.update(X[0], np.array([1e300]))
    assert_unchanged(before, m)
    m.partial_fit(X, Y)           # 500 more rows: past the journal, a new checkpoint
    m.partial_fit(X[:20], Y[:20])
    for i in range(30):
        m.update(X[i], Y[i])
    before = snapshot(m)
    with pytest.raises(ValueError, match="refused"):
        m.update(X[0], np.array([1e300]))
    assert_unchanged(before, m)
    with pytest.raises(ValueError, match="row 3"):
        m.partial_fit(np.vstack([X[:3], X[:1]]), np.vstack([Y[:3], [[1e300]]]))
    assert_unchanged(before, m)


def test_overflow_of_the_normalised_sample_is_refused_before_learning():
    m = ilqg_ld.LWPR(2, 1, norm_in=1e-300)
    m.update(np.array([1e-300, 0.0]), np.array([0.0]))
    before = snapshot(m)
    with pytest.raises(ValueError, match="overflows once divided by norm_in / norm_out"):
        m.update(np.array([1e10, 0.0]), np.array([0.0]))
    assert_unchanged(before, m)
    # a copy's store is trimmed to its RFs: the refused sample first grows it, and the
    # refusal takes the growth back (same capacity, same bytes)
    rng = np.random.default_rng(0)
    m.partial_fit(rng.uniform(-1e-300, 1e-300, (60, 2)), rng.uniform(-1, 1, (60, 1)))
    for bad in ("update", "partial_fit"):
        c = fresh(m)
        before = snapshot(c)
        assert before["F"].shape[1] == c.num_rfs[0]
        with pytest.raises(ValueError, match="overflows"):
            if bad == "update":
                c.update(np.array([1e10, 0.0]), np.array([0.0]))
            else:
                c.partial_fit(np.array([[1e10, 0.0]]), np.array([[0.0]]))
        assert_unchanged(before, c)


def test_refused_fit_leaves_the_previous_model(trained, data):
    m = fresh(trained)
    before, y0 = snapshot(m), m.predict(data[2])
    Y = data[1].copy()
    Y[100] = 1e300
    with pytest.raises(ValueError, match="refused"):
        m.fit(data[0], Y, n_epochs=2)
    assert_unchanged(before, m)
    assert np.array_equal(m.predict(data[2]), y0)


def test_invalid_values_are_refused_by_set_params_on_a_learned_model(trained, data, tmp_path):
    m = fresh(trained)
    before, params = snapshot(m), m.get_params()
    for kwargs, exc in [({"w_gen": 5.0}, ValueError), ({"init_D": -1.0}, ValueError),
                        ({"meta": 1}, TypeError), ({"max_rfs": 0}, ValueError)]:
        name = next(iter(kwargs))
        with pytest.raises(exc, match=name):
            m.set_params(**kwargs)
        assert m.get_params() == params
    assert_unchanged(before, m)
    # attribute assignment bypasses set_params: save refuses, writing nothing
    m.w_gen = 5.0
    with pytest.raises(ValueError, match="w_gen"):
        m.save(tmp_path / "m.npz")
    assert list(tmp_path.iterdir()) == []


def test_no_temporary_file_on_any_failure_path(trained, tmp_path, monkeypatch):
    import ilqg_ld.io as io

    path = tmp_path / "m.npz"
    trained.save(path)
    before = path.read_bytes()

    def fail(*a, **k):
        raise OSError("simulated failure")

    for target, name in ((io.os, "replace"), (io.os, "fsync"), (np, "savez")):
        with monkeypatch.context() as mp:
            mp.setattr(target, name, fail)
            with pytest.raises(OSError, match="simulated"):
                trained.save(path)
        assert path.read_bytes() == before, name
        assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"], name
