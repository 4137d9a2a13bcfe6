"""The one base of the learner family (``ilqg_ld.learners._base.LearnerBase``): the shared
behaviour of both state layouts, and files of the earlier formats."""
from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

import ilqg_ld
from ilqg_ld.io import write_npz
from ilqg_ld.learners._base import LearnerBase, jsonable

RNG = np.random.default_rng(8)
X = RNG.uniform(-1, 1, (200, 2))
Y = np.c_[np.sin(2 * X[:, 0]) + X[:, 1], X[:, 0] * X[:, 1]]
Q = RNG.uniform(-0.7, 0.7, (6, 2))

MAKERS = {
    "lwr": lambda: ilqg_ld.LWR(2, 2, bandwidth=np.array([0.5, 0.6])),
    "knn": lambda: ilqg_ld.KNNRegressor(2, 2, n_neighbors=4, weights="distance"),
    "rbf": lambda: ilqg_ld.RBFNetwork(2, 2, n_centers=20),
    "rfwr": lambda: ilqg_ld.RFWR(2, 2, init_D=9.0),
    "blwr": lambda: ilqg_ld.BayesianLWR(2, 2, init_h=10.0),
    "cmac": lambda: ilqg_ld.CMAC(2, 2, n_tilings=4, quantum=0.2),
}


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_every_family_learner_has_the_one_base(kind):
    model = MAKERS[kind]().partial_fit(X, Y)
    assert isinstance(model, LearnerBase)
    assert type(model).save is LearnerBase.save and type(model).load.__func__ is \
        LearnerBase.load.__func__
    assert model.config()["kind"] == kind


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_reset_forgets_and_relearns_identically(kind):
    model = MAKERS[kind]().partial_fit(X, Y)
    before = model.predict(Q)
    assert model.reset() is model and not model._is_fitted()
    model.partial_fit(X, Y)
    np.testing.assert_array_equal(model.predict(Q), before)


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_pickle_leaves_the_caches_out(kind):
    model = MAKERS[kind]().partial_fit(X, Y)
    model.predict_jacobian(Q)  # builds trees, tables, validated parameters
    state = model.__getstate__()
    assert not set(state) & set(model._CACHES)
    copy = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(copy.predict_jacobian(Q)[1], model.predict_jacobian(Q)[1])


def test_assigning_a_hyperparameter_drops_the_caches():
    m = ilqg_ld.LWR(2, 2, bandwidth=0.5).partial_fit(X, Y)
    m.predict_jacobian(Q)
    assert "_tables" in m.__dict__
    m.ridge = 1e-3
    assert not set(m.__dict__) & set(m._CACHES)


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_ndarray_parameters_come_back_as_arrays(kind, tmp_path):
    model = MAKERS[kind]()
    vector = np.array([0.7, 1.3])
    name = {"lwr": "x_scale", "knn": "x_scale", "rbf": "x_scale", "rfwr": "norm_in",
            "blwr": "norm_in", "cmac": "norm_in"}[kind]
    model.set_params(**{name: vector}).partial_fit(X, Y)
    model.save(tmp_path / "m.npz")
    loaded = type(model).load(tmp_path / "m.npz")
    assert isinstance(getattr(loaded, name), np.ndarray)
    np.testing.assert_array_equal(getattr(loaded, name), vector)
    np.testing.assert_array_equal(loaded.predict(Q), model.predict(Q))


def _version1_file(model, path):
    """The file the attribute-layout learners wrote before the family's header (version 1):
    ``fitted`` instead of ``learned``, parameters as plain lists, scalars in the header."""
    header = {"format": model._FORMAT, "version": 1,
              "params": {k: jsonable(v) for k, v in model.get_params().items()},
              "fitted": True,
              "scalars": {k: jsonable(getattr(model, k)) for k in model._SCALARS}}
    write_npz(path, header, {k: np.asarray(getattr(model, k)) for k in model._ARRAYS})


@pytest.mark.parametrize("kind", ["lwr", "knn", "rbf"])
def test_version1_files_are_still_read(kind, tmp_path):
    model = MAKERS[kind]().partial_fit(X, Y)
    _version1_file(model, tmp_path / "v1.npz")
    loaded = type(model).load(tmp_path / "v1.npz")
    np.testing.assert_array_equal(loaded.predict(Q), model.predict(Q))
    np.testing.assert_array_equal(loaded.predict_jacobian(Q)[1], model.predict_jacobian(Q)[1])
    model.save(tmp_path / "v2.npz")
    with np.load(tmp_path / "v2.npz") as data:
        header = json.loads(str(data["header"][()]))
    assert header["version"] == 2 and header["learned"] is True and "fitted" not in header


def test_a_parameter_that_is_not_json_is_refused_before_writing(tmp_path):
    m = ilqg_ld.LWR(2, 2, radius=np.inf).partial_fit(X, Y)
    with pytest.raises(ValueError, match="hyperparameter is not serialisable"):
        m.save(tmp_path / "m.npz")
    assert not list(tmp_path.iterdir())


def test_single_rows_and_batches_share_one_answer_path():
    for make in MAKERS.values():
        m = make().partial_fit(X, Y)
        F, J = m.predict_jacobian(Q)
        f1, j1 = m.predict_jacobian(Q[2])
        np.testing.assert_allclose(f1, F[2], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(j1, J[2], rtol=1e-10, atol=1e-12)
        assert J.flags.c_contiguous
