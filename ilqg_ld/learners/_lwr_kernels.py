"""Compiled local linear fits of :class:`ilqg_ld.LWR` (numba): values and exact Jacobians.

A query batch is answered in two steps:

1. **Support** (:func:`candidates`). With the scaled inputs x^ = x~ sqrt(diag D),
   q_ti = |x^_i|^2 + |x^_t|^2 - 2 x^_t . x^_i for every query t and stored
   sample i, by one vectorised pass over the stored samples per query; the pairs
   with q_ti below the support radius (plus a rounding margin) are the candidates
   (compressed rows, stored samples in ascending order).
2. **Fits** (``prange`` over the batch). Each query recomputes the exact
   q_ti = sum_j D_j (x~_ij - x~_tj)^2 of its candidates (so the support and the
   weights do not depend on the rounding of step 1), gathers its neighbourhood
   by columns, forms the normal equations of the local linear model [1, d] with
   the relative ridge on the slopes, the residuals and the Jacobian sums of the
   module notes of ``_lwr.py`` as dot products over the neighbourhood
   (contiguous, so the compiler vectorises them), and solves for beta and
   v = A^-1 e_1 by Cholesky.

No BLAS call is made: a threaded BLAS on a busy machine can cost more than the
products themselves. The formulas are those of the NumPy path of ``_lwr.py``
(which serves the quadratic model and the variances). Inputs are normalised
(x~ = x / x_scale) by the caller; the Jacobian is returned in normalised units.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

# a query batch pays the threads' start-up once every thread gets this much work
PARALLEL_MIN_WORK = 50_000  # (query, stored sample) pairs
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
def _candidate_row(t, Qs, XsT, a, r2, out):
    """Candidates of query t written to ``out`` (n,); their number."""
    N = Qs.shape[1]
    n = XsT.shape[1]
    nq2 = 0.0
    for j in range(N):
        nq2 += Qs[t, j] * Qs[t, j]
    rhs = r2 + _MARGIN - nq2 * (1.0 - _MARGIN)
    s = np.zeros(n)
    for j in range(N):
        qj = 2.0 * Qs[t, j]
        for i in range(n):
            s[i] += qj * XsT[j, i]
    k = 0
    for i in range(n):  # branch-free compaction
        out[k] = i
        k += a[i] - s[i] < rhs
    return k


@njit(cache=True, parallel=True)
def candidates(Qs, XsT, nx2, r2):
    """Compressed rows (indptr (B + 1,), indices) of the pairs with q_ti < r2 (+ margin).

    Qs (B, N) scaled queries, XsT (N, n) the scaled stored inputs (transposed),
    nx2 (n,) their squared norms. The test q_ti = nx2_i + |Qs_t|^2 - 2 Qs_t . x_i
    < r2 + m (nx2_i + |Qs_t|^2 + 1), with the relative margin m = ``_MARGIN``,
    covers the rounding of that difference; stored samples in ascending order.
    In parallel over the queries (:func:`candidates_serial` on one thread).
    """
    rows, counts, a = _buffers(Qs, XsT, nx2)
    for t in prange(Qs.shape[0]):
        counts[t] = _candidate_row(t, Qs, XsT, a, r2, rows[t])
    return _compress(rows, counts)


@njit(cache=True)
def candidates_serial(Qs, XsT, nx2, r2):
    """:func:`candidates` on one thread (small batches)."""
    rows, counts, a = _buffers(Qs, XsT, nx2)
    for t in range(Qs.shape[0]):
        counts[t] = _candidate_row(t, Qs, XsT, a, r2, rows[t])
    return _compress(rows, counts)


@njit(cache=True)
def _buffers(Qs, XsT, nx2):
    """Row buffers (B, n + 1), counts (B,) and the margin-scaled squared norms (n,)."""
    B, n = Qs.shape[0], XsT.shape[1]
    return (np.empty((B, n + 1), dtype=np.int64), np.empty(B, dtype=np.int64),
            nx2 * (1.0 - _MARGIN))


@njit(cache=True)
def _compress(rows, counts):
    B = counts.shape[0]
    indptr = np.zeros(B + 1, dtype=np.int64)
    for t in range(B):
        indptr[t + 1] = indptr[t] + counts[t]
    indices = np.empty(indptr[B], dtype=np.int64)
    for t in range(B):
        indices[indptr[t]:indptr[t + 1]] = rows[t, :counts[t]]
    return indptr, indices


@njit(cache=True, fastmath={"reassoc", "contract"})
def _dot(a, b):
    """Sum of a_i b_i in any order (lets the compiler vectorise the reduction)."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@njit(cache=True, error_model="numpy")
def _one(t, Xq, Xn, Y, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, cand, F, J, info):
    N = Xn.shape[1]
    K = Y.shape[1]
    p = N + 1
    nc = cand.shape[0]
    # the neighbourhood by columns: ZT[r] = (z_a[r])_a with z_a = [1, d_a], ZwT[r] = w_a z_a[r];
    # every candidate is written, and kept (m advances) if inside the support
    ZT = np.empty((p, nc))
    idx = np.empty(nc, dtype=np.int64)
    qs = np.empty(nc)
    m = 0
    for a in range(nc):
        i = cand[a]
        q = 0.0
        for j in range(N):
            dj = Xn[i, j] - Xq[t, j]
            ZT[j + 1, m] = dj
            q += D[j] * dj * dj
        idx[m] = i
        qs[m] = q
        m += q < r2
    qmin = np.inf
    for a in range(m):
        qmin = min(qmin, qs[a])
    w = np.empty(m)
    dw = np.empty(m)  # -2 K'(q) (shifted like K)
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
    sw = 0.0
    sw2 = 0.0
    for a in range(m):
        sw += w[a]
        sw2 += w[a] * w[a]
    n_eff = sw * sw / sw2 if sw2 > 0.0 else 0.0
    info[t, 0] = n_eff
    ok = sw > 0.0 and n_eff >= min_eff
    beta = np.zeros((p, K + 1))
    ZwT = np.empty((p, m))
    YT = np.empty((K, m))
    if ok:
        for a in range(m):
            ZT[0, a] = 1.0
            i = idx[a]
            for c in range(K):
                YT[c, a] = Y[i, c]
        for r in range(p):
            for a in range(m):
                ZwT[r, a] = w[a] * ZT[r, a]
        A = np.empty((p, p))
        for r in range(p):
            for c in range(r + 1):
                A[r, c] = _dot(ZwT[r], ZT[c])
                A[c, r] = A[r, c]
            for c in range(K):
                beta[r, c] = _dot(ZwT[r], YT[c])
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
    fit = np.zeros((K + 1, m))  # fitted values beta_c'z_a and, last, v'z_a
    for c in range(K + 1):
        for r in range(p):
            br = beta[r, c]
            for a in range(m):
                fit[c, a] += br * ZT[r, a]
    vz = fit[K]
    svz = _dot(w, vz)
    g = np.empty(m)
    for c in range(K):
        cterm = 0.0
        for r in range(1, p):
            cterm += lam * beta[r, c] * beta[r, K]
        sr = 0.0
        for a in range(m):
            res = YT[c, a] - fit[c, a]
            sr += w[a] * res
            g[a] = (vz[a] * res - cterm) * dw[a]
        for j in range(N):
            J[t, c, j] = (D[j] * _dot(g, ZT[j + 1]) - sr * beta[j + 1, K]
                          + svz * beta[j + 1, c])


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
