"""LWPR speed benchmark; prints one JSON document to stdout.

Usage::

    python benchmarks/lwpr_bench.py [--repeats 5] [--quick]

Problems
--------
* ``cross``: the reference cross-function protocol of the official LWPR C library
  v1.2.6 (2 inputs, 1 output; the CROSS target of Vijayakumar, D'Souza & Schaal 2005,
  the data of ``tests/data/lwpr_cross``), trained for 20 epochs.
* ``arm10``: joint accelerations of a planar 2-link arm (rigid-body inverse of
  the inertia matrix, Coriolis and viscous terms; no gravity) from
  (q1, q2, dq1, dq2, tau1, tau2) plus 4 uniform distractor inputs: 10 inputs,
  2 outputs, trained for 3 passes over 20 000 samples.

Figures: per-call ``update`` rate (one Python call per sample, as iLQG-LD
feeds data) and streaming ``partial_fit`` rate [samples/s], in steady state on
the trained model and over the whole protocol from an empty model; ``predict`` rates
for one point per call and for a batch [points/s]; Jacobian cost per point for
single-point calls and inside a 100-point trajectory batch [us]; and the
first-call compile time of the numba kernels in a fresh interpreter with an
empty cache and with a warm cache [s]. ``baseline`` compares the current entry points
with those of an earlier commit (``--baseline``, default the commit before the
non-finite guard and the small-model work; ``none`` skips it) in the same process,
on copies of the same trained models and the same samples, interleaved: time per
``update`` call, per ``partial_fit`` sample and per point of a 100-point
``predict_jacobian`` batch [us], fastest and median of ``6 * repeats`` runs (1000
samples each; the cross data have 500), the ratio old / new (> 1: the current code is
faster) of the fastest runs and the median and quartiles of the ratios of runs adjacent
in time, and whether both give bit-identical states and Jacobians;
``cross_partial_fit_chunks`` does the same for ``partial_fit`` on the cross model fed 1,
10 and 100 rows per call (the per-call cost of a small model: validation, the guard's
journal, dispatch), and ``kernel_update_stream`` times the compiled update alone in
process CPU time (current against baseline kernels on identical states: the guard's
checks inside the update). Each timing is the fastest of
``--repeats`` runs (the machine is shared; the fastest run is the one least
disturbed by other jobs). The speed reference is the official LWPR C library v1.2.6
called once per sample from Python (ctypes); its rates depend on the machine, so
compare only with figures measured on the same machine.
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import ilqg_ld

REF = dict(init_D=25.0, init_alpha=250.0, w_gen=0.2, diag_only=False, meta=True,
           meta_rate=250.0)

# 2-link arm (Li & Todorov 2004 style parameters): masses [kg], lengths [m],
# centre-of-mass distances [m], inertias [kg m^2], viscous friction [N m s/rad]
ARM = dict(m1=1.4, m2=1.1, l1=0.30, lc1=0.11, lc2=0.16, I1=0.025, I2=0.045, b=0.05)
ARM_NORM_IN = np.array([2.0, 2.2, 4.0, 4.0, 4.0, 4.0, 2.0, 2.0, 2.0, 2.0])
# wide along q1 (irrelevant), torques (linear) and distractors; narrow along
# q2, dq1, dq2, where the accelerations are nonlinear (the tuning advice of the LWPR
# library documentation, Klanke, Vijayakumar & Schaal 2008: small init_D along inputs
# the target is nearly linear in, as torques are in an arm's forward dynamics)
ARM_INIT_D = np.array([0.05, 120.0, 60.0, 60.0, 0.05, 0.05, 1e-3, 1e-3, 1e-3, 1e-3])


def cross_data():
    """(X_train, Y_train, X_test, Y_test) of the cross protocol, as the tests use them."""
    d = Path(__file__).resolve().parents[1] / "tests" / "data" / "lwpr_cross"
    return tuple(np.load(d / f) for f in ("X_train.npy", "Y_train.npy", "X_test.npy", "Y_test.npy"))


def arm_data(n, seed):
    """Inputs (n, 10) and joint accelerations (n, 2) [rad/s^2] of a 2-link arm."""
    p = ARM
    rng = np.random.default_rng(seed)
    q = rng.uniform([-0.5, 0.2], [1.5, 2.4], (n, 2))        # [rad]
    dq = rng.uniform(-2.0, 2.0, (n, 2))                       # [rad/s]
    tau = rng.uniform(-2.0, 2.0, (n, 2))                      # [N m]
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    a1 = p["I1"] + p["I2"] + p["m1"] * p["lc1"] ** 2 + p["m2"] * (p["l1"] ** 2 + p["lc2"] ** 2)
    a2 = p["m2"] * p["l1"] * p["lc2"]
    a3 = p["I2"] + p["m2"] * p["lc2"] ** 2
    M11, M12, M22 = a1 + 2 * a2 * c2, a3 + a2 * c2, np.full(n, a3)
    h1 = -a2 * s2 * (2 * dq[:, 0] * dq[:, 1] + dq[:, 1] ** 2)
    h2 = a2 * s2 * dq[:, 0] ** 2
    b1 = tau[:, 0] - h1 - p["b"] * dq[:, 0]
    b2 = tau[:, 1] - h2 - p["b"] * dq[:, 1]
    det = M11 * M22 - M12 ** 2
    ddq = np.stack([(M22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det], 1)
    return np.hstack([q, dq, tau, rng.uniform(-1, 1, (n, 4))]), ddq


def best_time(fn, repeats):
    """Fastest of ``repeats`` runs [s]: the least load-disturbed estimate on a shared machine."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.min(times))


def bench_problem(make, X, Y, Xq, n_passes, repeats, n_chunk=3000):
    """Rates for one problem; returns the trained model and the figures.

    Learning rates are measured twice: over the whole training protocol from
    an empty model (one run each), and in steady state, as the fastest of
    ``2 * repeats`` short runs of ``n_chunk`` further samples, each from a copy
    of the trained model (robust against load bursts on a shared machine).
    """
    orders = [np.random.default_rng(e).permutation(len(X)) for e in range(n_passes)]
    stream = [(X[o], Y[o]) for o in orders]
    rows = [(np.ascontiguousarray(x), np.ascontiguousarray(y))
            for Xs, Ys in stream for x, y in zip(Xs, Ys)]

    def per_call():
        m = make()
        upd = m.update
        for x, y in rows:
            upd(x, y)
        return m

    def streaming():
        m = make()
        for Xs, Ys in stream:
            m.partial_fit(Xs, Ys)
        return m

    n_samples = len(rows)
    t_call_full = best_time(per_call, 1)
    t_stream_full = best_time(streaming, 1)
    model = streaming()

    extra = np.random.default_rng(1234).permutation(len(X))[:n_chunk]
    n_chunk = len(extra)
    Xc, Yc = np.ascontiguousarray(X[extra]), np.ascontiguousarray(Y[extra])
    chunk_rows = list(zip(Xc, Yc))
    t_call, t_stream = [], []
    for _ in range(2 * repeats):
        m = copy.deepcopy(model)
        m.update(Xc[0], Yc[0])  # grows the compact copied store outside the timing
        upd = m.update
        t0 = time.perf_counter()
        for x, y in chunk_rows:
            upd(x, y)
        t_call.append(time.perf_counter() - t0)
        m = copy.deepcopy(model)
        m.update(Xc[0], Yc[0])
        t0 = time.perf_counter()
        m.partial_fit(Xc, Yc)
        t_stream.append(time.perf_counter() - t0)

    q1 = [np.ascontiguousarray(x) for x in Xq[:1000]]
    t_pred1 = best_time(lambda: [model.predict(x) for x in q1], repeats) / len(q1)
    t_predb = best_time(lambda: model.predict(Xq), repeats) / len(Xq)
    t_jac1 = best_time(lambda: [model.predict_jacobian(x) for x in q1], repeats) / len(q1)
    traj = np.ascontiguousarray(Xq[:100])
    t_traj = best_time(lambda: [model.predict_jacobian(traj) for _ in range(20)],
                         repeats) / 20
    return model, {
        "num_rfs": model.num_rfs.tolist(),
        "samples": n_samples,
        "update_per_call_per_s": n_chunk / min(t_call),
        "partial_fit_per_s": n_chunk / min(t_stream),
        "update_per_call_per_s_median": n_chunk / float(np.median(t_call)),
        "partial_fit_per_s_median": n_chunk / float(np.median(t_stream)),
        "protocol_update_per_call_per_s": n_samples / t_call_full,
        "protocol_partial_fit_per_s": n_samples / t_stream_full,
        "predict_single_per_s": 1.0 / t_pred1,
        "predict_batch_per_s": 1.0 / t_predb,
        "jacobian_single_us": t_jac1 * 1e6,
        "jacobian_traj100_ms": t_traj * 1e3,
        "jacobian_traj100_us_per_point": t_traj * 1e6 / 100,
    }


BASELINE = "a38ce7446c88dc4c0a14fb2c3d9d3f5a3d85f0bd"


def baseline_entries(commit):
    """The ``update``, ``partial_fit`` and ``predict_jacobian`` entry points of ``LWPR`` as
    they were at ``commit`` (its Python bodies, on its kernels; ``_baseline.py``)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _baseline
    from ilqg_ld.learners._lwpr_state import _grow
    from ilqg_ld.validation import as_float_array, check_real

    K0, P0 = _baseline.load(commit)

    def update(m, x, y):
        p = m.__dict__.get("_packed") or m._pack()
        st = m.__dict__["_state"]
        m.__dict__.pop("_table_cache", None)
        n, nout = p["n"], p["nout"]
        if not (type(x) is np.ndarray and x.dtype is np.dtype(np.float64) and x.shape == (n,)
                and x.flags.c_contiguous and x.flags.writeable):
            x = m._sample(x, "x", (n,))
        if not (type(y) is np.ndarray and y.dtype is np.dtype(np.float64)
                and y.shape == (nout,) and y.flags.c_contiguous and y.flags.writeable):
            y = m._sample(y, "y", (nout,))
        yp = np.empty(nout)
        while True:
            code = K0.update_one(x, y, st["F"], st["V"], st["S"], st["I"], st["Q"], st["cnt"],
                                 st["mstat"], p["par"], p["init"], p["norm_in"],
                                 p["norm_out"], yp, p["ws"], p["wbuf"])
            if code == 0:
                return yp
            if code == K0.FULL:
                _grow(st)
                continue
            if code == K0.WS_SMALL:
                p["wbuf"] = np.empty((3, st["F"].shape[1]))
                continue
            raise ValueError("non-finite sample")

    def partial_fit(m, X, Y):
        p, st = m._require_state()
        m.__dict__.pop("_table_cache", None)
        X = np.ascontiguousarray(as_float_array(X, "X", ndim=2))
        Y = np.ascontiguousarray(as_float_array(Y, "Y", ndim=2))
        Yp = np.empty((X.shape[0], p["nout"]))
        t = 0
        while t < X.shape[0]:
            t = K0.update_stream(X, Y, t, st["F"], st["V"], st["S"], st["I"], st["Q"],
                                 st["cnt"], st["mstat"], p["par"], p["init"], p["norm_in"],
                                 p["norm_out"], Yp)
            if t < X.shape[0]:
                _grow(st)
        return m

    def predict_jacobian(m, X, cutoff=0.0):
        cutoff = check_real(cutoff, "cutoff", low=0.0, high=1.0, high_open=True)
        p, st = m._require_state()
        arr = as_float_array(X, "X")
        single = arr.ndim == 1
        if single:
            arr = arr[None, :]
        arr = np.ascontiguousarray(arr)
        npt, nout, n = arr.shape[0], p["nout"], p["n"]
        Yo = np.empty((npt, nout))
        J = np.empty((npt, nout, n))
        P0.predict_jacobian(arr, st["F"], st["Q"], st["cnt"], p["par"], m._tables("jacobian"),
                            p["norm_in"], p["norm_out"], cutoff, Yo, J)
        return (Yo[0], J[0]) if single else (Yo, J)

    return update, partial_fit, predict_jacobian


def _same_state(a, b):
    sa, sb = a.__getstate__()["_state"], b.__getstate__()["_state"]
    return all(np.array_equal(sa[k], sb[k]) for k in ("F", "V", "S", "I", "Q", "cnt", "mstat"))


def compare_baseline(model, X, Y, Xq, entries, repeats, n_chunk=1000):
    """Current vs baseline entry points on copies of ``model`` (see the module docstring)."""
    old_update, old_partial_fit, old_jacobian = entries
    extra = np.random.default_rng(1234).permutation(len(X))[:n_chunk]
    Xc, Yc = np.ascontiguousarray(X[extra]), np.ascontiguousarray(Y[extra])
    rows = list(zip(Xc, Yc))
    n_chunk = len(rows)
    traj = np.ascontiguousarray(Xq[:100])
    times = {key: [] for key in ("update_new", "update_old", "partial_fit_new",
                                 "partial_fit_old", "jacobian_new", "jacobian_old")}
    identical = True

    def per_call(m, upd):
        upd(*rows[0])  # grows the compact copied store outside the timing
        t0 = time.perf_counter()
        for x, y in rows:
            upd(x, y)
        return time.perf_counter() - t0

    def stream(m, fit):
        m.update(*rows[0])
        t0 = time.perf_counter()
        fit(Xc, Yc)
        return time.perf_counter() - t0

    for rep in range(6 * repeats):
        for which in (("new", "old") if rep % 2 == 0 else ("old", "new")):
            a, b = copy.deepcopy(model), copy.deepcopy(model)
            if which == "new":
                times["update_new"].append(per_call(a, a.update))
                times["partial_fit_new"].append(stream(b, b.partial_fit))
            else:
                times["update_old"].append(per_call(a, lambda x, y: old_update(a, x, y)))
                b.update(*rows[0])
                t0 = time.perf_counter()
                old_partial_fit(b, Xc, Yc)
                times["partial_fit_old"].append(time.perf_counter() - t0)
            if rep == 0:
                if which == "new":
                    new_a, new_b = a, b
                else:
                    identical &= _same_state(a, new_a) and _same_state(b, new_b)
        for which in (("new", "old") if rep % 2 == 0 else ("old", "new")):
            jac = model.predict_jacobian if which == "new" else (
                lambda q: old_jacobian(model, q))
            t0 = time.perf_counter()
            for _ in range(20):
                jac(traj)
            times[f"jacobian_{which}"].append((time.perf_counter() - t0) / 20)
    Yn, Jn = model.predict_jacobian(traj)
    Yo, Jo = old_jacobian(model, traj)
    identical &= np.array_equal(Yn, Yo) and np.array_equal(Jn, Jo)
    out = {"identical": bool(identical)}
    per = {"update": 1e6 / n_chunk, "partial_fit": 1e6 / n_chunk, "jacobian": 1e6 / 100}
    for what, scale in per.items():
        new, old = np.array(times[f"{what}_new"]), np.array(times[f"{what}_old"])
        label = {"update": "update_us", "partial_fit": "partial_fit_us_per_sample",
                 "jacobian": "jacobian_traj100_us_per_point"}[what]
        # runs i of old and new are adjacent in time: their ratio is the least
        # load-dependent figure on a shared machine
        paired = old / new
        out[label] = {"new": float(new.min() * scale), "old": float(old.min() * scale),
                      "new_median": float(np.median(new) * scale),
                      "old_median": float(np.median(old) * scale),
                      "old_over_new": float(old.min() / new.min()),
                      "old_over_new_paired_median": float(np.median(paired)),
                      "old_over_new_paired_quartiles": [float(np.quantile(paired, 0.25)),
                                                        float(np.quantile(paired, 0.75))]}
    return out


def compare_chunks(model, X, Y, entries, repeats, chunks=(1, 10, 100)):
    """``partial_fit`` fed in chunks of ``chunks`` rows, current vs baseline entry point
    (the per-call cost of a small model: validation, the guard's journal, dispatch).

    Both learn the same samples (every row of X, shuffled with seed 4321) on copies of
    ``model``, interleaved, ``6 * repeats`` runs each; returns per chunk size the time
    per sample [us] of the fastest runs, old / new of the fastest runs and the median of
    the ratios of runs adjacent in time, and whether both end in bit-identical states.
    """
    old_partial_fit = entries[1]
    order = np.random.default_rng(4321).permutation(len(X))
    Xs, Ys = np.ascontiguousarray(X[order]), np.ascontiguousarray(Y[order])
    out = {"samples": len(Xs)}
    for chunk in chunks:
        parts = [(Xs[a:a + chunk], Ys[a:a + chunk]) for a in range(0, len(Xs), chunk)]
        times = {"new": [], "old": []}
        identical = True
        for rep in range(6 * repeats):
            for which in (("new", "old") if rep % 2 == 0 else ("old", "new")):
                m = copy.deepcopy(model)
                m.update(Xs[0], Ys[0])  # grows the compact copied store outside the timing
                fit = m.partial_fit if which == "new" else (
                    lambda x, y, m=m: old_partial_fit(m, x, y))
                t0 = time.perf_counter()
                for x, y in parts:
                    fit(x, y)
                times[which].append(time.perf_counter() - t0)
                if rep == 0:
                    if which == "new":
                        first = m
                    else:
                        identical &= _same_state(m, first)
        new, old = np.array(times["new"]), np.array(times["old"])
        out[f"rows_{chunk}"] = {"new_us_per_sample": float(new.min() * 1e6 / len(Xs)),
                                "old_us_per_sample": float(old.min() * 1e6 / len(Xs)),
                                "old_over_new": float(old.min() / new.min()),
                                "old_over_new_paired_median": float(np.median(old / new)),
                                "identical": bool(identical)}
    return out


def compare_kernels(model, X, Y, commit, repeats):
    """The compiled update alone: the current ``update_stream`` against the baseline
    commit's on identical copies of ``model``'s state (grown once, so that no store
    growth falls inside the timing), the same rows (every row of X, shuffled with seed
    4321), interleaved, ``12 * repeats`` runs each. Without the Python call path this is
    the cost of the non-finite guard's checks inside the update (the baseline has none).
    Timed in process CPU time (``time.process_time``: a run preempted by other jobs on a
    shared machine is not charged for the wait; the compiled update runs on one thread).
    Returns the CPU time per sample [us] of the fastest runs, old / new of the fastest runs,
    the median and quartiles of the ratios of runs adjacent in time, and whether both end
    in bit-identical states."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _baseline
    from ilqg_ld.learners import _lwpr_kernels as K
    from ilqg_ld.learners._lwpr_state import _grow

    K0 = _baseline.load(commit)[0]
    order = np.random.default_rng(4321).permutation(len(X))
    Xs, Ys = np.ascontiguousarray(X[order]), np.ascontiguousarray(Y[order])

    def run(kern):
        m = copy.deepcopy(model)
        m.update(Xs[0], Ys[0])
        p, st = m._require_state()
        _grow(st)
        Yp = np.empty((len(Xs), Ys.shape[1]))
        t0 = time.process_time()
        r = kern.update_stream(Xs, Ys, 0, st["F"], st["V"], st["S"], st["I"], st["Q"],
                               st["cnt"], st["mstat"], p["par"], p["init"], p["norm_in"],
                               p["norm_out"], Yp)
        dt = time.process_time() - t0
        if (r[0] if isinstance(r, tuple) else r) != len(Xs):
            raise RuntimeError("the store filled up inside the timing")
        return dt, st

    run(K), run(K0)  # compiled before the timing
    times = {"new": [], "old": []}
    identical = True
    for rep in range(12 * repeats):
        for which in (("new", "old") if rep % 2 == 0 else ("old", "new")):
            dt, st = run(K if which == "new" else K0)
            times[which].append(dt)
            if rep == 0:
                if which == "new":
                    first = st
                else:
                    identical &= all(np.array_equal(st[k], first[k]) for k in
                                     ("F", "V", "S", "I", "Q", "cnt", "mstat"))
    new, old = np.array(times["new"]), np.array(times["old"])
    paired = old / new
    return {"new_us_per_sample": float(new.min() * 1e6 / len(Xs)),
            "old_us_per_sample": float(old.min() * 1e6 / len(Xs)),
            "old_over_new": float(old.min() / new.min()),
            "old_over_new_paired_median": float(np.median(paired)),
            "old_over_new_paired_quartiles": [float(np.quantile(paired, 0.25)),
                                              float(np.quantile(paired, 0.75))],
            "identical": bool(identical)}


_COMPILE_SNIPPET = """
import time, numpy as np
t0 = time.perf_counter()
import ilqg_ld
m = ilqg_ld.LWPR(2, 1)
m.update(np.zeros(2), np.zeros(1)); t1 = time.perf_counter()
m.partial_fit(np.zeros((2, 2)), np.zeros((2, 1))); t2 = time.perf_counter()
m.predict_conf(np.zeros((2, 2))); t3 = time.perf_counter()
m.predict_jacobian(np.zeros((2, 2))); t4 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2, t4 - t3)
"""


def compile_times():
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold_cache_s", "warm_cache_s"):
            res = subprocess.run([sys.executable, "-c", _COMPILE_SNIPPET], env=env,
                                 capture_output=True, text=True, check=True)
            parts = [float(v) for v in res.stdout.split()]
            out[label] = {"update": parts[0], "partial_fit": parts[1],
                          "predict_conf": parts[2], "predict_jacobian": parts[3],
                          "total": sum(parts)}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="fewer samples (smoke test)")
    ap.add_argument("--baseline", default=BASELINE,
                    help="git commit whose entry points to compare with ('none': skip)")
    ap.add_argument("--only-baseline", action="store_true",
                    help="only the baseline comparison (no rates, no compile times)")
    args = ap.parse_args(argv)

    # warm the kernels so that compile time is not counted as run time
    warm = ilqg_ld.LWPR(2, 1).fit(np.zeros((3, 2)), np.zeros((3, 1)))
    warm.update(np.zeros(2), np.zeros(1))
    warm.predict_conf(np.zeros(2))
    warm.predict_jacobian(np.zeros(2))

    X, Y, Xt, Yt = cross_data()
    n_arm = 2000 if args.quick else 20000
    Xa, Ya = arm_data(n_arm, seed=0)
    Xat, Yat = arm_data(2000, seed=1)
    norm_out = 4.0 * Ya.std(0)

    def make_arm():
        return ilqg_ld.LWPR(10, 2, init_D=ARM_INIT_D, norm_in=ARM_NORM_IN,
                            norm_out=norm_out, w_gen=0.2)

    baseline = None
    if args.baseline != "none":
        entries = baseline_entries(args.baseline)
        cross_m = ilqg_ld.LWPR(2, 1, **REF).fit(X, Y, n_epochs=2 if args.quick else 20)
        arm_m = make_arm().fit(Xa, Ya, n_epochs=1 if args.quick else 3)
        baseline = {"commit": args.baseline,
                    "cross": compare_baseline(cross_m, X, Y, Xt, entries, args.repeats),
                    "arm10": compare_baseline(arm_m, Xa, Ya, Xat, entries, args.repeats),
                    "cross_partial_fit_chunks": compare_chunks(cross_m, X, Y, entries,
                                                               args.repeats),
                    "kernel_update_stream": {
                        "cross": compare_kernels(cross_m, X, Y, args.baseline, args.repeats),
                        "arm10": compare_kernels(arm_m, Xa[:2000], Ya[:2000], args.baseline,
                                                 args.repeats)}}
        if args.only_baseline:
            json.dump({"benchmark": "lwpr", "baseline": baseline}, sys.stdout, indent=2)
            sys.stdout.write("\n")
            return

    cross_model, cross_res = bench_problem(lambda: ilqg_ld.LWPR(2, 1, **REF), X, Y, Xt,
                                           2 if args.quick else 20, args.repeats)
    cross_res["test_nmse"] = float(np.mean((cross_model.predict(Xt, 0.001) - Yt) ** 2)
                                   / Yt.var())

    arm_model, arm_res = bench_problem(make_arm, Xa, Ya, Xat, 1 if args.quick else 3,
                                       args.repeats)
    arm_res["test_nmse"] = (np.mean((arm_model.predict(Xat) - Yat) ** 2, 0)
                            / Yat.var(0)).tolist()
    ref_single_us = 40.0  # reference single-point predict_J on a 10-input model
    arm_res["jacobian_traj100_speedup_vs_reference_single_calls"] = (
        100 * ref_single_us / (arm_res["jacobian_traj100_ms"] * 1e3))
    arm_res["jacobian_traj100_speedup_vs_own_single_calls"] = (
        100 * arm_res["jacobian_single_us"] / (arm_res["jacobian_traj100_ms"] * 1e3))

    result = {
        "benchmark": "lwpr",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "repeats": args.repeats,
        "cross": cross_res,
        "arm10": arm_res,
        "compile": compile_times(),
        "baseline": baseline,
        "targets": {"cross_update_per_s": 1e5, "arm10_update_per_s": 3e4,
                    "arm10_traj100_ms": 0.8},
    }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
