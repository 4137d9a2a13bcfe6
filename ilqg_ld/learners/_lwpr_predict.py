"""Compiled LWPR prediction kernels: batched predict, confidence and Jacobian.

Pure functions of the receptive-field store described in ``_lwpr_kernels``,
computing what ``lwpr_predict`` (with confidence) and ``lwpr_predict_J`` of
the LWPR C library v1.2.6 compute; nothing in the model is written.  Results
are in raw (un-normalised) units.
"""
from __future__ import annotations

import numpy as np
from numba import get_num_threads, njit, prange

from ._lwpr_kernels import (FD, FP, FU, INREG, ITRUST, NO_PRED_CONF, P_DIAG_D, P_KERNEL,
                            SB0, SSP, QC, QDG, VBETA, VMX, VN, VSE, VSS2, VSW, _distance,
                            _kernel, _rf_prediction)

@njit(cache=True, error_model="numpy")
def _rf_tables(F, V, S, I, Q, cnt, diag):
    """Contiguous per-RF tables for batched Jacobians (temporary, never stored).

    Returns (C, Dg, MX, G, B0, T): centres, metric diagonals (diag case),
    mean_x, local slopes g (normalised units, R' rule; reverse mode through
    the PLS recursion), beta0 and trust flags, each (n_out, K, ...).
    """
    nout = cnt.shape[0]
    n = F.shape[-1]
    kmax = 0
    for k in range(nout):
        kmax = max(kmax, cnt[k, 0])
    C = np.empty((nout, kmax, n))
    Dg = np.empty((nout, kmax, n))
    MX = np.empty((nout, kmax, n))
    G = np.zeros((nout, kmax, n))
    B0 = np.empty((nout, kmax))
    T = np.zeros((nout, kmax), dtype=np.bool_)
    for k in range(nout):
        for i in range(cnt[k, 0]):
            for a in range(n):
                C[k, i, a] = Q[k, i, QC, a]
                Dg[k, i, a] = Q[k, i, QDG, a]
                MX[k, i, a] = V[k, i, VMX, a]
            B0[k, i] = S[k, i, SB0]
            T[k, i] = I[k, i, ITRUST] != 0
            nreg = I[k, i, INREG]
            if V[k, i, VN, nreg - 1] <= 2.0 * n:
                nreg -= 1
            for j in range(nreg - 1, -1, -1):
                sbar = V[k, i, VBETA, j]
                for a in range(n):
                    sbar -= G[k, i, a] * F[k, i, FP, j, a]
                for a in range(n):
                    G[k, i, a] += sbar * F[k, i, FU, j, a]
    return C, Dg, MX, G, B0, T


@njit(cache=True, error_model="numpy")
def _predict_slopes(X, F, V, S, I, Q, cnt, kern, diag, norm_in, norm_out, cutoff, Y, Wmax):
    npt, n = X.shape
    nout = cnt.shape[0]
    C, Dg, MX, G, B0, T = _rf_tables(F, V, S, I, Q, cnt, diag)
    xn = np.empty(n)
    dx = np.empty(n)
    Dd = np.empty(n)
    for p in range(npt):
        for j in range(n):
            xn[j] = X[p, j] / norm_in[j]
        for k in range(nout):
            wmax = 0.0
            sw = 0.0
            sy = 0.0
            for i in range(cnt[k, 0]):
                if diag:
                    q = 0.0
                    for a in range(n):
                        d = xn[a] - C[k, i, a]
                        q += d * (Dg[k, i, a] * d)
                else:
                    q = _distance(xn, Q, F, k, i, diag, dx, Dd)
                w, _, _ = _kernel(q, kern)
                if w > wmax:
                    wmax = w
                if w > cutoff and T[k, i]:
                    yr = B0[k, i]
                    for a in range(n):
                        yr += (xn[a] - MX[k, i, a]) * G[k, i, a]
                    sy += w * yr
                    sw += w
            Wmax[p, k] = wmax
            Y[p, k] = (sy / sw if sw > 0.0 else 0.0) * norm_out[k]


@njit(cache=True, error_model="numpy")
def predict_batch(X, F, V, S, I, Q, cnt, par, norm_in, norm_out, cutoff, want_conf,
                  Y, C, Wmax):
    """Predictions and, if want_conf, confidences of raw rows X (``lwpr_predict``).

    Without confidences each RF's local model is evaluated through its slope
    (computed once per call, as the library's slope cache would hold it); with
    confidences through the PLS projections, which each RF's sigma^2 needs
    (as in the C library v1.2.6).
    """
    npt, n = X.shape
    nout = cnt.shape[0]
    kern = int(par[P_KERNEL])
    diag = par[P_DIAG_D] != 0.0
    if not want_conf:
        _predict_slopes(X, F, V, S, I, Q, cnt, kern, diag, norm_in, norm_out, cutoff, Y, Wmax)
        return
    xn = np.empty(n)
    dx = np.empty(n)
    Dd = np.empty(n)
    s = np.empty(n)
    xu = np.empty(n)
    z = np.empty(n)
    for p in range(npt):
        for j in range(n):
            xn[j] = X[p, j] / norm_in[j]
        for k in range(nout):
            wmax = 0.0
            sw = 0.0
            sy = 0.0
            syy = 0.0
            sconf = 0.0
            for i in range(cnt[k, 0]):
                q = _distance(xn, Q, F, k, i, diag, dx, Dd)
                w, _, _ = _kernel(q, kern)
                if w > wmax:
                    wmax = w
                if w > cutoff and I[k, i, ITRUST] != 0:
                    yr, nreg = _rf_prediction(V, S, F, I, k, i, xn, z, s, xu)
                    if want_conf:
                        sig2 = 0.0
                        for j in range(nreg):
                            sig2 += s[j] * s[j] / V[k, i, VSS2, j]
                        jl = nreg - 1 if nreg > 0 else 0
                        sig2 = (V[k, i, VSE, jl] / (V[k, i, VSW, jl] - S[k, i, SSP])
                                * (1.0 + w * sig2))
                        syy += w * yr * yr
                        sconf += w * sig2
                    sy += w * yr
                    sw += w
            Wmax[p, k] = wmax
            if sw > 0.0:
                yk = sy / sw
                Y[p, k] = yk * norm_out[k]
                if want_conf:
                    conf = np.sqrt(abs(sconf + syy - sy * yk)) / sw
                    # a degenerate RF (sum_w <= SSp) would give inf/NaN in the
                    # library; report "no confidence" (1e20) instead of NaN
                    if not np.isfinite(conf):
                        conf = NO_PRED_CONF
                    C[p, k] = conf * norm_out[k]
            else:
                Y[p, k] = 0.0
                if want_conf:
                    C[p, k] = NO_PRED_CONF * norm_out[k]


# from this many rows on, a diagonal-metric Jacobian batch runs RF-major with the
# rows innermost (vectorised over rows); below it the per-row loop is faster
JAC_BATCH_ROWS = 16
# rows x receptive fields from which a Jacobian batch is split over threads: below it the
# threads' barrier costs more than the work on a busy machine
PARALLEL_MIN_WORK = 20_000


@njit(cache=True, error_model="numpy")
def same_rf_layout(C, Dg, cnt):
    """True if every output has the RFs of output 0: same count, centres and diag(D).

    LWPR builds such layouts for outputs trained on the same inputs with fixed
    metrics (``update_D`` off); their activations are then equal and can be
    computed once for all outputs.
    """
    nout = cnt.shape[0]
    n = C.shape[2]
    for k in range(1, nout):
        if cnt[k, 0] != cnt[0, 0]:
            return False
        for i in range(cnt[k, 0]):
            for a in range(n):
                if C[k, i, a] != C[0, i, a] or Dg[k, i, a] != Dg[0, i, a]:
                    return False
    return True


@njit(cache=True, error_model="numpy")
def _jacobian_diag_rows(X, C, Dg, MX, G, B0, T, cnt, kern, norm_in, norm_out, cutoff, Y, J):
    """The diagonal-metric case of ``predict_jacobian_batch`` for many rows.

    Loops RF-major with the rows innermost, so every RF's table entries are
    loaded once per call and the per-row arithmetic vectorises across rows;
    outputs with the same RF layout (:func:`same_rf_layout`) share one
    activation pass. Each row and output still accumulates its RFs in store
    order with the per-row loop's operations, so the results are bit-identical
    to it.
    """
    npt, n = X.shape
    nout = cnt.shape[0]
    shared = nout > 1 and same_rf_layout(C, Dg, cnt)
    xn = np.empty((n, npt))
    for p in range(npt):
        for a in range(n):
            xn[a, p] = X[p, a] / norm_in[a]
    q = np.empty(npt)
    y = np.empty(npt)
    w = np.empty(npt)
    two = np.empty(npt)
    on = np.empty(npt, dtype=np.bool_)
    sw = np.zeros((nout, npt))
    sy = np.zeros((nout, npt))
    sdw = np.zeros((nout, n, npt))
    sydw = np.zeros((nout, n, npt))
    for ko in range(1 if shared else nout):
        k_end = nout if shared else ko + 1
        for i in range(cnt[ko, 0]):
            # activations of RF i (of output ko, or of every output if shared)
            for p in range(npt):
                q[p] = 0.0
            for a in range(n):
                c = C[ko, i, a]
                dg = Dg[ko, i, a]
                for p in range(npt):
                    d = xn[a, p] - c
                    q[p] += d * (dg * d)
            for p in range(npt):
                wp, dwdq, _ = _kernel(q[p], kern)
                on[p] = wp > cutoff
                w[p] = wp
                two[p] = 2.0 * dwdq
            for k in range(ko, k_end):
                if not T[k, i]:
                    continue
                b0 = B0[k, i]
                for p in range(npt):
                    y[p] = b0
                for a in range(n):
                    mx = MX[k, i, a]
                    g = G[k, i, a]
                    for p in range(npt):
                        y[p] += (xn[a, p] - mx) * g
                for p in range(npt):
                    if on[p]:
                        sw[k, p] += w[p]
                        sy[k, p] += w[p] * y[p]
                for a in range(n):
                    c = C[k, i, a]
                    dg = Dg[k, i, a]
                    g = G[k, i, a]
                    for p in range(npt):
                        if on[p]:
                            dd = dg * (xn[a, p] - c)
                            sdw[k, a, p] += two[p] * dd
                            sydw[k, a, p] += y[p] * two[p] * dd + w[p] * g
    _weighted_rows(sw, sy, sdw, sydw, norm_in, norm_out, Y, J)


@njit(cache=True, error_model="numpy")
def _weighted_rows(sw, sy, sdw, sydw, norm_in, norm_out, Y, J):
    """Y, J of the row-innermost kernels from their weighted sums: per output k and row p,
    y = sum w y_i / sum w and dy/dx_a = (sum (y_i dw + w g) - y sum dw)_a / sum w, in the
    input and output normalisation of the model (zero where no RF is active)."""
    nout, n, npt = sdw.shape
    for k in range(nout):
        for p in range(npt):
            if sw[k, p] > 0.0:
                yk = sy[k, p] / sw[k, p]
                Y[p, k] = yk * norm_out[k]
                for a in range(n):
                    J[p, k, a] = ((sydw[k, a, p] - yk * sdw[k, a, p]) / sw[k, p]) \
                        * norm_out[k] / norm_in[a]
            else:
                Y[p, k] = 0.0
                for a in range(n):
                    J[p, k, a] = 0.0


@njit(cache=True, error_model="numpy")
def _jacobian_full_rows(X, F, C, MX, G, B0, T, cnt, kern, norm_in, norm_out, cutoff, Y, J):
    """The full-metric case of ``predict_jacobian_batch`` for many rows.

    RF-major with the rows innermost, as :func:`_jacobian_diag_rows`: each RF's
    metric D (read from the store ``F``) and table entries are loaded once per
    call, and the per-row arithmetic runs across rows. Every row computes
    ``_distance`` (D dx accumulated over columns in order, then q over rows in
    order) and accumulates its RFs in store order with the per-row loop's
    operations, so the results are bit-identical to it.
    """
    npt, n = X.shape
    nout = cnt.shape[0]
    xn = np.empty((n, npt))
    for p in range(npt):
        for a in range(n):
            xn[a, p] = X[p, a] / norm_in[a]
    dx = np.empty((n, npt))
    Dd = np.empty((n, npt))
    q = np.empty(npt)
    y = np.empty(npt)
    w = np.empty(npt)
    two = np.empty(npt)
    on = np.empty(npt, dtype=np.bool_)
    sw = np.zeros((nout, npt))
    sy = np.zeros((nout, npt))
    sdw = np.zeros((nout, n, npt))
    sydw = np.zeros((nout, n, npt))
    for k in range(nout):
        for i in range(cnt[k, 0]):
            if not T[k, i]:
                continue  # the per-row loop adds nothing for an untrusted RF
            for a in range(n):
                c = C[k, i, a]
                for p in range(npt):
                    dx[a, p] = xn[a, p] - c
            for p in range(npt):
                q[p] = 0.0
            for j in range(n):
                for p in range(npt):
                    Dd[j, p] = 0.0
                for m in range(n):
                    djm = F[k, i, FD, j, m]
                    for p in range(npt):
                        Dd[j, p] += djm * dx[m, p]
                for p in range(npt):
                    q[p] += dx[j, p] * Dd[j, p]
            for p in range(npt):
                wp, dwdq, _ = _kernel(q[p], kern)
                on[p] = wp > cutoff
                w[p] = wp
                two[p] = 2.0 * dwdq
            b0 = B0[k, i]
            for p in range(npt):
                y[p] = b0
            for a in range(n):
                mx = MX[k, i, a]
                g = G[k, i, a]
                for p in range(npt):
                    y[p] += (xn[a, p] - mx) * g
            for p in range(npt):
                if on[p]:
                    sw[k, p] += w[p]
                    sy[k, p] += w[p] * y[p]
            for a in range(n):
                g = G[k, i, a]
                for p in range(npt):
                    if on[p]:
                        sdw[k, a, p] += two[p] * Dd[a, p]
                        sydw[k, a, p] += y[p] * two[p] * Dd[a, p] + w[p] * g
    _weighted_rows(sw, sy, sdw, sydw, norm_in, norm_out, Y, J)


@njit(cache=True, error_model="numpy")
def all_finite(X):
    """Whether every entry of the 2-D array X is finite (the query check, compiled)."""
    for p in range(X.shape[0]):
        for a in range(X.shape[1]):
            v = X[p, a]
            if not (v - v) == 0.0:
                return False
    return True


@njit(cache=True, error_model="numpy", parallel=True)
def _jacobian_diag_rows_parallel(X, C, Dg, MX, G, B0, T, cnt, kern, norm_in, norm_out, cutoff,
                                 Y, J, n_chunks):
    """``_jacobian_diag_rows`` on ``n_chunks`` contiguous row blocks in parallel threads.

    Rows are independent, so every row's result is bit-identical to the serial call.
    """
    npt = X.shape[0]
    for c in prange(n_chunks):
        s = (npt * c) // n_chunks
        e = (npt * (c + 1)) // n_chunks
        _jacobian_diag_rows(X[s:e], C, Dg, MX, G, B0, T, cnt, kern, norm_in, norm_out, cutoff,
                            Y[s:e], J[s:e])


@njit(cache=True, error_model="numpy")
def predict_jacobian_batch(X, F, Q, cnt, par, tables, norm_in, norm_out, cutoff, Y, J):
    """Predictions and Jacobians dy/dx (raw units) of raw rows X (``lwpr_predict_J``).

    Each RF's local model is evaluated as beta0 + g.(x - mean_x) with its slope
    g taken from ``tables`` = :func:`_rf_tables` of the current store (the
    library's slope-cache path; ``LWPR`` keeps the tables outside the RFs and
    drops them at the next learning call).
    """
    npt, n = X.shape
    nout = cnt.shape[0]
    kern = int(par[P_KERNEL])
    diag = par[P_DIAG_D] != 0.0
    C, Dg, MX, G, B0, T = tables
    if npt >= JAC_BATCH_ROWS:
        if diag:
            _jacobian_diag_rows(X, C, Dg, MX, G, B0, T, cnt, kern, norm_in, norm_out, cutoff,
                                Y, J)
        else:
            _jacobian_full_rows(X, F, C, MX, G, B0, T, cnt, kern, norm_in, norm_out, cutoff,
                                Y, J)
        return
    xn = np.empty(n)
    dx = np.empty(n)
    Dd = np.empty(n)
    sdw = np.empty(n)
    sydw = np.empty(n)
    for p in range(npt):
        for j in range(n):
            xn[j] = X[p, j] / norm_in[j]
        for k in range(nout):
            sw = 0.0
            sy = 0.0
            for j in range(n):
                sdw[j] = 0.0
                sydw[j] = 0.0
            for i in range(cnt[k, 0]):
                q = 0.0
                if diag:
                    for a in range(n):
                        d = xn[a] - C[k, i, a]
                        dx[a] = d
                        Dd[a] = Dg[k, i, a] * d
                        q += d * Dd[a]
                else:
                    q = _distance(xn, Q, F, k, i, diag, dx, Dd)
                w, dwdq, _ = _kernel(q, kern)
                if w > cutoff and T[k, i]:
                    yr = B0[k, i]
                    for a in range(n):
                        yr += (xn[a] - MX[k, i, a]) * G[k, i, a]
                    sw += w
                    sy += w * yr
                    two_dwdq = 2.0 * dwdq
                    for a in range(n):
                        sdw[a] += two_dwdq * Dd[a]
                        sydw[a] += yr * two_dwdq * Dd[a] + w * G[k, i, a]
            if sw > 0.0:
                yk = sy / sw
                Y[p, k] = yk * norm_out[k]
                for a in range(n):
                    J[p, k, a] = ((sydw[a] - yk * sdw[a]) / sw) * norm_out[k] / norm_in[a]
            else:
                Y[p, k] = 0.0
                for a in range(n):
                    J[p, k, a] = 0.0


def predict_jacobian(X, F, Q, cnt, par, tables, norm_in, norm_out, cutoff, Y, J):
    """``predict_jacobian_batch``, with large diagonal-metric batches (``JAC_BATCH_ROWS`` rows
    per thread, ``PARALLEL_MIN_WORK`` rows x receptive fields) split over threads.

    Rows are independent, so the result does not depend on the thread count
    (numba's, ``NUMBA_NUM_THREADS``).
    """
    # tables[0] is (n_out, max RF count, n_in): the work size without a reduction over cnt
    n_chunks = 1
    if X.shape[0] * tables[0].shape[1] >= PARALLEL_MIN_WORK:
        n_chunks = min(get_num_threads(), X.shape[0] // JAC_BATCH_ROWS)
    if par[P_DIAG_D] != 0.0 and n_chunks > 1:
        C, Dg, MX, G, B0, T = tables
        _jacobian_diag_rows_parallel(X, C, Dg, MX, G, B0, T, cnt, int(par[P_KERNEL]), norm_in,
                                     norm_out, cutoff, Y, J, n_chunks)
    else:
        predict_jacobian_batch(X, F, Q, cnt, par, tables, norm_in, norm_out, cutoff, Y, J)
