"""Receding-horizon (MPC) helper: shift the previous plan and re-solve on a budget."""
from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from ._forward import closed_loop_rollouts, finite_rows
from ._ilqg import solve
from ._options import SolverOptions
from ._problem import Problem
from ._result import Result
from .validation import as_float_array, check_int, check_real

__all__ = ["receding_horizon_step"]


def receding_horizon_step(problem: Problem, x, previous: Optional[Result] = None, *,
                          steps: int = 1, options: Optional[SolverOptions] = None,
                          max_iter: Optional[int] = None,
                          time_limit: Optional[float] = None) -> Result:
    """Re-plan from the measured state ``x``, warm-started from the previous plan.

    The previous plan is shifted ``steps`` ahead (U and K drop their first rows and repeat
    the last), and the shifted closed-loop policy ``u_t = clip(U_t + K_t (x_t − X_t))`` is
    rolled out on the problem's model from ``x``; its controls are the initial guess of
    :func:`ilqg_ld.solve`. This uses the feedback gains to absorb the deviation between the
    predicted and measured state, which is a better warm start than the shifted U alone.

    Parameters
    ----------
    problem : Problem
        The planning problem (its horizon is kept fixed).
    x : array_like, shape (n_x,)
        Measured current state.
    previous : Result, optional
        The last plan, whose ``X[0]`` was the state ``steps`` control steps ago. Without it
        the solve starts from U = 0 (clipped into the bounds).
    steps : int, default=1
        Control steps executed since ``previous`` was planned, in [0, T].
    options : SolverOptions, optional
        Default ``SolverOptions(warn=False)``: budget-limited MPC solves are expected to stop
        early, so no ConvergenceWarning by default.
    max_iter : int, optional
        Iteration budget (overrides ``options.max_iter``).
    time_limit : float, optional
        Wall-time budget [s] (overrides ``options.time_limit``).

    Returns
    -------
    Result
        The new plan; ``result.policy(x, 0)`` is the control to apply now.
        ``metadata["warm_start"]`` says which warm start was used.
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be an ilqg_ld.Problem, got {type(problem).__name__}")
    x = as_float_array(x, "x", shape=(problem.n_x,))
    opts = SolverOptions(warn=False) if options is None else options
    if not isinstance(opts, SolverOptions):
        raise TypeError(f"options must be an ilqg_ld.SolverOptions or None, got {type(opts).__name__}")
    changes = {}
    if max_iter is not None:
        changes["max_iter"] = check_int(max_iter, "max_iter", low=1)
    if time_limit is not None:
        changes["time_limit"] = check_real(time_limit, "time_limit", low=0.0, low_open=True)
    if changes:
        opts = opts.replace(**changes)
    T, n, m = problem.horizon, problem.n_x, problem.n_u
    if previous is None:
        U0 = np.clip(np.zeros((T, m)), problem.u_min, problem.u_max)
        how = "zeros"
    else:
        if not isinstance(previous, Result):
            raise TypeError(f"previous must be an ilqg_ld.Result or None, got "
                            f"{type(previous).__name__}")
        if previous.U.shape != (T, m) or previous.X.shape != (T + 1, n):
            raise ValueError(f"previous must be a plan for this problem: U of shape {(T, m)}, "
                             f"got {previous.U.shape}")
        sh = previous.shifted(check_int(steps, "steps", low=0, high=T))
        with np.errstate(all="ignore"):
            Xc, Uc, Cc = closed_loop_rollouts(problem, x, np.asarray(sh.X), np.asarray(sh.U),
                                              np.zeros((T, m)), np.ascontiguousarray(sh.K),
                                              np.ones(1))
        if finite_rows(Xc, Cc, opts.divergence_limit)[0]:
            U0, how = Uc[0], "shifted closed-loop policy"
        else:
            U0, how = np.asarray(sh.U), "shifted controls"
    res = solve(problem, x, U0, options=opts)
    meta = dict(res.metadata)
    meta["warm_start"] = how
    return dataclasses.replace(res, metadata=meta)
