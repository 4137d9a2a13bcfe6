"""Compiled local linear fits of :class:`ilqg_ld.LWR` (numba): values and exact Jacobians.

A query batch is answered in two steps:

1. **Support.** One matrix product S = Q~ X~' of the scaled queries and the
   scaled stored inputs (x~ sqrt(diag D), BLAS) gives every squared distance
   q_ti = |x_i|^2 + |x_t|^2 - 2 S_ti at once; the pairs with q_ti below the
   support radius (plus a rounding margin) are the candidates
   (:func:`candidates`, compressed rows, stored samples in ascending order).
2. **Fits** (``prange`` over the batch): each query recomputes the exact
   q_ti = sum_j D_j (x_ij - x_tj)^2 of its candidates (so the support and the
   weights do not depend on the rounding of step 1), gathers its neighbourhood
   into dense matrices and forms the normal equations of the local linear model
   [1, d] with the relative ridge on the slopes, the residuals and the Jacobian
   sums of the module notes of ``_lwr.py`` by matrix products (BLAS), and solves
   for beta and v = A^-1 e_1 by Cholesky.

The formulas are those of the NumPy path of ``_lwr.py`` (which serves the
quadratic model and the variances). Inputs are normalised (x~ = x / x_scale)
by the caller; the Jacobian is returned in normalised units.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

# a query batch pays the threads' start-up once every thread gets this much work
PARALLEL_MIN_WORK = 200_000  # (query, neighbour) pairs
# relative rounding margin of the support test of step 1 (the exact test follows)
_MARGIN = 1e-9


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


@njit(cache=True)
def candidates(S, nx2, nq2, r2):
    """Compressed rows (indptr (B + 1,), indices) of the pairs with q_ti < r2 (+ margin).

    S (B, n) = Q~ X~' of the scaled queries and stored inputs, nx2 (n,) and nq2
    (B,) their squared norms. The test q_ti = nx2_i + nq2_t - 2 S_ti <
    r2 + m (nx2_i + nq2_t + 1), with the relative margin m = ``_MARGIN``, covers
    the rounding of that difference.
    """
    B, n = S.shape
    a = nx2 * (1.0 - _MARGIN)
    buf = np.empty(n + 1, dtype=np.int64)
    rows = []
    indptr = np.zeros(B + 1, dtype=np.int64)
    for t in range(B):
        rhs = r2 + _MARGIN - nq2[t] * (1.0 - _MARGIN)
        k = 0
        for i in range(n):  # branch-free compaction
            buf[k] = i
            k += a[i] - 2.0 * S[t, i] < rhs
        rows.append(buf[:k].copy())
        indptr[t + 1] = indptr[t] + k
    indices = np.empty(indptr[B], dtype=np.int64)
    for t in range(B):
        indices[indptr[t]:indptr[t + 1]] = rows[t]
    return indptr, indices


@njit(cache=True, error_model="numpy")
def _one(t, Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, cand, F, J, info):
    N = Xn.shape[1]
    K = Y.shape[1]
    p = N + 1
    nc = cand.shape[0]
    idx = np.empty(nc, dtype=np.int64)
    qs = np.empty(nc)
    m = 0
    qmin = np.inf
    for a in range(nc):
        i = cand[a]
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
        Z = np.empty((m, p))  # rows z_a = [1, d_a]
        Zw = np.empty((m, p))  # rows w_a z_a
        Yn = np.empty((m, K))
        for a in range(m):
            i = idx[a]
            wa = w[a]
            Z[a, 0] = 1.0
            Zw[a, 0] = wa
            for j in range(N):
                dj = Xn[i, j] - Xq[t, j]
                Z[a, j + 1] = dj
                Zw[a, j + 1] = wa * dj
            for c in range(K):
                Yn[a, c] = Y[i, c]
        A = np.dot(Zw.T, Z)
        b = np.dot(Zw.T, Yn)
        for r in range(p):
            for c in range(K):
                beta[r, c] = b[r, c]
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
    # exact: sum_i dw_i [(v'z_i) r_i - lam (v'I'beta)] D d_i - (sum_i w_i r_i) v_lin
    #        + (sum_i w_i v'z_i) beta_lin  (see _lwr.py)
    cterm = np.zeros(K)
    for c in range(K):
        for r in range(1, p):
            cterm[c] += lam * beta[r, c] * beta[r, K]
    ZB = np.dot(Z, beta)  # (m, K + 1): fitted values and v'z_a
    gT = np.empty((K, m))
    Gd = np.empty((m, N))
    sr = np.zeros(K)
    svz = 0.0
    for a in range(m):
        vz = ZB[a, K]
        svz += w[a] * vz
        for c in range(K):
            res = Yn[a, c] - ZB[a, c]
            sr[c] += w[a] * res
            gT[c, a] = vz * res - cterm[c]
        for j in range(N):
            Gd[a, j] = dw[a] * D[j] * Z[a, j + 1]
    Jt = np.dot(gT, Gd)
    for c in range(K):
        for j in range(N):
            J[t, c, j] = Jt[c, j] - sr[c] * beta[j + 1, K] + svz * beta[j + 1, c]


@njit(cache=True, error_model="numpy", parallel=True)
def local_linear(Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, indptr,
                 indices, F, J, info):
    """Local linear LWR at every row of Xq (B, N), in parallel over rows.

    Xn (n, N) stored normalised inputs, Y (n, K) targets, rec (n,) recency
    weights, D (N,) metric diagonal, r2 the squared support radius in q, gauss
    (Gaussian, else tricube), lam the relative ridge, min_eff the smallest
    n_eff, jac / exact what to compute, gcoef (N + 1, K) the global fallback,
    (indptr, indices) the candidate samples of each row (:func:`candidates`).
    Writes F (B, K), J (B, K, N) (normalised units) and info (B, 3) =
    (n_eff, fallback flag, (A^-1)_00).
    """
    for t in prange(Xq.shape[0]):
        _one(t, Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef,
             indices[indptr[t]:indptr[t + 1]], F, J, info)


@njit(cache=True, error_model="numpy")
def local_linear_serial(Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, indptr,
                        indices, F, J, info):
    """:func:`local_linear` on one thread (small batches)."""
    for t in range(Xq.shape[0]):
        _one(t, Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef,
             indices[indptr[t]:indptr[t + 1]], F, J, info)
