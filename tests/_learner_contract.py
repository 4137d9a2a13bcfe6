"""Shared checks for the learners of ``ilqg_ld.learners`` (the locally weighted family).

Two kinds of helpers, used by ``tests/test_lwr.py``, ``tests/test_knn.py``,
``tests/test_rbf.py`` and the other learners' tests:

- the finite-difference Jacobian protocol: central differences with
  h_j = 1e-6 max(1, |x~_j|) in normalised input units (x~ = x / x_scale), relative
  Frobenius error ||J - J_fd|| / max(||J_fd||, 1e-8) < 1e-5, checked only at
  points whose *active set* (neighbours, cells, receptive fields above the
  cut-off) is the same at every x +- h (:func:`check_jacobian_fd`);
- the API contract every learner keeps (:data:`CONTRACT_CHECKS`): ``__init__``
  only stores, ``fit``/``partial_fit`` return self, prediction shapes, ``Y`` of
  ``predict_jacobian`` equal to ``predict``, bad input rejected with the model
  unchanged, pickle, ``get_params``/``set_params``, atomic versioned
  ``save``/``load`` (corrupt and foreign files refused), determinism, the
  :class:`ilqg_ld.Learner` protocol and a JSON-able ``config()``.

Use::

    from _learner_contract import CONTRACT_CHECKS, Case, check_jacobian_fd

    CASE = Case(make=lambda: LWR(2, 1), X=X, Y=Y)

    @pytest.mark.parametrize("check", CONTRACT_CHECKS, ids=lambda c: c.__name__)
    def test_contract(check, tmp_path):
        check(CASE, tmp_path)
"""
from __future__ import annotations

import inspect
import json
import pickle
import zipfile
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pytest

import ilqg_ld

RTOL_FD = 1e-5
H_REL = 1e-6


# --------------------------------------------------------------- FD protocol
def fd_steps(x, x_scale=1.0, h_rel=H_REL):
    """Raw-unit central-difference steps (n_in,) at x: h_j = h_rel max(1, |x~_j|) x_scale_j."""
    x = np.asarray(x, dtype=float)
    scale = np.broadcast_to(np.asarray(x_scale, dtype=float), x.shape)
    return h_rel * np.maximum(1.0, np.abs(x / scale)) * scale


def central_jacobian(predict: Callable, x, x_scale=1.0, h_rel=H_REL):
    """Central-difference Jacobian (n_out, n_in) of ``predict`` (rows -> (rows, n_out)) at x (n_in,).

    All 2 n_in perturbed points go to ``predict`` in one batch.
    """
    x = np.asarray(x, dtype=float)
    h = fd_steps(x, x_scale, h_rel)
    E = np.diag(h)
    Y = np.asarray(predict(np.vstack([x + E, x - E])))
    n = x.size
    return ((Y[:n] - Y[n:]) / (2.0 * h[:, None])).T


def rel_error(J, J_ref):
    """||J - J_ref||_F / max(||J_ref||_F, 1e-8)."""
    return float(np.linalg.norm(np.asarray(J) - J_ref) / max(np.linalg.norm(J_ref), 1e-8))


def same_active_set(active: Callable, x, x_scale=1.0, h_rel=H_REL) -> bool:
    """True if ``active(rows)`` (one hashable-comparable value per row) is equal at x and x +- h_j e_j."""
    x = np.asarray(x, dtype=float)
    E = np.diag(fd_steps(x, x_scale, h_rel))
    rows = np.vstack([x[None, :], x + E, x - E])
    sets = active(rows)
    first = sets[0]
    return all(np.array_equal(np.asarray(s), np.asarray(first)) for s in sets[1:])


def check_jacobian_fd(model, X, *, x_scale=1.0, active: Callable | None = None,
                      rtol=RTOL_FD, min_checked=1, predict: Callable | None = None,
                      jacobian: Callable | None = None):
    """Assert ``model.predict_jacobian`` matches central differences of ``model.predict`` at rows X.

    Parameters
    ----------
    model : learner
    X : array_like, shape (n, n_in)
        Query points, raw units.
    x_scale : float or array_like (n_in,)
        The model's input normalisation (steps are taken in normalised units).
    active : callable, optional
        ``active(rows) -> sequence`` of per-row active sets; points where the set
        differs between x and any x +- h are skipped (the protocol's condition).
    rtol : float
        Largest relative Frobenius error.
    min_checked : int
        At least this many points must pass the active-set condition.
    predict, jacobian : callable, optional
        Override ``model.predict`` / ``model.predict_jacobian`` (e.g. a keyword).

    Returns
    -------
    int
        Number of points checked.
    """
    predict = model.predict if predict is None else predict
    jacobian = model.predict_jacobian if jacobian is None else jacobian
    X = np.atleast_2d(np.asarray(X, dtype=float))
    _, J = jacobian(X)
    checked, worst = 0, 0.0
    for t, x in enumerate(X):
        if active is not None and not same_active_set(active, x, x_scale):
            continue
        err = rel_error(J[t], central_jacobian(predict, x, x_scale))
        worst = max(worst, err)
        assert err < rtol, f"row {t}: Jacobian relative error {err:.3e} >= {rtol:g}"
        checked += 1
    assert checked >= min_checked, (f"only {checked} of {len(X)} points had a constant active "
                                    f"set (need {min_checked})")
    return checked


# -------------------------------------------------------------- API contract
@dataclass
class Case:
    """A learner factory and data for the contract checks.

    ``make()`` returns a fresh unfitted model; ``fit(model, X, Y)`` fits it (default
    ``model.fit(X, Y)``); ``X`` (n, n_in), ``Y`` (n, n_out) raw-unit training data;
    ``structural`` names parameters that ``set_params`` refuses once fitted;
    ``unfitted_predict_raises``: ``predict`` before any learning raises ValueError
    (memory-based learners), else it must return finite values (LWPR-style models
    that predict 0 before learning).
    """

    make: Callable
    X: np.ndarray
    Y: np.ndarray
    fit: Callable = field(default=lambda m, X, Y: m.fit(X, Y))
    structural: tuple = ()
    unfitted_predict_raises: bool = True

    def fitted(self):
        model = self.make()
        out = self.fit(model, self.X, self.Y)
        assert out is model, "fit must return self"
        return model

    @property
    def queries(self):
        rng = np.random.default_rng(7)
        lo, hi = self.X.min(0), self.X.max(0)
        return lo + (hi - lo) * rng.uniform(0.1, 0.9, (6, self.X.shape[1]))


def state_bytes(model) -> bytes:
    """Everything a model holds, as pickle bytes (for "model unchanged" checks)."""
    return pickle.dumps(model, protocol=pickle.HIGHEST_PROTOCOL)


def check_init_only_stores(case: Case, tmp_path=None):
    """``__init__`` stores its arguments as attributes named like them; get_params returns them."""
    model = case.make()
    params = model.get_params()
    sig = [p for p in inspect.signature(type(model).__init__).parameters if p != "self"]
    assert sorted(params) == sorted(sig)
    for key, value in params.items():
        assert getattr(model, key) is value or np.array_equal(getattr(model, key), value), key
    assert not any(k.endswith("_") and not k.startswith("_") for k in vars(model)), \
        "no learned attribute before fitting"


def check_set_params(case: Case, tmp_path=None):
    """set_params returns self, sets values, refuses unknown names (TypeError, unchanged)."""
    model = case.make()
    params = model.get_params()
    assert model.set_params(**params) is model
    assert model.get_params().keys() == params.keys()
    before = state_bytes(model)
    with pytest.raises(TypeError, match="no_such_param"):
        model.set_params(no_such_param=1)
    assert state_bytes(model) == before
    fitted = case.fitted()
    for key in case.structural:
        value = getattr(fitted, key)
        before = state_bytes(fitted)
        with pytest.raises(ValueError, match=key):
            fitted.set_params(**{key: _different(value)})
        assert state_bytes(fitted) == before


def _different(value):
    if isinstance(value, str):
        return value + "_other"
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    return np.asarray(value, dtype=float) * 2.0 + 1.0


def check_shapes_and_protocol(case: Case, tmp_path=None):
    """Batch and single-row shapes; predict_jacobian's Y equals predict; Learner protocol."""
    model = case.fitted()
    assert isinstance(model, ilqg_ld.Learner)
    Q = case.queries
    n_out = case.Y.shape[1]
    Y = model.predict(Q)
    assert Y.shape == (len(Q), n_out) and np.all(np.isfinite(Y))
    Y1 = model.predict(Q[0])
    assert Y1.shape == (n_out,)
    np.testing.assert_allclose(Y1, Y[0], rtol=1e-12, atol=1e-12)
    Yj, J = model.predict_jacobian(Q)
    assert J.shape == (len(Q), n_out, Q.shape[1]) and J.flags.c_contiguous
    np.testing.assert_allclose(Yj, Y, rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(J))
    assert len(model.num_rfs) == n_out
    if hasattr(model, "predict_conf"):
        Yc, conf = model.predict_conf(Q)
        np.testing.assert_allclose(Yc, Y, rtol=1e-12, atol=1e-12)
        assert conf.shape == Y.shape and np.all(conf >= 0) and not np.any(np.isnan(conf))


def check_partial_fit_and_update(case: Case, tmp_path=None):
    """partial_fit returns self and learns; update(x, y) takes one sample."""
    model = case.fitted()
    Q = case.queries
    assert model.partial_fit(case.X[:5], case.Y[:5] + 1.0) is model
    out = model.update(case.X[0], case.Y[0])
    assert np.shape(out) in ((case.Y.shape[1],), ())
    assert np.all(np.isfinite(model.predict(Q)))


def check_bad_input(case: Case, tmp_path=None):
    """Non-finite or mis-shaped data: ValueError naming the argument, model unchanged."""
    model = case.fitted()
    before = state_bytes(model)
    X, Y = case.X[:4].copy(), case.Y[:4].copy()
    Xnan = X.copy()
    Xnan[1, 0] = np.nan
    Yinf = Y.copy()
    Yinf[2, 0] = np.inf
    with pytest.raises(ValueError, match="X"):
        model.partial_fit(Xnan, Y)
    with pytest.raises(ValueError, match="Y"):
        model.partial_fit(X, Yinf)
    with pytest.raises(ValueError):
        model.partial_fit(X[:, :-1], Y)
    with pytest.raises(ValueError):
        model.partial_fit(X, Y[:3])
    with pytest.raises(ValueError, match="X"):
        model.predict(Xnan)
    with pytest.raises(ValueError):
        model.predict(np.zeros((2, X.shape[1] + 1)))
    with pytest.raises(TypeError):
        model.predict("not an array")
    assert state_bytes(model) == before
    fresh = case.make()
    with pytest.raises(ValueError, match="X"):
        case.fit(fresh, np.vstack([Xnan, case.X]), np.vstack([Y, case.Y]))
    if case.unfitted_predict_raises:
        with pytest.raises(ValueError):
            fresh.predict(case.X[:2])  # not fitted: a clear error, not a crash or NaN
    else:
        assert np.all(np.isfinite(fresh.predict(case.X[:2])))


def check_pickle(case: Case, tmp_path=None):
    """A pickled copy predicts identically and keeps learning identically."""
    model = case.fitted()
    copy = pickle.loads(pickle.dumps(model))
    Q = case.queries
    np.testing.assert_array_equal(copy.predict(Q), model.predict(Q))
    np.testing.assert_array_equal(copy.predict_jacobian(Q)[1], model.predict_jacobian(Q)[1])
    model.partial_fit(case.X[:7], case.Y[:7])
    copy.partial_fit(case.X[:7], case.Y[:7])
    np.testing.assert_array_equal(copy.predict(Q), model.predict(Q))


def check_save_load(case: Case, tmp_path):
    """save/load round trip; corrupt, foreign and truncated files fail with ValueError."""
    model = case.fitted()
    cls = type(model)
    path = tmp_path / "model.npz"
    model.save(path)
    loaded = cls.load(path)
    Q = case.queries
    np.testing.assert_array_equal(loaded.predict(Q), model.predict(Q))
    np.testing.assert_array_equal(loaded.predict_jacobian(Q)[1], model.predict_jacobian(Q)[1])
    assert loaded.get_params().keys() == model.get_params().keys()
    assert [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"this is not a model file")
    with pytest.raises(ValueError, match="corrupt.npz"):
        cls.load(corrupt)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError):
        cls.load(truncated)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, header=np.array(json.dumps({"format": "someone.else", "version": 1})))
    with pytest.raises(ValueError, match="not an? "):
        cls.load(foreign)
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    assert "header.npy" in names
    with pytest.raises(FileNotFoundError):
        cls.load(tmp_path / "missing.npz")


def check_determinism(case: Case, tmp_path=None):
    """Same data and settings, same model (bit for bit)."""
    a, b = case.fitted(), case.fitted()
    Q = case.queries
    np.testing.assert_array_equal(a.predict(Q), b.predict(Q))
    np.testing.assert_array_equal(a.predict_jacobian(Q)[1], b.predict_jacobian(Q)[1])


def check_config(case: Case, tmp_path=None):
    """config() is JSON-able and names a kind."""
    cfg = case.fitted().config()
    assert isinstance(cfg["kind"], str)
    json.dumps(cfg, allow_nan=False)


CONTRACT_CHECKS = (check_init_only_stores, check_set_params, check_shapes_and_protocol,
                   check_partial_fit_and_update, check_bad_input, check_pickle, check_save_load,
                   check_determinism, check_config)
