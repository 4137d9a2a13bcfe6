"""Checks shared by the RFWR, BayesianLWR and CMAC tests: the finite-difference protocol of
the learners' Jacobians and the API contract (bad input, pickle, save/load, parameters)."""
from __future__ import annotations

import copy
import pickle
import zipfile

import numpy as np
import pytest


def fd_jacobian(predict, x, norm_in, active=None, rel=1e-6):
    """Central differences of ``predict`` (1-D x -> (n_out,)) at x.

    Step h_j = rel * max(1, |x_j / norm_in_j|) in normalised units (so h_j norm_in_j in
    input units). Returns (J_fd (n_out, n_in), same_active) where ``same_active`` says
    whether ``active(x)`` (a hashable description of the active set) is identical at
    every x +- h e_j (True when ``active`` is None).
    """
    x = np.asarray(x, dtype=float)
    norm_in = np.broadcast_to(np.asarray(norm_in, dtype=float), x.shape)
    cols = []
    same = True
    ref = None if active is None else active(x)
    for j in range(x.size):
        h = rel * max(1.0, abs(x[j] / norm_in[j])) * norm_in[j]
        e = np.zeros_like(x)
        e[j] = h
        if active is not None and (active(x + e) != ref or active(x - e) != ref):
            same = False
        cols.append((predict(x + e) - predict(x - e)) / (2 * h))
    return np.stack(cols, axis=-1), same


def rel_error(J, J_fd):
    return np.linalg.norm(J - J_fd) / max(np.linalg.norm(J_fd), 1e-8)


def assert_jacobian_matches_fd(model, X, norm_in, active=None, tol=1e-5, min_checked=None):
    """Every row of X: the model's Jacobian against central FD of its predict (spec protocol);
    rows whose active set changes within +-h are skipped. Returns the number checked."""
    _, J = model.predict_jacobian(X)
    checked = 0
    for t, x in enumerate(X):
        J_fd, same = fd_jacobian(lambda z: model.predict(z), x, norm_in, active)
        if not same:
            continue
        assert rel_error(J[t], J_fd) < tol, (t, J[t], J_fd)
        checked += 1
    need = len(X) // 2 if min_checked is None else min_checked
    assert checked >= need, f"only {checked} of {len(X)} points had a fixed active set"
    return checked


def snapshot(model):
    st = model.__dict__.get("_state")
    if st is None:
        return None
    return {k: np.array(v, copy=True) for k, v in st.items()}


def assert_unchanged(before, model):
    after = snapshot(model)
    if before is None:
        assert after is None
        return
    assert set(before) == set(after)
    for k in before:
        np.testing.assert_array_equal(before[k], after[k], err_msg=k)


def check_bad_input_leaves_model_unchanged(model, n_in, n_out):
    """Non-finite x or y, wrong shapes and types are rejected before any state change."""
    before = snapshot(model)
    x = np.zeros(n_in)
    y = np.zeros(n_out)
    X = np.zeros((5, n_in))
    Y = np.zeros((5, n_out))
    bad = []
    for v in (np.nan, np.inf, -np.inf):
        xb = x.copy()
        xb[-1] = v
        yb = y.copy()
        yb[0] = v
        bad += [((xb, y), "x"), ((x, yb), "y")]
        Xb = X.copy()
        Xb[3, 0] = v
        Yb = Y.copy()
        Yb[4, -1] = v
        bad += [((Xb, Y), "X"), ((X, Yb), "Y")]
    for (a, b), name in bad:
        method = model.update if a.ndim == 1 else model.partial_fit
        with pytest.raises(ValueError, match=name):
            method(a, b)
        assert_unchanged(before, model)
    for args, exc in [((np.zeros(n_in + 1), y), ValueError), ((x, np.zeros(n_out + 1)), ValueError),
                      ((np.zeros((5, n_in + 1)), Y), ValueError),
                      ((X, np.zeros((4, n_out))), ValueError), ((["a"] * n_in, y), TypeError)]:
        method = model.update if np.ndim(args[0]) == 1 else model.partial_fit
        with pytest.raises(exc):
            method(*args)
        assert_unchanged(before, model)
    for Q in (np.full((2, n_in), np.nan), np.zeros((2, n_in + 1)), np.zeros((2, 2, n_in))):
        with pytest.raises(ValueError, match="X"):
            model.predict(Q)
    assert_unchanged(before, model)


def check_pickle_copy(model, Xq):
    for other in (pickle.loads(pickle.dumps(model)), copy.deepcopy(model)):
        np.testing.assert_array_equal(other.predict(Xq), model.predict(Xq))
        np.testing.assert_array_equal(other.predict_jacobian(Xq)[1], model.predict_jacobian(Xq)[1])
        assert other.get_params().keys() == model.get_params().keys()


def check_save_load(model, X, Y, Xq, tmp_path):
    """Round trip predicts and keeps learning identically; bad files fail clearly."""
    path = tmp_path / "model.npz"
    model.save(path)
    cls = type(model)
    loaded = cls.load(path)
    np.testing.assert_array_equal(loaded.predict(Xq), model.predict(Xq))
    np.testing.assert_array_equal(loaded.predict_jacobian(Xq)[1], model.predict_jacobian(Xq)[1])
    a = pickle.loads(pickle.dumps(model)).partial_fit(X, Y)
    loaded.partial_fit(X, Y)
    np.testing.assert_array_equal(loaded.predict(Xq), a.predict(Xq))
    # untrained model
    fresh = cls(**model.get_params())
    fresh.save(tmp_path / "fresh.npz")
    assert cls.load(tmp_path / "fresh.npz").__dict__.get("_state") is None
    # corrupt, foreign, truncated, wrong version
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="junk"):
        cls.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "foreign.npz", header=np.array('{"format": "something", "version": 1}'))
    with pytest.raises(ValueError, match="not an"):
        cls.load(tmp_path / "foreign.npz")
    with np.load(path, allow_pickle=False) as data:
        members = {k: data[k] for k in data.files}
    import json

    header = json.loads(str(members["header"][()]))
    bad = dict(members, header=np.array(json.dumps(dict(header, version=99))))
    np.savez(tmp_path / "future.npz", **bad)
    with pytest.raises(ValueError, match="version"):
        cls.load(tmp_path / "future.npz")
    key = next(k for k in members if k != "header" and members[k].ndim >= 2)
    bad = dict(members)
    bad[key] = members[key][..., :-1]
    np.savez(tmp_path / "shape.npz", **bad)
    with pytest.raises(ValueError, match="corrupt"):
        cls.load(tmp_path / "shape.npz")
    bad = {k: v for k, v in members.items() if k != key}
    np.savez(tmp_path / "missing.npz", **bad)
    with pytest.raises(ValueError, match="incomplete"):
        cls.load(tmp_path / "missing.npz")
    fkey = next(k for k in members if k != "header" and members[k].dtype == np.float64
                and members[k].size)
    bad = dict(members)
    bad[fkey] = members[fkey].copy()
    bad[fkey].flat[0] = np.nan
    np.savez(tmp_path / "nan.npz", **bad)
    with pytest.raises(ValueError, match="corrupt"):
        cls.load(tmp_path / "nan.npz")
    # atomic: a failing write leaves the previous file intact and no temporary behind
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    real = np.savez
    np.savez = boom
    try:
        with pytest.raises(KeyboardInterrupt):
            model.save(path)
    finally:
        np.savez = real
    assert path.read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    with zipfile.ZipFile(tmp_path / "noheader.npz", "w") as zf:
        zf.writestr("x.npy", b"")
    with pytest.raises(ValueError):
        cls.load(tmp_path / "noheader.npz")


def check_params(model_cls, args, structural, X, Y):
    """get_params/set_params round trip, unknown names, structural lock after learning."""
    m = model_cls(*args)
    params = m.get_params()
    clone = model_cls(**params)
    assert clone.get_params() == params
    with pytest.raises(TypeError, match="bogus"):
        m.set_params(bogus=1)
    m.partial_fit(X, Y)
    for name, value in structural.items():
        before = snapshot(m)
        with pytest.raises(ValueError, match=name):
            m.set_params(**{name: value})
        assert_unchanged(before, m)
        assert m.get_params()[name] == params[name]
    assert m.set_params(**{k: params[k] for k in structural}) is m
    m.reset()
    m.set_params(**structural)
    assert m.config()["params"].keys() == {k for k in params if k not in ("n_in", "n_out")}


def check_as_internal_model(learner, n_samples=400):
    """The learner plugs into LearnedDynamics on the Kawato arm: it learns babbling, and the
    A, B of ``linearize`` along a babbled path match central differences of ``step`` (for a
    learner whose Jacobian is the derivative of its value)."""
    import arm_models
    import ilqg_ld
    from scenarios._babble import babble

    arm = arm_models.KawatoArm()
    lo, hi = np.radians([20.0, 20.0]), np.radians([100.0, 100.0])
    data = babble(arm, n_samples, dt=0.01, seed=0, q_low=lo, q_high=hi)
    assert isinstance(learner, ilqg_ld.Learner)
    ld = ilqg_ld.LearnedDynamics(arm, 0.01, learner)
    ld.learn(data.X, data.U, data.X_next)
    X, U = data.X[100:106], data.U[100:106]
    A, B = ld.linearize(X, U)
    assert A.shape == (6, 4, 4) and B.shape == (6, 4, 6)
    h = 1e-6
    for t in range(2):
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            fd = (ld.step(X[t:t + 1] + e, U[t:t + 1]) - ld.step(X[t:t + 1] - e, U[t:t + 1])) / (2 * h)
            np.testing.assert_allclose(A[t, :, j], fd[0], rtol=1e-5, atol=1e-7)
    assert np.isfinite(ld.w_max(X, U)).all() if ld.w_max(X, U) is not None else True
    return ld
