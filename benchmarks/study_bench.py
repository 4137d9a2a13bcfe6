"""iLQG-LD study benchmark: end-to-end study time, replan time, learned vs FD linearisation.

Prints one JSON object:

- ``default_study``: wall time of ``scenarios.run_adaptation`` on the default
  study (Kawato arm, constant 2 N field, ``gp-lwpr`` learner), with its
  babbling and trial counts;
- ``replan``: median / max solve time of the warm-started replans (trials >= 2)
  and of the cold first plan, from the study's own records; and, as a baseline
  run in this process, the same study with the solver's own stopping rule and
  parallel line search (``warm_tol_fun`` 1e-7, ``warm_line_search`` "parallel")
  on one numba thread, with the ratio of the medians;
- ``linearize`` (claim R2 of the iLQG-LD abstracts, Mitrovic, Klanke & Vijayakumar
  2008: iLQG-LD is computationally cheaper): per call over a whole trajectory (T = 50)
  of the default task, the learned model's one batched Jacobian call (GP + fast LWPR by default)
  versus central finite differences of the analytic plant -- both the batched
  form (one vectorised call of 2 (n_x + n_u) T perturbed steps) and the
  per-step form (2 (n_x + n_u) = 20 separate plant calls per time step, as a
  non-vectorised planner does), with their ratios, measured interleaved in
  this process.

``--loaded`` (issue 16, thread discipline) prints instead: the study's wall time quiet
and beside 1 and 3 CPU-bound neighbour processes (each a Python busy loop, started
just before and killed right after the run), with the ratios to the quiet time measured
in the same process (the package's default budget, one BLAS and numba thread), each
run's GP ``learn_time_s`` and the load averages before each run. Neighbours
compete for the cores, so on a 2-core machine the ideal beside one is 1.0 and beside
three about 2.0.

Usage: ``python benchmarks/study_bench.py [--repeats 30] [--study NAME_OR_FILE] [--loaded]``
(``--study``: time a study file or shipped study, e.g. ``lwpr_adaptation``, instead of
the default; its learner is the one linearised).
"""
from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np


def _median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def _neighbours(k):
    """``k`` CPU-bound neighbour processes (Python busy loops); the caller kills them."""
    import subprocess
    import sys

    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(k)]


def loaded(study, neighbours=(1, 3)):
    """The study's wall time quiet and beside each number of CPU-bound neighbours (JSON-able)."""
    import os

    import scenarios
    from ilqg_ld import thread_settings

    scenarios.run_adaptation(study.replace(n_baseline=1, n_field=1, n_washout=1))  # warm caches
    runs = {}
    for k in (0, *neighbours):
        procs = _neighbours(k)
        try:
            load = os.getloadavg()
            t0 = time.perf_counter()
            res = scenarios.run_adaptation(study)
            wall = time.perf_counter() - t0
        finally:
            for p in procs:
                p.kill()
                p.wait()
        runs[k] = {"wall_time_s": wall, "learn_time_s": res.config["babble"]["learn_time_s"],
                   "babble_time_s": res.config["babble"]["babble_time_s"],
                   "load_average_before": list(load)}
    quiet = runs[0]["wall_time_s"]
    return {
        "benchmark": "study_loaded", "study": study.name, "learner": study.learner.kind,
        "n_trials": study.n_trials, "threads": thread_settings(), "cpu_count": os.cpu_count(),
        "quiet": runs[0],
        "loaded": {str(k): {**runs[k], "over_quiet": runs[k]["wall_time_s"] / quiet}
                   for k in neighbours},
        "targets_over_quiet": {"1": 1.2, "3": 2.5},
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--study", default=None,
                        help="study file or shipped study name (default: the default study)")
    parser.add_argument("--loaded", action="store_true",
                        help="only the study beside 1 and 3 CPU-bound neighbour processes")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")

    from pathlib import Path

    import scenarios
    from ilqg_ld._derivatives import fd_dynamics_jacobians
    from scenarios.cli import _study_path
    from scenarios._study import Study

    study = (Study.default("adaptation", "kawato") if args.study is None
             else scenarios.load_study(_study_path(Path(args.study))))
    if args.loaded:
        out = loaded(study)
        print(json.dumps(out, indent=2))
        return out
    if study.plant != "kawato":
        parser.error("--study must be a Kawato-arm study (the FD baseline is the Kawato plant)")
    scenarios.run_adaptation(study.replace(n_baseline=1, n_field=1, n_washout=1))  # warm caches
    t0 = time.perf_counter()
    res = scenarios.run_adaptation(study)
    t_study = time.perf_counter() - t0
    warm = [r.solve_time_s for r in res.records[1:]]
    it_warm = [r.iterations for r in res.records[1:]]
    import numba

    n_threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        base = scenarios.run_adaptation(study.replace(
            loop={"warm_tol_fun": 1e-7, "warm_line_search": "parallel"}))
    finally:
        numba.set_num_threads(n_threads)
    warm_base = [r.solve_time_s for r in base.records[1:]]
    cost_change = max(abs(a.cost / b.cost - 1.0) for a, b in zip(res.records, base.records))
    gap_change = max(abs(a.oracle_gap_m - b.oracle_gap_m)
                     for a, b in zip(res.records, base.records))

    # linearisation along the last executed reach of the study
    import arm_models
    import ilqg_ld
    from scenarios import _setup as S

    plant = arm_models.KawatoArm()
    model, _ = S.build_model(study, plant)
    X = res.trajectories["X"][-1]
    U = res.trajectories["U"][-1]
    T, n_x, n_u = U.shape[0], plant.n_x, plant.n_u
    dt = study.dt

    def plant_step(Xb, Ub, t=None):
        return plant.step(Xb, Ub, dt, _check=False)

    def fd_per_step():
        h = 1e-6
        for k in range(T):
            z = np.concatenate([X[k], U[k]])
            for i in range(n_x + n_u):
                for sgn in (1.0, -1.0):
                    zz = z.copy()
                    zz[i] += sgn * h
                    plant.step(zz[:n_x], zz[n_x:], dt, _check=False)

    fns = {
        "learned_batched": lambda: model.linearize(X, U),
        "fd_batched": lambda: fd_dynamics_jacobians(plant_step, X[:T], U, n_x),
        "fd_per_step": fd_per_step,
    }
    times = {k: [] for k in fns}
    for _ in range(3):  # interleave to share the machine's noise
        for k, fn in fns.items():
            times[k].append(_median_time(fn, max(1, args.repeats // (10 if k == "fd_per_step"
                                                                       else 1))))
    lin = {k: float(np.median(v)) for k, v in times.items()}
    out = {
        "machine_note": "2 cores shared with other jobs; compare ratios, not absolute times",
        "package_version": ilqg_ld.__version__,
        "default_study": {
            "name": study.name, "learner": study.learner.kind,
            "wall_time_s": t_study, "n_trials": len(res.records),
            "n_babble": study.learner.n_babble,
            "babble_and_learn_s": res.config["babble"]["babble_time_s"]
            + res.config["babble"]["learn_time_s"],
            "num_rfs_after_babbling": res.config["babble"]["num_rfs"],
        },
        "replan": {
            "first_plan_s": res.records[0].solve_time_s,
            "first_plan_iterations": res.records[0].iterations,
            "warm_median_s": float(np.median(warm)), "warm_max_s": float(np.max(warm)),
            "warm_median_iterations": float(np.median(it_warm)),
            "warm_median_s_per_iteration": float(np.median(np.asarray(warm)
                                                           / np.maximum(it_warm, 1))),
            "loop_settings": res.config["loop"],
            "numba_threads": n_threads,
            "baseline_warm_median_s": float(np.median(warm_base)),
            "baseline_warm_median_iterations": float(np.median([r.iterations for r in
                                                                base.records[1:]])),
            "baseline_over_default": float(np.median(warm_base) / np.median(warm)),
            "max_relative_cost_change_vs_baseline": float(cost_change),
            "max_oracle_gap_change_vs_baseline_m": float(gap_change),
        },
        "linearize": {
            "T": T, "n_x": n_x, "n_u": n_u, "plant_calls_per_step_fd": 2 * (n_x + n_u),
            "learned_batched_s": lin["learned_batched"],
            "fd_batched_s": lin["fd_batched"],
            "fd_per_step_s": lin["fd_per_step"],
            "fd_batched_over_learned": lin["fd_batched"] / lin["learned_batched"],
            "fd_per_step_over_learned": lin["fd_per_step"] / lin["learned_batched"],
            "num_rfs": model.num_rfs,
        },
    }
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
