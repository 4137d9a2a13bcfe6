"""Property-based tests of LWPR's guarantees (hypothesis, fixed example budget).

* Any sequence of finite updates keeps the whole learned state finite: every call
  either learns its samples or is refused with ``ValueError``.
* A refused call (``update``, ``partial_fit``) leaves the state and the
  predictions bitwise equal to those before it, and the model then learns on
  exactly as a copy that never saw the refused call.
"""
from __future__ import annotations

import pickle

import numpy as np
from hypothesis import HealthCheck, given, settings  # the test extra (pyproject.toml)
from hypothesis import strategies as st

import ilqg_ld

_ARRAYS = ("F", "V", "S", "I", "Q", "cnt", "mstat")
# fixed budget, reproducible examples (derandomize), no per-example deadline (numba)
BUDGET = settings(max_examples=25, deadline=None, derandomize=True,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# sample magnitudes from tiny to near overflow, both signs, and exact zeros
_MAGNITUDE = st.sampled_from([0.0, 1e-300, 1e-8, 0.1, 0.5, 1.0, 3.0, 1e3, 1e50, 1e150,
                              1e155, 1e200, 1e300, 1.7e308])
_VALUE = st.one_of(st.floats(-2.0, 2.0, allow_nan=False),
                   st.builds(lambda m, s: s * m, _MAGNITUDE, st.sampled_from([-1.0, 1.0])))


@st.composite
def models(draw):
    n_in = draw(st.integers(1, 3))
    n_out = draw(st.integers(1, 2))
    params = dict(
        init_D=draw(st.sampled_from([0.5, 5.0, 25.0, 200.0])),
        init_alpha=draw(st.sampled_from([1.0, 50.0, 250.0])),
        diag_only=draw(st.booleans()), meta=draw(st.booleans()),
        update_D=draw(st.booleans()), kernel=draw(st.sampled_from(["gaussian", "bisquare"])),
        w_gen=draw(st.sampled_from([0.1, 0.2, 0.5])),
        norm_in=draw(st.sampled_from([1.0, 1e-3, 1e3])),
        norm_out=draw(st.sampled_from([1.0, 1e-3, 1e3])),
        final_lambda=draw(st.sampled_from([0.99999, 1.0])),
        robust_clip=draw(st.sampled_from([None, 3.0])),
        max_rfs=draw(st.sampled_from([None, 5])))
    return ilqg_ld.LWPR(n_in, n_out, **params)


@st.composite
def calls(draw, n_in, n_out):
    """A list of calls: ("update", x, y) or ("partial_fit", X, Y)."""
    out = []
    for _ in range(draw(st.integers(1, 12))):
        rows = draw(st.integers(1, 6))
        X = np.array(draw(st.lists(st.lists(_VALUE, min_size=n_in, max_size=n_in),
                                   min_size=rows, max_size=rows)), dtype=float)
        Y = np.array(draw(st.lists(st.lists(_VALUE, min_size=n_out, max_size=n_out),
                                   min_size=rows, max_size=rows)), dtype=float)
        if rows == 1 and draw(st.booleans()):
            out.append(("update", X[0], Y[0]))
        else:
            out.append(("partial_fit", X, Y))
    return out


def _warm(model, seed):
    """A few hundred ordinary samples first, so that RFs are trustworthy and the
    error statistics, the metric and meta updates are active."""
    rng = np.random.default_rng(seed)
    n_in, n_out = model.n_in, model.n_out
    X = rng.uniform(-1, 1, (300, n_in)) * model.norm_in
    Y = np.sin(3 * X / model.norm_in).sum(1, keepdims=True).repeat(n_out, 1) * model.norm_out
    return model.partial_fit(X, Y)


def _state(model):
    st_ = model.__dict__["_state"]
    return {k: st_[k].copy() for k in _ARRAYS}


def _assert_finite(model):
    st_ = model.__dict__["_state"]
    for k in ("F", "V", "S", "Q", "mstat"):
        assert np.all(np.isfinite(st_[k])), k


def _apply(model, call):
    kind, X, Y = call
    if kind == "update":
        model.update(X, Y)
    else:
        model.partial_fit(X, Y)


@BUDGET
@given(data=st.data())
def test_finite_updates_keep_the_state_finite_and_refusals_change_nothing(data):
    model = data.draw(models())
    _warm(model, data.draw(st.integers(0, 3)))
    queries = np.linspace(-1.0, 1.0, 7)[:, None].repeat(model.n_in, 1) * model.norm_in
    for i, call in enumerate(data.draw(calls(model.n_in, model.n_out))):
        if i % 2:
            # a copy: its store is trimmed to its RFs (the call may first grow it) and
            # its journal is empty (a rollback replays nothing)
            model = pickle.loads(pickle.dumps(model))
        before, y_before = _state(model), model.predict(queries)
        twin = pickle.loads(pickle.dumps(model))
        try:
            _apply(model, call)
        except ValueError as exc:
            assert "refused, the model is unchanged" in str(exc)
            after = _state(model)
            for k in _ARRAYS:
                assert after[k].shape == before[k].shape and \
                    after[k].tobytes() == before[k].tobytes(), k
            assert model.predict(queries).tobytes() == y_before.tobytes()
            # the refused call left no trace: both learn the next sample identically
            x = np.zeros(model.n_in)
            y = np.zeros(model.n_out)
            assert model.update(x, y).tobytes() == twin.update(x, y).tobytes()
            assert model.predict(queries).tobytes() == twin.predict(queries).tobytes()
        _assert_finite(model)
        assert np.all(np.isfinite(model.predict(queries)))


@BUDGET
@given(data=st.data())
def test_a_refused_call_leaves_predictions_bitwise_equal(data):
    """Append a sample that always overflows to an arbitrary finite call."""
    model = data.draw(models())
    _warm(model, 0)
    for call in data.draw(calls(model.n_in, model.n_out))[:3]:
        try:
            _apply(model, call)
        except ValueError:
            pass
    kind, X, Y = data.draw(calls(model.n_in, model.n_out))[0]
    X, Y = np.atleast_2d(X), np.atleast_2d(Y).copy()
    Y[-1, 0] = 1e300 * model.norm_out    # (y / norm_out)^2 overflows in every RF it reaches
    queries = np.random.default_rng(1).uniform(-1, 1, (9, model.n_in)) * model.norm_in
    before, y_before = _state(model), model.predict_conf(queries)
    refused = False
    try:
        model.partial_fit(X, Y)
    except ValueError:
        refused = True
    _assert_finite(model)
    if refused:
        after = _state(model)
        assert all(after[k].tobytes() == before[k].tobytes() for k in _ARRAYS)
        y_after = model.predict_conf(queries)
        assert all(a.tobytes() == b.tobytes() for a, b in zip(y_after, y_before))
