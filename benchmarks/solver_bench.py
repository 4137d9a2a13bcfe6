"""Solver benchmark: ilqg_ld.solve vs casadi + IPOPT multiple shooting.

Same problem (the torque-driven 2-link arm reference problem of
``ilqg_ld._reference_problems``: Li & Todorov 2004 arm parameters, semi-implicit Euler,
dt = 0.01 s, T = 100, with and without |u| <= 0.3 N m), same process, same casadi
Functions for both solvers. Each configuration: one warm-up solve (numba/casadi set-up),
then the median wall time of ``--repeats`` solves. IPOPT uses the exact Hessian, the NLP
expanded to SX and its default tolerance (1e-8); the NLP is built once, outside the timing.

Besides the default options, each case is solved with the opt-in bounded-solve settings
``SolverOptions(lambda_raise_alpha=0.5, lambda_init=100)`` (``*_raise`` entries; see
docs/design_notes/solver.rst). Targets (issue 16): bounded ≤ 1/3 of IPOPT's time, unbounded
≤ 1/10; bounded iterations ≤ 1.5 × the unbounded iterations of the same solver settings.

Usage: ``python benchmarks/solver_bench.py [--repeats 15]``; prints JSON to stdout.
``--sweep`` instead solves the reference problem once per bound |u| ≤ 0.2, 0.25, ..., 0.4
(and unbounded) with every entry's settings and reports iterations, status and the cost
difference to IPOPT at tol 1e-10 (no timing).
"""
from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

import ilqg_ld
from ilqg_ld._reference_problems import X0, HORIZON, ipopt_multiple_shooting, reference_problem


def _median_time(fn, repeats):
    fn()                                     # warm-up (compilation, caches)
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), float(np.min(times)), out


def run(repeats: int) -> dict:
    U0 = np.zeros((HORIZON, 2))
    report = {"problem": "reference torque 2-link arm (Li & Todorov 2004 parameters), "
                         "T=100, dt=0.01, U0=0",
              "repeats": repeats, "python": platform.python_version(),
              "machine": platform.machine(), "cases": {}}
    for label, bound in (("unbounded", None), ("bounded_0.3", 0.3)):
        case = {}
        ipopt = ipopt_multiple_shooting(bound, tol=1e-8, expand=True)
        med, best, sol = _median_time(ipopt, repeats)
        case["ipopt"] = {"median_ms": med * 1e3, "min_ms": best * 1e3,
                         "iterations": sol["iterations"], "cost": sol["cost"],
                         "max_abs_u": float(np.abs(sol["U"]).max()), "status": sol["status"]}
        problem = reference_problem(bound, "casadi")
        for key, mode, extra in _VARIANTS:
            opts = ilqg_ld.SolverOptions(line_search=mode, **extra)
            med, best, res = _median_time(
                lambda: ilqg_ld.solve(problem, X0, U0, options=opts), repeats)
            case[key] = {
                "median_ms": med * 1e3, "min_ms": best * 1e3, "iterations": res.iterations,
                "cost": res.cost, "status": res.status.value,
                "cost_rel_diff_vs_ipopt": (res.cost - case["ipopt"]["cost"]) / case["ipopt"]["cost"],
                "stationarity": res.stationarity, "max_abs_u": float(np.abs(res.U).max()),
                "ms_per_iteration": med * 1e3 / res.iterations,
                "qp_solves": res.metadata["qp_solves"],
                "qp_iterations": res.metadata["qp_iterations"],
                "time_split_ms": {
                    "derivatives": 1e3 * float(res.trace_array("time_derivatives").sum()),
                    "backward": 1e3 * float(res.trace_array("time_backward").sum()),
                    "forward": 1e3 * float(res.trace_array("time_forward").sum())},
                "ratio_to_ipopt": med / (case["ipopt"]["median_ms"] * 1e-3)}
        case["target_ratio"] = 1 / 10 if bound is None else 1 / 3
        for key, _, _ in _VARIANTS:
            case[f"meets_target_{key}"] = case[key]["ratio_to_ipopt"] <= case["target_ratio"]
        case["cost_rel_diff_vs_ipopt"] = case["ilqg_ld_parallel"]["cost_rel_diff_vs_ipopt"]
        report["cases"][label] = case
    free, box = report["cases"]["unbounded"], report["cases"]["bounded_0.3"]
    report["bounded_over_unbounded_iterations"] = {
        key: box[key]["iterations"] / free[key]["iterations"] for key, _, _ in _VARIANTS}
    report["iteration_target"] = 1.5
    return report


# (entry, line search, extra options): the defaults, and the opt-in bounded-solve settings
_VARIANTS = (("ilqg_ld_parallel", "parallel", {}),
             ("ilqg_ld_serial", "serial", {}),
             ("ilqg_ld_parallel_raise", "parallel",
              {"lambda_raise_alpha": 0.5, "lambda_init": 100.0}),
             ("ilqg_ld_serial_raise", "serial", {"lambda_raise_alpha": 0.5, "lambda_init": 100.0}))


def sweep(bounds=(None, 0.2, 0.25, 0.3, 0.35, 0.4)) -> dict:
    """Iterations of every entry's settings per bound, against IPOPT (tol 1e-10)."""
    U0 = np.zeros((HORIZON, 2))
    out = {"problem": "reference torque 2-link arm, T=100, dt=0.01, U0=0", "bounds": {}}
    for bound in bounds:
        sol = ipopt_multiple_shooting(bound, tol=1e-10)()
        row = {"ipopt_iterations": sol["iterations"], "ipopt_cost": sol["cost"]}
        problem = reference_problem(bound, "casadi")
        for key, mode, extra in _VARIANTS:
            opts = ilqg_ld.SolverOptions(line_search=mode, warn=False, **extra)
            res = ilqg_ld.solve(problem, X0, U0, options=opts)
            row[key] = {"iterations": res.iterations, "status": res.status.value,
                        "cost_rel_diff_vs_ipopt": (res.cost - sol["cost"]) / sol["cost"]}
        out["bounds"]["unbounded" if bound is None else str(bound)] = row
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--sweep", action="store_true",
                    help="iterations per control bound instead of the timed cases")
    args = ap.parse_args()
    print(json.dumps(sweep() if args.sweep else run(args.repeats), indent=2))


if __name__ == "__main__":
    main()
