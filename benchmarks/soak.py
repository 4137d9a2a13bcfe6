"""LWPR soak test: a long drifting 10-input stream; prints one JSON document to stdout.

Usage::

    python benchmarks/soak.py [--n 1000000] [--chunk 1000] [--window 50000] [--max-rfs 200]

The stream (seeded, ``numpy.random.default_rng(seed)``): inputs x in [-1, 1]^10 around
a centre that drifts along a slow Lissajous path (a different period per input), so
the model keeps meeting new regions; two outputs, smooth functions of x whose
parameters drift too, plus Gaussian noise (std 0.05). The model is an
``ilqg_ld.LWPR(10, 2)`` with the receptive-field cap ``max_rfs`` (per output), fed by
``partial_fit`` in chunks of ``--chunk`` rows.

Reported, per window of ``--window`` samples: the update rate [samples/s], the
number of receptive fields and refused additions per output, whether the whole
learned state and the predictions on a fixed probe set are finite, and the
model's memory [bytes]: the receptive-field store (``F, V, S, I, Q``; its capacity
grows by doubling, so it is at most the cap rounded up to a power of two) plus the
non-finite guard's checkpoint and journal. ``bound_bytes`` is that bound at the
cap; ``max_rss_bytes`` is the process's peak resident memory. The run is "clean"
when no non-finite value appeared, the memory stayed within the bound and no
update was refused.
"""
from __future__ import annotations

import argparse
import json
import platform
import resource
import sys
import time

import numpy as np

import ilqg_ld

N_IN, N_OUT = 10, 2
PERIODS = np.array([2.1, 3.3, 5.0, 7.7, 11.0, 13.0, 17.0, 19.0, 23.0, 29.0]) * 1e5


def stream(t0, m, rng):
    """Rows t0 .. t0 + m - 1 of the drifting stream: X (m, 10), Y (m, 2)."""
    t = np.arange(t0, t0 + m)[:, None]
    centre = 0.6 * np.sin(2 * np.pi * t / PERIODS + np.arange(N_IN))
    X = np.clip(centre + 0.25 * rng.standard_normal((m, N_IN)), -1.0, 1.0)
    phase = 2 * np.pi * t[:, 0] / 4e5
    y1 = np.sin(2 * X[:, 0] + 0.5 * np.sin(phase)) + X[:, 1] * X[:, 2] + 0.3 * X[:, 3]
    y2 = np.tanh(X[:, 4] - X[:, 5] * (1 + 0.5 * np.cos(phase))) + 0.2 * X[:, 6] ** 2
    Y = np.stack([y1, y2], 1) + 0.05 * rng.standard_normal((m, N_OUT))
    return np.ascontiguousarray(X), np.ascontiguousarray(Y)


def model_bytes(model):
    """Bytes of the learned store and of the guard's checkpoint and journal."""
    st = model.__dict__.get("_state") or {}
    store = sum(st[k].nbytes for k in ("F", "V", "S", "I", "Q", "cnt", "mstat") if k in st)
    jr = model.__dict__.get("_journal")
    guard = 0 if jr is None else jr["J"].nbytes + sum(a.nbytes for a in jr["ckpt"].values())
    return store, guard


def bound_bytes(max_rfs):
    """Memory bound of the model at the cap: store capacity (power of two >= cap), twice
    (store and checkpoint), plus the journal (see ``ilqg_ld.learners._lwpr_guard``)."""
    cap = 16
    while cap < max_rfs:
        cap *= 2
    per_rf = 8 * (9 * N_IN * N_IN + 12 * N_IN + 7 + 2 + 2 * N_IN)
    store = N_OUT * cap * per_rf + 8 * (3 * N_OUT + 1 + 2 * N_IN)
    journal = 8 * (N_IN + N_OUT) * max(512, store // 8 // 128)
    return 2 * store + journal


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="number of samples")
    ap.add_argument("--chunk", type=int, default=1000, help="rows per partial_fit call")
    ap.add_argument("--window", type=int, default=50_000, help="samples per report row")
    ap.add_argument("--max-rfs", type=int, default=200, help="receptive-field cap per output")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    model = ilqg_ld.LWPR(N_IN, N_OUT, init_D=2.0, w_gen=0.2, max_rfs=args.max_rfs)
    probe = np.random.default_rng(args.seed + 1).uniform(-1, 1, (200, N_IN))
    model.partial_fit(*stream(0, 2, rng))  # compile outside the timing
    bound = bound_bytes(args.max_rfs)
    windows, t_done, nonfinite, refused, over_bound = [], 2, 0, 0, 0
    t_win, learn_s = 0, 0.0
    while t_done < args.n:
        m = min(args.chunk, args.n - t_done)
        X, Y = stream(t_done, m, rng)
        t0 = time.perf_counter()
        try:
            model.partial_fit(X, Y)
        except ValueError:
            refused += 1
        learn_s += time.perf_counter() - t0
        t_done += m
        t_win += m
        if t_win >= args.window or t_done >= args.n:
            st = model.__dict__["_state"]
            finite = all(bool(np.all(np.isfinite(st[k]))) for k in ("F", "V", "S", "Q", "mstat"))
            y, conf = model.predict_conf(probe)
            finite &= bool(np.all(np.isfinite(y)) and np.all(np.isfinite(conf)))
            store, guard = model_bytes(model)
            nonfinite += not finite
            over_bound += store + guard > bound
            windows.append({"samples": t_done, "updates_per_s": t_win / learn_s,
                            "num_rfs": model.num_rfs.tolist(),
                            "refused_adds": model.n_refused_adds_.tolist(),
                            "pruned": model.n_pruned_.tolist(), "finite": finite,
                            "store_bytes": store, "guard_bytes": guard})
            t_win, learn_s = 0, 0.0
    rates = [w["updates_per_s"] for w in windows]
    out = {
        "benchmark": "lwpr_soak", "python": platform.python_version(), "numpy": np.__version__,
        "samples": t_done, "chunk": args.chunk, "max_rfs": args.max_rfs, "seed": args.seed,
        "bound_bytes": bound,
        "max_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        "nonfinite_windows": nonfinite, "refused_calls": refused,
        "windows_over_bound": over_bound,
        "clean": nonfinite == 0 and refused == 0 and over_bound == 0,
        "updates_per_s": {"first": rates[0], "last": rates[-1], "min": min(rates),
                          "median": float(np.median(rates))},
        "windows": windows,
    }
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
