"""Compiled local linear fits of :class:`ilqg_ld.LWR` (numba): values and exact Jacobians.

A query batch is answered in two steps:

1. **Support** (:func:`candidates`). With the scaled inputs x^ = x~ sqrt(diag D),
   q_ti = |x^_i|^2 + |x^_t|^2 - 2 x^_t . x^_i for every query t and stored
   sample i; the pairs with q_ti below the support radius (plus a rounding
   margin) are the candidates (compressed rows, stored samples in ascending
   order). The stored samples are visited in tiles of :data:`BLOCK` that serve
   every query of the batch, four queries per sweep, so the stored inputs are
   read from the L1 cache rather than once per query from memory.
2. **Fits** (``prange`` over the batch). Each query's candidates are taken
   :data:`CHUNK` at a time: their offsets d = x~_i - x~_t are gathered by columns
   from the transposed stored inputs (one contiguous row per input), the exact
   q_ti = sum_j D_j d_j^2 decides the support (so the support and the weights do
   not depend on the rounding of step 1), and the chunk's weights, normal
   equations of the local linear model [1, d] (with the relative ridge on the
   slopes) and right-hand sides are summed while the chunk is in the L1 cache.
   beta and v = A^-1 e_1 are solved by Cholesky; the residual and Jacobian sums
   of the module notes of ``_lwr.py`` are a second chunked pass over the support
   (its offsets gathered again, the same numbers).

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


#: stored samples per tile of the candidate pass (its 10 x 256 inputs stay in the L1 cache)
BLOCK = 256
#: rows of the candidate pass that share one sweep over a tile
_GROUP = 4


@njit(cache=True)
def _candidate_rows(t0, t1, Qs, XsT, a, r2, rows, counts):
    """Candidates of the queries t0 <= t < t1 into ``rows[t]``, their numbers into ``counts``.

    The stored samples are visited in tiles of :data:`BLOCK`; each tile serves every
    query of the range, :data:`_GROUP` at a time (one load of a stored input for four
    products), so the inputs come from the L1 cache instead of one pass over all of
    them per query. The test per pair is that of :func:`candidates`.
    """
    N = Qs.shape[1]
    n = XsT.shape[1]
    G = t1 - t0
    rhs = np.empty(G)
    for g in range(G):
        nq2 = 0.0
        for j in range(N):
            nq2 += Qs[t0 + g, j] * Qs[t0 + g, j]
        rhs[g] = r2 + _MARGIN - nq2 * (1.0 - _MARGIN)
        counts[t0 + g] = 0
    s = np.empty((_GROUP, BLOCK))
    for b0 in range(0, n, BLOCK):
        bs = min(BLOCK, n - b0)
        for g0 in range(0, G, _GROUP):
            ng = min(_GROUP, G - g0)
            if ng == _GROUP:  # s_h = a_i - rhs_h - 2 Qs_h . x_i for four queries at once
                s0, s1, s2, s3 = s[0], s[1], s[2], s[3]
                for i in range(bs):
                    ai = a[b0 + i]
                    s0[i] = ai - rhs[g0]
                    s1[i] = ai - rhs[g0 + 1]
                    s2[i] = ai - rhs[g0 + 2]
                    s3[i] = ai - rhs[g0 + 3]
                for j in range(N):
                    q0 = 2.0 * Qs[t0 + g0, j]
                    q1 = 2.0 * Qs[t0 + g0 + 1, j]
                    q2 = 2.0 * Qs[t0 + g0 + 2, j]
                    q3 = 2.0 * Qs[t0 + g0 + 3, j]
                    x = XsT[j, b0:b0 + bs]
                    for i in range(bs):
                        xi = x[i]
                        s0[i] -= q0 * xi
                        s1[i] -= q1 * xi
                        s2[i] -= q2 * xi
                        s3[i] -= q3 * xi
            else:
                for h in range(ng):
                    sh = s[h]
                    for i in range(bs):
                        sh[i] = a[b0 + i] - rhs[g0 + h]
                    for j in range(N):
                        qj = 2.0 * Qs[t0 + g0 + h, j]
                        x = XsT[j, b0:b0 + bs]
                        for i in range(bs):
                            sh[i] -= qj * x[i]
            for h in range(ng):  # branch-free compaction
                t = t0 + g0 + h
                k = counts[t]
                out = rows[t]
                sh = s[h]
                for i in range(bs):
                    out[k] = b0 + i
                    k += sh[i] < 0.0
                counts[t] = k


@njit(cache=True, parallel=True)
def candidates(Qs, XsT, nx2, r2, n_threads):
    """Compressed rows (indptr (B + 1,), indices) of the pairs with q_ti < r2 (+ margin).

    Qs (B, N) scaled queries, XsT (N, n) the scaled stored inputs (transposed),
    nx2 (n,) their squared norms. The test q_ti = nx2_i + |Qs_t|^2 - 2 Qs_t . x_i
    < r2 + m (nx2_i + |Qs_t|^2 + 1), with the relative margin m = ``_MARGIN``,
    covers the rounding of that difference; stored samples in ascending order.
    In parallel over ``n_threads`` groups of queries (the numba threads;
    :func:`candidates_serial` on one thread).
    """
    rows, counts, a = _buffers(Qs, XsT, nx2)
    B = Qs.shape[0]
    # n_threads groups of queries (each a multiple of _GROUP), each tile read once per group
    size = -(-B // max(1, n_threads))
    size = _GROUP * -(-size // _GROUP)
    n_groups = -(-B // size)
    for g in prange(n_groups):
        _candidate_rows(size * g, min(B, size * g + size), Qs, XsT, a, r2, rows, counts)
    return _compress(rows, counts)


@njit(cache=True)
def candidates_serial(Qs, XsT, nx2, r2, n_threads=1):
    """:func:`candidates` on one thread (small batches)."""
    rows, counts, a = _buffers(Qs, XsT, nx2)
    _candidate_rows(0, Qs.shape[0], Qs, XsT, a, r2, rows, counts)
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


#: neighbours per chunk of the fits (their 11 x 64 columns stay in the L1 cache)
CHUNK = 64


@njit(cache=True, error_model="numpy", fastmath={"reassoc", "contract"})
def _one(t, Xq, XnT, YT, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, cand, F, J, info):
    N = XnT.shape[0]
    K = YT.shape[0]
    p = N + 1
    nc = cand.shape[0]
    xt = Xq[t]
    # chunks of CHUNK neighbours by columns, in the L1 cache: Zc[r] = (z_a[r])_a with
    # z_a = [1, d_a], d_a = x~_i - x~_t, Zw[r] = w_a z_a[r], Yc[c] = (y_ac)_a
    Zc = np.empty((p, CHUNK))
    Zw = np.empty((p, CHUNK))
    Yc = np.empty((K, CHUNK))
    qc = np.empty(CHUNK)
    ic = np.empty(CHUNK, dtype=np.int64)
    qmin = 0.0
    if gauss:  # the weights are shifted by the smallest q of the support
        qmin = np.inf
        for a0 in range(0, nc, CHUNK):
            L = _gather(XnT, xt, D, r2, cand[a0:a0 + CHUNK], Zc, qc, ic)
            for b in range(L):
                qmin = min(qmin, qc[b])
    # pass 1, chunk by chunk: the support (exact q), the weights and the sums of the
    # normal equations
    idx = np.empty(nc, dtype=np.int64)
    w = np.empty(nc)
    dw = np.empty(nc)  # -2 K'(q) (shifted like K)
    A = np.zeros((p, p))
    beta = np.zeros((p, K + 1))
    sw = 0.0
    sw2 = 0.0
    m = 0
    for a0 in range(0, nc, CHUNK):
        L = _gather(XnT, xt, D, r2, cand[a0:a0 + CHUNK], Zc, qc, ic)
        wc = w[m:m + L]
        dwc = dw[m:m + L]
        if gauss:
            for b in range(L):
                k = np.exp(-0.5 * (qc[b] - qmin))
                wc[b] = k
                dwc[b] = k
        else:
            for b in range(L):
                u = np.sqrt(qc[b])
                s = 1.0 - u * u * u
                wc[b] = s * s * s
                dwc[b] = 9.0 * u * s * s
        for b in range(L):
            i = ic[b]
            idx[m + b] = i
            ra = rec[i]
            wc[b] *= ra
            dwc[b] *= ra
        for c in range(K):
            yr = YT[c]
            yc = Yc[c]
            for b in range(L):
                yc[b] = yr[ic[b]]
        z0 = Zc[0]
        for b in range(L):
            z0[b] = 1.0
        for r in range(p):
            zr = Zc[r]
            zw = Zw[r]
            for b in range(L):
                zw[b] = wc[b] * zr[b]
        for b in range(L):
            sw += wc[b]
            sw2 += wc[b] * wc[b]
        for r in range(p):
            _row_sums(Zw[r], Zc, r + 1, L, A[r])
            _row_sums(Zw[r], Yc, K, L, beta[r])
        m += L
    n_eff = sw * sw / sw2 if sw2 > 0.0 else 0.0
    info[t, 0] = n_eff
    ok = sw > 0.0 and n_eff >= min_eff
    if ok:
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
    # exact: sum_i dw_i [(v'z_i) r_i - lam (v'I'beta)] D d_i - (sum_i w_i r_i) v_lin
    #        + (sum_i w_i v'z_i) beta_lin  (see _lwr.py); pass 2 over the support, chunk
    # by chunk, the offsets gathered again (the same numbers)
    cterm = np.zeros(K)
    for c in range(K):
        for r in range(1, p):
            cterm[c] += lam * beta[r, c] * beta[r, K]
    acc = np.zeros((K, N))
    sr = np.zeros(K)
    svz = 0.0
    fit = np.empty((K + 1, CHUNK))  # fitted values beta_c'z_a and, last, v'z_a
    g = np.empty(CHUNK)
    for a0 in range(0, m, CHUNK):
        ia = idx[a0:min(a0 + CHUNK, m)]
        L = ia.shape[0]
        for j in range(N):
            xr = XnT[j]
            xj = xt[j]
            zr = Zc[j + 1]
            for b in range(L):
                zr[b] = xr[ia[b]] - xj
        for c in range(K):
            yr = YT[c]
            yc = Yc[c]
            for b in range(L):
                yc[b] = yr[ia[b]]
        for c in range(K + 1):
            fc = fit[c]
            b0 = beta[0, c]
            for b in range(L):
                fc[b] = b0
            for r in range(1, p):
                br = beta[r, c]
                zr = Zc[r]
                for b in range(L):
                    fc[b] += br * zr[b]
        vz = fit[K]
        wc = w[a0:a0 + L]
        dwc = dw[a0:a0 + L]
        s = 0.0
        for b in range(L):
            s += wc[b] * vz[b]
        svz += s
        for c in range(K):
            fc = fit[c]
            yc = Yc[c]
            s = 0.0
            for b in range(L):
                res = yc[b] - fc[b]
                s += wc[b] * res
                g[b] = (vz[b] * res - cterm[c]) * dwc[b]
            sr[c] += s
            _row_sums(g, Zc[1:], N, L, acc[c])
    for c in range(K):
        for j in range(N):
            J[t, c, j] = D[j] * acc[c, j] - sr[c] * beta[j + 1, K] + svz * beta[j + 1, c]


@njit(cache=True, error_model="numpy", fastmath={"reassoc", "contract"})
def _gather(XnT, xt, D, r2, ca, Zc, qc, ic):
    """Offsets d = x~_i - x~_t of the candidates ``ca`` (at most CHUNK) into the rows 1.. of
    Zc by columns, q = sum_j D_j d_j^2 into qc; the candidates outside the support
    (q >= r2) are squeezed out. Returns the number L kept (columns 0..L-1, ``ic``
    their sample indices)."""
    L = ca.shape[0]
    N = XnT.shape[0]
    for b in range(L):
        qc[b] = 0.0
    for j in range(N):
        xr = XnT[j]
        xj = xt[j]
        Dj = D[j]
        zr = Zc[j + 1]
        for b in range(L):
            dj = xr[ca[b]] - xj
            zr[b] = dj
            qc[b] += Dj * (dj * dj)
    kept = 0
    for b in range(L):
        kept += qc[b] < r2
    if kept == L:
        for b in range(L):
            ic[b] = ca[b]
        return L
    k = 0
    for b in range(L):  # squeeze (rare: the candidates are the support up to rounding)
        if qc[b] < r2:
            ic[k] = ca[b]
            qc[k] = qc[b]
            for j in range(1, N + 1):
                Zc[j, k] = Zc[j, b]
            k += 1
    return k


@njit(cache=True, fastmath={"reassoc", "contract"})
def _row_sums(x, Z, n, L, out):
    """out[c] += sum_b x[b] Z[c, b] for c < n, b < L, four c at a time (x loaded once)."""
    c = 0
    while c + 4 <= n:
        z0, z1, z2, z3 = Z[c], Z[c + 1], Z[c + 2], Z[c + 3]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        for b in range(L):
            xb = x[b]
            s0 += xb * z0[b]
            s1 += xb * z1[b]
            s2 += xb * z2[b]
            s3 += xb * z3[b]
        out[c] += s0
        out[c + 1] += s1
        out[c + 2] += s2
        out[c + 3] += s3
        c += 4
    while c < n:
        zc = Z[c]
        s = 0.0
        for b in range(L):
            s += x[b] * zc[b]
        out[c] += s
        c += 1


@njit(cache=True, error_model="numpy", parallel=True)
def local_linear(Xq, XnT, YT, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, indptr,
                 indices, F, J, info):
    """Local linear LWR at every row of Xq (B, N), in parallel over rows.

    XnT (N, n) stored normalised inputs (transposed), YT (K, n) targets
    (transposed), rec (n,) recency
    weights, D (N,) metric diagonal, r2 the squared support radius in q, gauss
    (Gaussian, else tricube), lam the relative ridge, min_eff the smallest
    n_eff, jac / exact what to compute, gcoef (N + 1, K) the global fallback,
    (indptr, indices) the candidate samples of each row (:func:`candidates`).
    Writes F (B, K), J (B, K, N) (normalised units) and info (B, 3) =
    (n_eff, fallback flag, (A^-1)_00).
    """
    for t in prange(Xq.shape[0]):
        _one(t, Xq, XnT, YT, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef,
             indices[indptr[t]:indptr[t + 1]], F, J, info)


@njit(cache=True, error_model="numpy")
def local_linear_serial(Xq, XnT, YT, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef, indptr,
                        indices, F, J, info):
    """:func:`local_linear` on one thread (small batches)."""
    for t in range(Xq.shape[0]):
        _one(t, Xq, XnT, YT, rec, D, r2, gauss, lam, min_eff, jac, exact, gcoef,
             indices[indptr[t]:indptr[t + 1]], F, J, info)
