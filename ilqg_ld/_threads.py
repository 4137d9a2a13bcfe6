"""Thread discipline: how many threads the package's hot sections use.

The package's linear algebra is small and medium sized (a Gaussian-process fit
on a few hundred to a few thousand rows, LWPR's per-receptive-field updates, the
solver's per-knot Riccati steps). A multi-threaded BLAS gains little there and
costs much on a shared machine: its threads spin while they wait for work and
compete with numba's threads and with other processes. Threaded BLAS also sums
in an order that depends on the thread count, so a fit's last bits -- and
through the trial loop's feedback a study's results -- change with
``OPENBLAS_NUM_THREADS``.

So the hot sections (the GP fit and its predictive variances, the learned
model's batch fit, the study runners) run inside :func:`limit_threads`: BLAS
(through ``threadpoolctl``) and numba both on the package's thread budget, one
thread unless the environment variable ``ILQG_LD_THREADS`` says otherwise.
The budget is independent of ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` /
``NUMBA_NUM_THREADS``, which therefore no longer change results (with a budget
of 1; with more, results are reproducible for a fixed budget). numba's
kernels choose between their one-thread and threaded builds by the size of
the work (e.g. ``ilqg_ld.learners._gp_rollout.PARALLEL_MIN_WORK``); the
threaded builds then use at most the budget, and BLAS runs between numba
calls, never beside them.
"""
from __future__ import annotations

import contextlib
import os

#: environment variable of the thread budget (a whole number >= 1; default 1)
ENV = "ILQG_LD_THREADS"

_controller = None  # threadpoolctl.ThreadpoolController, built once (scanning libraries costs ms)
_active: list[int] = []  # budgets of the limit_threads blocks entered, innermost last


def thread_budget() -> int:
    """The package's thread budget: ``ILQG_LD_THREADS`` if set, else 1.

    Returns
    -------
    int
        Threads (>= 1) for BLAS and numba inside :func:`limit_threads`.

    Raises
    ------
    ValueError
        If ``ILQG_LD_THREADS`` is set but is not a whole number >= 1.
    """
    text = os.environ.get(ENV, "").strip()
    if not text:
        return 1
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{ENV} must be a whole number >= 1 (threads of BLAS and numba in "
                         f"ilqg_ld's hot sections), got {text!r}")
    return n


def _blas_controller():
    global _controller
    if _controller is None:
        import scipy.linalg  # noqa: F401  (loads SciPy's BLAS so that it is limited too)
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller


def _numba_max() -> int:
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


@contextlib.contextmanager
def limit_threads(n: int | None = None):
    """Run a block with BLAS and numba limited to ``n`` threads.

    Parameters
    ----------
    n : int, optional
        Thread count (>= 1); default that of the enclosing ``limit_threads``
        block, or :func:`thread_budget` outside any (so a caller's explicit
        limit, e.g. a sweep's one thread per point, holds in the package's own
        blocks). numba gets ``min(n, NUMBA_NUM_THREADS)`` (it cannot start more
        than it was launched with). Nested blocks with the same count cost
        nothing; the previous limits are restored on exit.

    Raises
    ------
    ValueError
        If ``n`` is not a whole number >= 1 (or ``ILQG_LD_THREADS`` is invalid).

    Examples
    --------
    >>> from ilqg_ld import limit_threads
    >>> with limit_threads(1):
    ...     pass  # BLAS and numba on one thread here
    """
    from .validation import check_int

    if n is None:
        n = _active[-1] if _active else thread_budget()
    else:
        n = check_int(n, "n", low=1)
    if _active and _active[-1] == n:
        _active.append(n)
        try:
            yield
        finally:
            _active.pop()
        return
    import numba

    old_numba = numba.get_num_threads()
    with _blas_controller().limit(limits=n, user_api="blas"):
        numba.set_num_threads(min(n, _numba_max()))
        _active.append(n)
        try:
            yield
        finally:
            _active.pop()
            numba.set_num_threads(old_numba)


def thread_settings() -> dict:
    """The thread settings of this process, JSON-able (recorded in study results).

    Returns
    -------
    dict
        ``budget`` (:func:`thread_budget`), ``numba_max`` (``NUMBA_NUM_THREADS``),
        ``numba_layer`` (numba's threading layer, or None before any threaded
        kernel ran), ``blas`` (per BLAS library loaded: its ``internal_api``,
        ``version`` and current ``num_threads``) and the thread variables of the
        environment that were set (``OPENBLAS_NUM_THREADS``, ...).
    """
    import numba

    try:
        layer = numba.threading_layer()
    except ValueError:  # no threaded kernel has run yet
        layer = None
    blas = [{"internal_api": i.get("internal_api"), "version": i.get("version"),
             "num_threads": i.get("num_threads")}
            for i in _blas_controller().info() if i.get("user_api") == "blas"]
    env = {k: os.environ[k] for k in ("ILQG_LD_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                      "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
           if k in os.environ}
    return {"budget": thread_budget(), "numba_max": _numba_max(), "numba_layer": layer,
            "blas": blas, "environment": env}
