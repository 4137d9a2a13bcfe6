"""Compiled local linear fits of :class:`ilqg_ld.LWR` (numba): values and exact Jacobians.

One query per loop iteration (``prange`` over the batch): a brute-force scan of
the stored samples for the kernel's support, the shifted kernel weights, the
normal equations of the local linear model [1, d] with the relative ridge on
the slopes, a Cholesky solve for beta and v = A^-1 e_1, and the Jacobian of
the module notes of ``_lwr.py`` (the same formula as its NumPy path, which
serves the quadratic model and the variances). Inputs are normalised
(x~ = x / x_scale) by the caller; the Jacobian is returned in normalised units.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

# a query batch pays the threads' start-up once every thread gets this much work
PARALLEL_MIN_WORK = 200_000  # queries x stored samples


@njit(cache=True, error_model="numpy")
def _cholesky_solve(A, rhs):
    """Solve A x = rhs (p x p SPD, p x r) in place by Cholesky; False if not SPD."""
    p = A.shape[0]
    L = np.zeros((p, p))
    for j in range(p):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 1e-300:
            return False
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, p):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    r = rhs.shape[1]
    for c in range(r):
        for i in range(p):
            t = rhs[i, c]
            for k in range(i):
                t -= L[i, k] * rhs[k, c]
            rhs[i, c] = t / L[i, i]
        for i in range(p - 1, -1, -1):
            t = rhs[i, c]
            for k in range(i + 1, p):
                t -= L[k, i] * rhs[k, c]
            rhs[i, c] = t / L[i, i]
    return True


@njit(cache=True, error_model="numpy")
def _one(t, Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, F, J, info):
    n, N = Xn.shape
    K = Y.shape[1]
    p = N + 1
    idx = np.empty(n, dtype=np.int64)
    qs = np.empty(n)
    m = 0
    qmin = np.inf
    for i in range(n):
        q = 0.0
        for j in range(N):
            dj = Xn[i, j] - Xq[t, j]
            q += D[j] * dj * dj
            if q >= r2:
                break
        if q < r2:
            idx[m] = i
            qs[m] = q
            m += 1
            if q < qmin:
                qmin = q
    w = np.empty(m)
    dw = np.empty(m)  # -2 K'(q) (shifted like K)
    sw = 0.0
    sw2 = 0.0
    for a in range(m):
        q = qs[a]
        if gauss:
            k = np.exp(-0.5 * (q - qmin))
            dk = k
        else:
            u = np.sqrt(q)
            s = 1.0 - u * u * u
            k = s * s * s
            dk = 9.0 * u * s * s
        w[a] = k * rec[idx[a]]
        dw[a] = dk * rec[idx[a]]
        sw += w[a]
        sw2 += w[a] * w[a]
    n_eff = sw * sw / sw2 if sw2 > 0.0 else 0.0
    info[t, 0] = n_eff
    ok = sw > 0.0 and n_eff >= min_eff
    beta = np.zeros((p, K + 1))
    if ok:
        A = np.zeros((p, p))
        z = np.empty(p)
        z[0] = 1.0
        for a in range(m):
            i = idx[a]
            for j in range(N):
                z[j + 1] = Xn[i, j] - Xq[t, j]
            wa = w[a]
            for r in range(p):
                wz = wa * z[r]
                for c in range(r + 1):
                    A[r, c] += wz * z[c]
                for c in range(K):
                    beta[r, c] += wz * Y[i, c]
        for r in range(p):
            for c in range(r):
                A[c, r] = A[r, c]
        for r in range(1, p):
            A[r, r] += lam * sw
        beta[0, K] = 1.0
        ok = _cholesky_solve(A, beta)
    info[t, 1] = 0.0 if ok else 1.0
    info[t, 2] = beta[0, K] if ok else 0.0
    if not ok:  # the global ridge-linear fallback
        for c in range(K):
            s = gcoef[0, c]
            for j in range(N):
                s += gcoef[j + 1, c] * Xq[t, j]
            F[t, c] = s
            if jac:
                for j in range(N):
                    J[t, c, j] = gcoef[j + 1, c]
        return
    for c in range(K):
        F[t, c] = beta[0, c]
    if not jac:
        return
    if not exact:
        for c in range(K):
            for j in range(N):
                J[t, c, j] = beta[j + 1, c]
        return
    # exact: sum_i dw_i [(v'z_i) r_i - lam (v'I'beta)] - (sum_i w_i r_i) v_lin
    #        + (sum_i w_i v'z_i) beta_lin  (see _lwr.py)
    cterm = np.zeros(K)
    for c in range(K):
        for r in range(1, p):
            cterm[c] += lam * beta[r, c] * beta[r, K]
    Jt = np.zeros((K, N))
    sr = np.zeros(K)
    svz = 0.0
    d = np.empty(N)
    res = np.empty(K)
    for a in range(m):
        i = idx[a]
        vz = beta[0, K]
        for j in range(N):
            d[j] = Xn[i, j] - Xq[t, j]
            vz += beta[j + 1, K] * d[j]
        for c in range(K):
            yhat = beta[0, c]
            for j in range(N):
                yhat += beta[j + 1, c] * d[j]
            res[c] = Y[i, c] - yhat
            sr[c] += w[a] * res[c]
        svz += w[a] * vz
        for c in range(K):
            g = vz * res[c] - cterm[c]
            for j in range(N):
                Jt[c, j] += g * dw[a] * D[j] * d[j]
    for c in range(K):
        for j in range(N):
            J[t, c, j] = Jt[c, j] - sr[c] * beta[j + 1, K] + svz * beta[j + 1, c]


@njit(cache=True, error_model="numpy", parallel=True)
def local_linear(Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, F, J, info):
    """Local linear LWR at every row of Xq (B, N), in parallel over rows.

    Xn (n, N) stored normalised inputs, Y (n, K) targets, rec (n,) recency
    weights, D (N,) metric diagonal, r2 the squared support radius in q, gauss
    (Gaussian, else tricube), lam the relative ridge, min_eff the smallest
    n_eff, jac / exact what to compute, gcoef (N + 1, K) the global fallback.
    Writes F (B, K), J (B, K, N) (normalised units) and info (B, 3) =
    (n_eff, fallback flag, (A^-1)_00).
    """
    for t in prange(Xq.shape[0]):
        _one(t, Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, F, J, info)


@njit(cache=True, error_model="numpy")
def local_linear_serial(Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, F, J,
                        info):
    """:func:`local_linear` on one thread (small batches)."""
    for t in range(Xq.shape[0]):
        _one(t, Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, F, J, info)
