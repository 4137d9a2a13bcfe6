"""Batched closed-loop rollouts for the line search (Tassa, Erez & Todorov 2012).

All step sizes α advance together: the T time steps are sequential, but each step
processes an (n_alpha, n_x) array, so the NumPy path makes T dynamics calls per line search
whatever the number of α. A problem with a fused ``rollout`` hook (casadi, learned models)
does the whole search in one call.
"""
from __future__ import annotations

import numpy as np

__all__ = ["closed_loop_rollouts", "finite_rows"]


def _numpy_rollouts(problem, x0, Xbar, Ubar, k, K, alphas):
    T, n, m = problem.horizon, problem.n_x, problem.n_u
    na = alphas.size
    Xc = np.empty((na, T + 1, n))
    Uc = np.empty((na, T, m))
    Xc[:, 0] = x0
    clip = problem.bounded
    for t in range(T):
        u = Ubar[t] + alphas[:, None] * k[t] + (Xc[:, t] - Xbar[t]) @ K[t].T
        if clip:
            u = np.clip(u, problem.u_min, problem.u_max)
        Uc[:, t] = u
        Xc[:, t + 1] = problem.step(Xc[:, t], u, np.full(na, t), _check=(t == 0))
    return Xc, Uc


def closed_loop_rollouts(problem, x0, Xbar, Ubar, k, K, alphas):
    """Roll out ``u_t = clip(Ubar_t + α k_t + K_t (x_t − Xbar_t))`` for every α.

    Parameters
    ----------
    problem : Problem
    x0 : ndarray, shape (n_x,)
    Xbar : ndarray, shape (T+1, n_x)
    Ubar : ndarray, shape (T, n_u)
    k : ndarray, shape (T, n_u)
    K : ndarray, shape (T, n_u, n_x)
    alphas : ndarray, shape (n_alpha,)

    Returns
    -------
    X : ndarray, shape (n_alpha, T+1, n_x)
    U : ndarray, shape (n_alpha, T, n_u)
    cost_per_step : ndarray, shape (n_alpha, T+1)
        Non-finite entries where a rollout diverged.

    Notes
    -----
    Divergent candidates are expected; callers run this under ``np.errstate(all="ignore")``.
    """
    T, n, m = problem.horizon, problem.n_x, problem.n_u
    na = alphas.size
    if problem.rollout is not None:
        out = problem.rollout(x0, Xbar, Ubar, k, K, alphas)
        if len(out) not in (2, 3):
            raise ValueError(f"rollout must return (X, U) or (X, U, cost_per_step), got "
                             f"{len(out)} values")
        Xc = np.asarray(out[0], dtype=np.float64)
        Uc = np.asarray(out[1], dtype=np.float64)
        if Xc.shape != (na, T + 1, n) or Uc.shape != (na, T, m):
            raise ValueError(f"rollout must return X of shape {(na, T + 1, n)} and U of shape "
                             f"{(na, T, m)}, got {Xc.shape} and {Uc.shape}")
        if len(out) == 3:
            C = np.asarray(out[2], dtype=np.float64)
            if C.shape != (na, T + 1):
                raise ValueError(f"rollout must return cost_per_step of shape {(na, T + 1)}, "
                                 f"got {C.shape}")
            return Xc, Uc, C
    else:
        Xc, Uc = _numpy_rollouts(problem, x0, Xbar, Ubar, k, K, alphas)
    return Xc, Uc, problem.cost_per_step(Xc, Uc)


def finite_rows(X, C, limit, J=None):
    """Boolean (n_alpha,): rollout finite, costs finite and every |x| <= limit.

    ``J`` (n_alpha,), the row sums of ``C``, may be passed when already computed.
    """
    # NaN propagates through max/min/sum and fails the comparisons; no |X| temporary
    J = C.sum(axis=1) if J is None else J
    return (np.isfinite(J) & (X.max(axis=(1, 2)) <= limit)
            & (X.min(axis=(1, 2)) >= -limit))
