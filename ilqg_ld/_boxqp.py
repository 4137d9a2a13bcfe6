"""Projected-Newton box-QP (Tassa, Mansard & Todorov 2014; Tassa's ``boxQP.m``).

Minimises ``½ xᵀHx + gᵀx`` subject to ``lo ≤ x ≤ hi``. The kernel is compiled with numba
because it runs once per time step inside the backward pass; :func:`box_qp` is the checked
Python entry point (used by tests and by anyone who wants the QP alone).
"""
from __future__ import annotations

import enum
from typing import NamedTuple

import numpy as np
from numba import njit

from .validation import as_float_array

__all__ = ["QPStatus", "BoxQPResult", "box_qp"]


class QPStatus(enum.IntEnum):
    """Box-QP outcome codes (Tassa's ``boxQP.m`` numbering); values < 1 are failures."""

    NOT_POSITIVE_DEFINITE = -1
    NO_DESCENT = 0
    MAX_ITER = 1
    LINE_SEARCH_FAILED = 2
    SMALL_IMPROVEMENT = 4
    SMALL_GRADIENT = 5
    ALL_CLAMPED = 6


# The small helpers are inlined at numba-IR level: as separate calls they cost more
# than their arithmetic (m is 2-6).
@njit(cache=True, error_model="numpy", inline="always")
def chol_sub(H, free, L):
    """Cholesky factor of ``H[free][:, free]`` into ``L[:nf, :nf]`` (lower). False if not PD."""
    n = H.shape[0]
    nf = 0
    for i in range(n):
        if free[i]:
            nf += 1
    if nf == n:
        return _chol_full(H, L, n)
    idx = np.empty(n, dtype=np.int64)
    nf = 0
    for i in range(n):
        if free[i]:
            idx[nf] = i
            nf += 1
    for j in range(nf):
        s = H[idx[j], idx[j]]
        for q in range(j):
            s -= L[j, q] * L[j, q]
        if not (s > 0.0) or not np.isfinite(s):
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, nf):
            s = H[idx[i], idx[j]]
            for q in range(j):
                s -= L[i, q] * L[j, q]
            L[i, j] = s / d
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _chol_full(H, L, n):
    for j in range(n):
        s = H[j, j]
        for q in range(j):
            s -= L[j, q] * L[j, q]
        if not (s > 0.0) or not np.isfinite(s):
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = H[i, j]
            for q in range(j):
                s -= L[i, q] * L[j, q]
            L[i, j] = s / d
    return True


@njit(cache=True, error_model="numpy", inline="always")
def chol_solve(L, nf, b, out):
    """Solve ``L Lᵀ out = b`` for the leading ``nf`` entries."""
    for i in range(nf):
        s = b[i]
        for q in range(i):
            s -= L[i, q] * out[q]
        out[i] = s / L[i, i]
    for i in range(nf - 1, -1, -1):
        s = out[i]
        for q in range(i + 1, nf):
            s -= L[q, i] * out[q]
        out[i] = s / L[i, i]


@njit(cache=True, error_model="numpy", inline="always")
def _qp_value(H, g, x):
    n = g.size
    v = 0.0
    for i in range(n):
        hx = 0.0
        for j in range(n):
            hx += H[i, j] * x[j]
        v += x[i] * (g[i] + 0.5 * hx)
    return v


@njit(cache=True, error_model="numpy")
def box_qp_core(H, g, lo, hi, x0, max_iter, min_grad, min_rel_improve, step_dec, min_step,
                armijo, x, free, L, work, bwork, count):
    """Projected-Newton box-QP kernel. Writes ``x``, ``free`` and ``L``; returns the status code.

    ``count`` (1,) float: the number of projected-Newton iterations run is added to
    ``count[0]`` (the gradient evaluations, the final stationarity check included).

    ``L[:nf, :nf]`` is the Cholesky factor of ``H[free][:, free]`` for the returned free set
    (``nf = free.sum()``), unless the status is ALL_CLAMPED (then ``free`` is all False).
    ``work`` (5, n) float and ``bwork`` (2, n) bool are scratch space, preallocated by the
    caller because this runs once per time step.
    """
    n = g.size
    clamped = bwork[0]
    old_clamped = bwork[1]
    grad = work[0]
    rhs = work[1]
    sol = work[2]
    search = work[3]
    xc = work[4]
    for i in range(n):
        x[i] = min(max(x0[i], lo[i]), hi[i])
        free[i] = True
        clamped[i] = False
    value = _qp_value(H, g, x)
    old_value = 0.0
    result = 1  # MAX_ITER unless another stop fires
    for it in range(max_iter):
        if it > 0 and (old_value - value) < min_rel_improve * abs(old_value):
            result = 4
            break
        count[0] += 1.0
        old_value = value
        for i in range(n):
            s = g[i]
            for j in range(n):
                s += H[i, j] * x[j]
            grad[i] = s
        n_clamped = 0
        changed = it == 0
        for i in range(n):
            old_clamped[i] = clamped[i]
            c = (x[i] == lo[i] and grad[i] > 0.0) or (x[i] == hi[i] and grad[i] < 0.0)
            clamped[i] = c
            free[i] = not c
            if c:
                n_clamped += 1
            if c != old_clamped[i]:
                changed = True
        if n_clamped == n:
            result = 6
            break
        if changed:
            if not chol_sub(H, free, L):
                result = -1
                break
        gn = 0.0
        for i in range(n):
            if free[i]:
                gn += grad[i] * grad[i]
        if np.sqrt(gn) < min_grad:
            result = 5
            break
        # Newton step on the free set, holding clamped components fixed
        nf = 0
        for i in range(n):
            if free[i]:
                s = g[i]
                for j in range(n):
                    if clamped[j]:
                        s += H[i, j] * x[j]
                rhs[nf] = s
                nf += 1
        chol_solve(L, nf, rhs, sol)
        q = 0
        sdotg = 0.0
        for i in range(n):
            if free[i]:
                search[i] = -sol[q] - x[i]
                q += 1
            else:
                search[i] = 0.0
            sdotg += search[i] * grad[i]
        if sdotg >= 0.0:
            result = 0
            break
        # projected Armijo backtracking
        step = 1.0
        for i in range(n):
            xc[i] = min(max(x[i] + step * search[i], lo[i]), hi[i])
        vc = _qp_value(H, g, xc)
        failed = False
        while (vc - value) / (step * sdotg) < armijo:
            step *= step_dec
            for i in range(n):
                xc[i] = min(max(x[i] + step * search[i], lo[i]), hi[i])
            vc = _qp_value(H, g, xc)
            if step < min_step:
                failed = True
                break
        for i in range(n):
            x[i] = xc[i]
        value = vc
        if failed:
            result = 2
            break
    if result == 6:
        for i in range(n):
            free[i] = False
    return result


class BoxQPResult(NamedTuple):
    """Result of :func:`box_qp`."""

    x: np.ndarray          #: (n,) minimiser
    status: QPStatus       #: why it stopped
    free: np.ndarray       #: (n,) bool, components not clamped at a bound
    factor: np.ndarray     #: (n_free, n_free) lower Cholesky factor of H[free][:, free]


def box_qp(H, g, lo, hi, x0=None, *, max_iter=100, min_grad=1e-8, min_rel_improve=1e-8,
           step_dec=0.6, min_step=1e-22, armijo=0.1) -> BoxQPResult:
    """Minimise ``½ xᵀHx + gᵀx`` subject to ``lo ≤ x ≤ hi`` by projected Newton.

    Parameters
    ----------
    H : array_like, shape (n, n)
        Symmetric Hessian (positive definite on the free subspace).
    g : array_like, shape (n,)
    lo, hi : array_like, shape (n,)
        Bounds, ``lo ≤ hi``; ±inf allowed.
    x0 : array_like, shape (n,), optional
        Warm start (clamped into the box). Default: midpoint of finite bounds, 0 elsewhere.
    max_iter, min_grad, min_rel_improve, step_dec, min_step, armijo
        Algorithm constants (defaults from Tassa's ``boxQP.m``).

    Returns
    -------
    BoxQPResult
    """
    H = as_float_array(H, "H", ndim=2)
    n = H.shape[0]
    if H.shape != (n, n):
        raise ValueError(f"H must be square, got shape {H.shape}")
    g = as_float_array(g, "g", shape=(n,))
    lo = as_float_array(lo, "lo", shape=(n,), finite=False)
    hi = as_float_array(hi, "hi", shape=(n,), finite=False)
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
        raise ValueError("lo and hi must not contain NaN")
    if np.any(lo > hi):
        raise ValueError("lo must be <= hi elementwise")
    if x0 is None:
        with np.errstate(invalid="ignore"):
            x0 = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    x0 = as_float_array(x0, "x0", shape=(n,))
    x = np.empty(n)
    free = np.empty(n, dtype=np.bool_)
    L = np.zeros((n, n))
    code = box_qp_core(H, g, lo, hi, x0, int(max_iter), float(min_grad), float(min_rel_improve),
                       float(step_dec), float(min_step), float(armijo), x, free, L,
                       np.empty((5, n)), np.empty((2, n), dtype=np.bool_), np.zeros(1))
    nf = int(free.sum())
    return BoxQPResult(x, QPStatus(code), free, np.tril(L[:nf, :nf]))
