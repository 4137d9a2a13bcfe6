"""Batched finite-difference derivatives over a whole trajectory.

Each function evaluates the user's vectorised callable **once** on a stacked batch of
perturbed points of shape (n_points, T, ·), so the cost is one Python call per quantity and
iteration whatever the horizon (a project choice: Python call overhead, not arithmetic,
dominates at these sizes).

Step sizes are relative, ``h = eps**(1/3) * max(1, |z|)`` for first derivatives (central
differences, error O(h²) ≈ 1e-10 relative) and ``eps**(1/4) * max(1, |z|)`` for the second
derivatives of the costs.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Derivatives", "fd_dynamics_jacobians", "fd_cost_derivatives", "fd_final_derivatives"]

_EPS = np.finfo(np.float64).eps
_H1 = _EPS ** (1.0 / 3.0)
_H2 = _EPS ** (1.0 / 4.0)


class Derivatives(NamedTuple):
    """Dynamics Jacobians and cost derivatives along a trajectory (time-first)."""

    A: np.ndarray      #: (T, n_x, n_x) ∂x_{t+1}/∂x_t
    B: np.ndarray      #: (T, n_x, n_u) ∂x_{t+1}/∂u_t
    lx: np.ndarray     #: (T, n_x)
    lu: np.ndarray     #: (T, n_u)
    lxx: np.ndarray    #: (T, n_x, n_x)
    lux: np.ndarray    #: (T, n_u, n_x)
    luu: np.ndarray    #: (T, n_u, n_u)
    lfx: np.ndarray    #: (n_x,)
    lfxx: np.ndarray   #: (n_x, n_x)


def _steps(Z: np.ndarray, rel: float) -> np.ndarray:
    h = rel * np.maximum(1.0, np.abs(Z))
    # make z + h exactly representable so (z + h) - z == h (Numerical Recipes trick)
    return (Z + h) - Z


def fd_dynamics_jacobians(dynamics, X, U, n_x: int):
    """Central-difference Jacobians of ``dynamics`` at every time step, in one call.

    Parameters
    ----------
    dynamics : callable
        ``dynamics(X, U, t) -> X_next`` vectorised over leading axes.
    X : ndarray, shape (T, n_x)
        States x_0..x_{T-1}.
    U : ndarray, shape (T, n_u)
    n_x : int

    Returns
    -------
    A : ndarray, shape (T, n_x, n_x)
    B : ndarray, shape (T, n_x, n_u)
    """
    T = X.shape[0]
    Z = np.concatenate([X, U], axis=1)                       # (T, d)
    d = Z.shape[1]
    h = _steps(Z, _H1)                                       # (T, d)
    eye = np.eye(d)
    P = np.concatenate([Z[None] + h.T[:, :, None] * eye[:, None, :],
                        Z[None] - h.T[:, :, None] * eye[:, None, :]])   # (2d, T, d)
    t = np.arange(T)
    out = np.asarray(dynamics(P[..., :n_x], P[..., n_x:], t), dtype=np.float64)
    if out.shape != (2 * d, T, n_x):
        raise ValueError(f"dynamics returned shape {out.shape} for a batch of shape {(2 * d, T)}; "
                         f"expected {(2 * d, T, n_x)} (it must be vectorised over leading axes)")
    J = (out[:d] - out[d:]) / (2.0 * h.T[:, :, None])        # (d, T, n_x)
    J = np.transpose(J, (1, 2, 0))                           # (T, n_x, d)
    return np.ascontiguousarray(J[:, :, :n_x]), np.ascontiguousarray(J[:, :, n_x:])


def _fd_grad_hess(fun, Z):
    """Gradient (T, d) and Hessian (T, d, d) of a scalar ``fun(Z_batch) -> (P, T)``."""
    T, d = Z.shape
    h1 = _steps(Z, _H1)
    h2 = _steps(Z, _H2)
    eye = np.eye(d)
    pts = [Z[None]]
    pts.append(Z[None] + h1.T[:, :, None] * eye[:, None, :])
    pts.append(Z[None] - h1.T[:, :, None] * eye[:, None, :])
    pts.append(Z[None] + h2.T[:, :, None] * eye[:, None, :])
    pts.append(Z[None] - h2.T[:, :, None] * eye[:, None, :])
    iu, ju = np.triu_indices(d, 1)
    npair = iu.size
    if npair:
        ei = h2.T[iu][:, :, None] * eye[iu][:, None, :]     # (npair, T, d)
        ej = h2.T[ju][:, :, None] * eye[ju][:, None, :]
        pts += [Z[None] + ei + ej, Z[None] + ei - ej, Z[None] - ei + ej, Z[None] - ei - ej]
    P = np.concatenate(pts)
    f = fun(P)                                               # (n_pts, T)
    f0 = f[0]
    o = 1
    fp1, fm1 = f[o:o + d], f[o + d:o + 2 * d]
    o += 2 * d
    fp2, fm2 = f[o:o + d], f[o + d:o + 2 * d]
    o += 2 * d
    grad = ((fp1 - fm1) / (2.0 * h1.T)).T                    # (T, d)
    H = np.empty((T, d, d))
    diag = (fp2 - 2.0 * f0[None] + fm2) / (h2.T ** 2)        # (d, T)
    H[:, np.arange(d), np.arange(d)] = diag.T
    if npair:
        fpp, fpm = f[o:o + npair], f[o + npair:o + 2 * npair]
        fmp, fmm = f[o + 2 * npair:o + 3 * npair], f[o + 3 * npair:o + 4 * npair]
        off = (fpp - fpm - fmp + fmm) / (4.0 * h2.T[iu] * h2.T[ju])   # (npair, T)
        H[:, iu, ju] = off.T
        H[:, ju, iu] = off.T
    return grad, H


def fd_cost_derivatives(running_cost, X, U, n_x: int):
    """Finite-difference gradients and Hessians of the running cost at every step.

    Parameters
    ----------
    running_cost : callable
        ``running_cost(X, U, t) -> (...)`` vectorised.
    X : ndarray, shape (T, n_x)
    U : ndarray, shape (T, n_u)

    Returns
    -------
    lx (T, n_x), lu (T, n_u), lxx (T, n_x, n_x), lux (T, n_u, n_x), luu (T, n_u, n_u)
    """
    T = X.shape[0]
    t = np.arange(T)

    def fun(P):
        out = np.asarray(running_cost(P[..., :n_x], P[..., n_x:], t), dtype=np.float64)
        if out.shape != P.shape[:-1]:
            raise ValueError(f"running_cost returned shape {out.shape} for a batch of shape "
                             f"{P.shape[:-1]}; expected {P.shape[:-1]}")
        return out

    g, H = _fd_grad_hess(fun, np.concatenate([X, U], axis=1))
    return (np.ascontiguousarray(g[:, :n_x]), np.ascontiguousarray(g[:, n_x:]),
            np.ascontiguousarray(H[:, :n_x, :n_x]), np.ascontiguousarray(H[:, n_x:, :n_x]),
            np.ascontiguousarray(H[:, n_x:, n_x:]))


def fd_final_derivatives(final_cost, x):
    """Finite-difference gradient (n_x,) and Hessian (n_x, n_x) of ``final_cost`` at ``x``."""

    def fun(P):
        out = np.asarray(final_cost(P), dtype=np.float64)
        if out.shape != P.shape[:-1]:
            raise ValueError(f"final_cost returned shape {out.shape} for a batch of shape "
                             f"{P.shape[:-1]}; expected {P.shape[:-1]}")
        return out

    g, H = _fd_grad_hess(fun, x[None, :])
    return g[0], H[0]
