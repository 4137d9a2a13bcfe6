"""Running a sweep on Dask (``dask.distributed``): :func:`run_sweep`.

Layout of a sweep folder::

    DIR/
        sweep.json            the sweep and its points (id, axis values), written first
        points/<id>/          one study output folder per point (see StudyResult.save):
            study.toml        the point's resolved study, written before it runs
            results.json      ... written last: a point with results.json is done
            error.json        a failed point's exception and traceback
            run.log           one line per start, end or failure of the point
        sweep.parquet, sweep.csv, claims.json, *.png   the report (scenarios.write_sweep_report)

Each point runs in one worker process with one thread, numba and the BLAS libraries
pinned to one thread, so that its results do not depend on where it ran.
"""
from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
import traceback
from pathlib import Path

from ilqg_ld.io import FolderLock, FolderLocked, atomic_write_text

from ._results import RESULTS_NAME
from ._study_toml import dump_study

__all__ = ["run_sweep", "SWEEP_FORMAT", "SWEEP_VERSION", "PINNED_THREADS_ENV"]

SWEEP_FORMAT = "ilqg-ld/sweep"
SWEEP_VERSION = 1
SWEEP_NAME = "sweep.json"
ERROR_NAME = "error.json"
LOG_NAME = "run.log"
#: environment of the worker processes (set before they import numpy or numba)
PINNED_THREADS_ENV = {
    "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1",
    "ILQG_LD_THREADS": "1",
}


# --------------------------------------------------------------------------- one point
@contextlib.contextmanager
def single_threaded():
    """numba and the BLAS/OpenMP pools limited to one thread inside the block (the second
    guard after :data:`PINNED_THREADS_ENV`, e.g. for workers started by hand)."""
    import numba
    from threadpoolctl import threadpool_limits

    from ilqg_ld import limit_threads

    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        # limit_threads(1): the study's own blocks inherit one thread whatever ILQG_LD_THREADS
        with threadpool_limits(limits=1), limit_threads(1):
            yield
    finally:
        numba.set_num_threads(old)


def _log(folder: Path, event: str) -> None:
    line = (f"{time.strftime('%Y-%m-%dT%H:%M:%S%z')} {event} host={socket.gethostname()} "
            f"pid={os.getpid()}\n")
    with open(folder / LOG_NAME, "a", encoding="utf-8") as fh:
        fh.write(line)


def run_point(folder, study_dict: dict, *, figures: bool = False) -> dict:
    """Run one sweep point and write its output folder (the task a worker executes).

    Parameters
    ----------
    folder : str or path-like
        The point's folder (created if needed).
    study_dict : dict
        The point's resolved study (``Study.to_dict()``).
    figures : bool, default=False
        Draw the study's figures into the folder too.

    Returns
    -------
    dict
        ``status`` ("done" or "failed"), ``wall_s`` (this call's wall time [s]),
        ``study_s`` (the run's own wall time [s], done points), ``error``
        (failed points: exception type and message).

    A failure of the study (any exception) is written to ``error.json`` with its
    traceback and returned, not raised; ``KeyboardInterrupt`` propagates. The folder
    is locked (:class:`ilqg_ld.io.FolderLock`) for the whole call; a folder another
    live process holds is reported as a failure (``error`` names the holder) without
    writing anything into it.
    """
    t0 = time.perf_counter()
    folder = Path(folder)
    lock = FolderLock(folder)  # creates the folder
    try:
        lock.acquire()
    except FolderLocked as exc:
        return {"status": "failed", "error": f"FolderLocked: {exc}",
                "wall_s": time.perf_counter() - t0}
    try:
        return _run_point_locked(folder, study_dict, figures, t0)
    finally:
        lock.release()


def _run_point_locked(folder: Path, study_dict: dict, figures: bool, t0: float) -> dict:
    import scenarios
    from scenarios import Study

    _log(folder, "start")
    try:
        with single_threaded():
            study = Study.from_dict(study_dict)
            runner = (scenarios.run_adaptation if study.kind == "adaptation"
                      else scenarios.run_reaching)
            result = runner(study)
            result.save(folder, figures=figures, command=["ilqg-ld", "sweep"])
    except Exception as exc:
        error = f"{type(exc).__name__}: {exc}"
        doc = {"format": f"{SWEEP_FORMAT}-error", "version": SWEEP_VERSION, "error": error,
               "traceback": traceback.format_exc(), "host": socket.gethostname(),
               "pid": os.getpid()}
        atomic_write_text(folder / ERROR_NAME, json.dumps(doc, indent=1) + "\n")
        _log(folder, "failed")
        return {"status": "failed", "error": error, "wall_s": time.perf_counter() - t0}
    with contextlib.suppress(FileNotFoundError):
        os.unlink(folder / ERROR_NAME)
    _log(folder, "done")
    return {"status": "done", "wall_s": time.perf_counter() - t0,
            "study_s": float(result.config.get("wall_time_s", float("nan")))}


# --------------------------------------------------------------------------- the sweep
def write_manifest(sweep, out: Path) -> Path:
    """Write ``out/sweep.json`` (format, version, the sweep, its points) and every point's
    ``study.toml``; returns the manifest's path."""
    from ._results import _jsonable

    points_dir = out / "points"
    points_dir.mkdir(parents=True, exist_ok=True)
    doc = {"format": SWEEP_FORMAT, "version": SWEEP_VERSION, "source": sweep.source,
           "axes": list(sweep.axis_names), "mode": sweep.mode,
           "sweep": _jsonable(sweep.to_dict(), "sweep", []),
           "points": [{"id": p.id, "index": p.index, "axes": dict(p.axes)}
                      for p in sweep.points]}
    for p in sweep.points:
        folder = points_dir / p.id
        if not (folder / RESULTS_NAME).exists():
            folder.mkdir(exist_ok=True)
            dump_study(p.study, folder / "study.toml")
    return atomic_write_text(out / SWEEP_NAME, json.dumps(doc, indent=1) + "\n")


@contextlib.contextmanager
def _pinned_environment():
    """:data:`PINNED_THREADS_ENV` in ``os.environ`` (and the nanny's pre-spawn environment)
    while local workers are spawned; the old values come back afterwards."""
    import dask

    old = {k: os.environ.get(k) for k in PINNED_THREADS_ENV}
    os.environ.update(PINNED_THREADS_ENV)
    pre = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    try:
        with dask.config.set({"distributed.nanny.pre-spawn-environ": {**pre,
                                                                      **PINNED_THREADS_ENV}}):
            yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None, say):
    """A ``distributed.Client``: of a new LocalCluster (processes, one thread each), or
    connected to ``scheduler``."""
    import logging

    from distributed import Client, LocalCluster

    # distributed logs every worker start and stop at INFO; only warnings reach the user
    dlog = logging.getLogger("distributed")
    old_level = dlog.level
    dlog.setLevel(max(old_level, logging.WARNING))
    try:
        yield from _open_client(Client, LocalCluster, workers, scheduler, say)
    finally:
        dlog.setLevel(old_level)


def _open_client(Client, LocalCluster, workers, scheduler, say):
    if scheduler is not None:
        client = Client(scheduler, timeout="30s")
        try:
            say(f"scheduler {scheduler}, dashboard {client.dashboard_link}")
            yield client
        finally:
            client.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    with _pinned_environment():
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", host="127.0.0.1")
    try:
        client = Client(cluster)
        try:
            say(f"LocalCluster of {n} worker process(es), 1 thread each; "
                f"dashboard {client.dashboard_link}")
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def run_sweep(sweep, out, *, workers: int | None = None, scheduler: str | None = None,
              figures: bool = False, progress: bool = True, say=None) -> dict:
    """Run every point of ``sweep`` not yet done, into ``out/points/<id>/``.

    Parameters
    ----------
    sweep : scenarios.Sweep
    out : str or path-like
        The sweep folder (created if needed).
    workers : int, optional
        Worker processes of the LocalCluster (default: the CPU count); 0 runs the
        points one after another in this process, without Dask.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``) to submit to instead
        of starting a LocalCluster; its workers must import this package.
    figures : bool, default=False
        Draw every point's study figures too.
    progress : bool, default=True
        Show a progress bar over the points (stderr).
    say : callable, optional
        Called with status lines (cluster, dashboard address); default: print to stderr.

    Returns
    -------
    dict
        ``done``, ``skipped``, ``failed``: lists of point ids; ``results``: id -> the
        point's :func:`run_point` return value; ``wall_s`` [s].

    A point whose folder holds a ``results.json`` is skipped (so re-running a sweep
    resumes it); a failed point is recorded in its ``error.json`` and the others run
    on. ``KeyboardInterrupt`` stops the sweep; the finished points stay done.

    ``out`` is locked (:class:`ilqg_ld.io.FolderLock`, the lock file
    ``out/.ilqg-ld.lock``) for the whole call and every point folder while its
    point runs: a second sweep into the same folder raises
    :class:`ilqg_ld.io.FolderLocked` (a ``RuntimeError`` naming the folder and the
    running sweep's pid) before it writes anything. The lock of a killed sweep
    (its process gone from this host) is taken over with a warning, so re-running
    the same sweep after a crash resumes it.
    """
    if workers is not None and scheduler is not None:
        raise ValueError("give workers or scheduler, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 0):
        raise ValueError(f"workers must be a whole number >= 0, got {workers!r}")
    say = say or (lambda text: print(text, file=sys.stderr))
    t0 = time.perf_counter()
    out = Path(out)
    with FolderLock(out):  # re-entered when the caller (the CLI) already holds it
        return _run_sweep_locked(sweep, out, workers, scheduler, figures, progress, say, t0)


def _run_sweep_locked(sweep, out: Path, workers, scheduler, figures, progress, say,
                      t0: float) -> dict:
    write_manifest(sweep, out)
    todo, skipped = [], []
    for p in sweep.points:
        (skipped if (out / "points" / p.id / RESULTS_NAME).exists() else todo).append(p)
    report = {"done": [], "skipped": [p.id for p in skipped], "failed": [], "results": {}}
    say(f"sweep: {len(sweep.points)} point(s), {len(skipped)} already done, {len(todo)} to run")
    bar = _bar(progress, len(sweep.points), len(skipped))
    user_say = say

    def say(text):  # noqa: F811 - status lines above the progress bar, not inside it
        if bar is not None:
            bar.clear()
        user_say(text)
        if bar is not None:
            bar.refresh()

    def finish(point, res):
        report["results"][point.id] = res
        report["failed" if res["status"] == "failed" else "done"].append(point.id)
        if res["status"] == "failed":
            say(f"point {point.id} ({_axes_text(point)}) failed: {res['error']}")
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{len(report['failed'])} failed", refresh=False)

    try:
        if todo and workers == 0:
            for p in todo:
                finish(p, run_point(out / "points" / p.id, p.study.to_dict(), figures=figures))
        elif todo:
            _run_distributed(todo, out, workers, scheduler, figures, finish, say)
    finally:
        if bar is not None:
            bar.close()
    report["wall_s"] = time.perf_counter() - t0
    return report


def _run_distributed(todo, out, workers, scheduler, figures, finish, say) -> None:
    from distributed import as_completed

    with _client(workers, scheduler, say) as client:
        futures = {}
        for p in todo:
            fut = client.submit(run_point, os.fspath((out / "points" / p.id).resolve()),
                                p.study.to_dict(), figures=figures, key=f"sweep-point-{p.id}",
                                pure=False)
            futures[fut] = p
        for fut in as_completed(futures):
            p = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:  # the worker died (e.g. out of memory)
                error = f"{type(exc).__name__}: {exc}"
                folder = out / "points" / p.id
                atomic_write_text(folder / ERROR_NAME, json.dumps(
                    {"format": f"{SWEEP_FORMAT}-error", "version": SWEEP_VERSION,
                     "error": error, "traceback": "".join(traceback.format_exception(exc))},
                    indent=1) + "\n")
                res = {"status": "failed", "error": error, "wall_s": float("nan")}
            finish(p, res)


def _axes_text(point) -> str:
    return ", ".join(f"{k}={v}" for k, v in point.axes.items()) or "no axes"


def _bar(enabled: bool, total: int, initial: int):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc="points", unit="point", file=sys.stderr,
                dynamic_ncols=True, leave=True)
