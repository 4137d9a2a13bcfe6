"""Scaling of a sweep on a Dask LocalCluster: the same points on 1 and on 2 workers.

Runs ``--n-points`` copies of a study (default: 16 default adaptation studies, seeds
0..15) with ``scenarios.run_sweep`` on LocalClusters of each ``--workers`` count (one
thread per worker, numba and BLAS pinned to one thread) and prints one JSON object:

- per worker count: ``cluster_start_s`` (starting the workers), ``wall_s`` (submitting
  the points until the last finished, the cluster already running), ``study_s`` (sum of
  the studies' own wall times), ``task_overhead_s`` (mean per point of the task's wall
  time beyond its study: reading the study, saving the results), ``overhead_per_point_s``
  (``(workers * wall_s - study_s) / n_points``: everything a point costs beyond its
  study, idle workers at the end included), ``worker_peak_rss_mb`` (each worker's peak
  resident memory after the run) and ``client_peak_rss_mb``;
- ``speedup``: ``wall_s`` on the first worker count / on each other count.

The figures depend on the machine's load; other jobs on the cores lower the speed-up.
Usage: ``python benchmarks/sweep_bench.py [--n-points 16] [--workers 1 2]
[--study default_adaptation] [--set KEY=VALUE ...]`` (``--set`` as in ``ilqg-ld adapt``,
e.g. ``--set learner.n_babble=2000`` for a shorter run).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
import warnings


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kB


def _assignment(text: str):
    from scenarios.cli import _assignment as parse

    return parse(text)


def measure(sweep, workers: int) -> dict:
    from distributed import Client, LocalCluster

    import scenarios
    from scenarios._sweep_run import _pinned_environment

    with tempfile.TemporaryDirectory(prefix="sweep-bench-") as out:
        t0 = time.perf_counter()
        with _pinned_environment():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", host="127.0.0.1")
        try:
            with Client(cluster) as client:
                client.wait_for_workers(workers)
                start = time.perf_counter() - t0
                report = scenarios.run_sweep(sweep, out, scheduler=cluster.scheduler_address,
                                             progress=False, say=lambda text: None)
                rss = client.run(_peak_rss_mb)
        finally:
            cluster.close()
    results = list(report["results"].values())
    if report["failed"]:
        raise SystemExit(f"points failed: {[r.get('error') for r in results]}")
    study_s = sum(r["study_s"] for r in results)
    wall = report["wall_s"]
    n = len(results)
    return {
        "workers": workers,
        "cluster_start_s": start,
        "wall_s": wall,
        "study_s": study_s,
        "task_overhead_s": sum(r["wall_s"] - r["study_s"] for r in results) / n,
        "overhead_per_point_s": (workers * wall - study_s) / n,
        "worker_peak_rss_mb": sorted(rss.values()),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-points", type=int, default=16)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--study", default="default_adaptation",
                        help="study file or shipped study name (default default_adaptation)")
    parser.add_argument("--set", type=_assignment, action="append", default=[],
                        dest="assignments", metavar="KEY=VALUE",
                        help="study key override, value in TOML syntax")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")

    from scenarios import Sweep
    from scenarios._study import read_study_dict
    from scenarios._sweep import resolve_study_path

    sweep = Sweep(base=read_study_dict(resolve_study_path(args.study)),
                  settings=dict(args.assignments),
                  axes=(("seed", tuple(range(args.n_points))),), source=args.study)
    runs = [measure(sweep, w) for w in args.workers]
    base = runs[0]["wall_s"]
    print(json.dumps({
        "n_points": args.n_points, "study": args.study, "set": dict(args.assignments),
        "cpu_count": os.cpu_count(), "load_average": list(os.getloadavg()),
        "runs": runs,
        "speedup": {str(r["workers"]): base / r["wall_s"] for r in runs[1:]},
        "client_peak_rss_mb": _peak_rss_mb(),
    }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
