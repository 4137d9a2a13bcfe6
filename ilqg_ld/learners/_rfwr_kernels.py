"""Compiled RFWR kernels: the per-sample update and the batched prediction.

Receptive Field Weighted Regression (Schaal & Atkeson 1998, *Neural
Computation* 10(8):2047-2084) in the operation order of Schaal's MATLAB
implementation ``rfwr.m`` (2002), augmented form of the local model (every RF
fits y = beta' [x - c; 1] by weighted recursive least squares, so the local
model is exactly a forgetting-weighted batch least-squares solution). All K
outputs share one RF and its metric D.

The receptive fields live in a struct-of-arrays store of capacity ``cap``
(grown by ``_rfwr.RFWR``), with N = n_in and N1 = N + 1:

========  =================  ===============================================
array     shape              content (normalised units)
========  =================  ===============================================
``C``     (cap, N)           centre c (never moves)
``M``     (cap, N, N)        upper-triangular factor, D = M'M
``D``     (cap, N, N)        distance metric
``AL``    (cap, N, N)        learning rates alpha of M
``MB``    (cap, N, N)        log learning rates b (meta-learning)
``MH``    (cap, N, N)        meta-learning memory trace h
``B``     (cap, N1, K)       local model beta: slopes (rows 0..N-1), intercept (row N)
``P``     (cap, N1, N1)      RLS inverse covariance
``H``     (cap, N1, K)       PRESS memory trace H
``R``     (cap, N1, N1)      PRESS memory trace R
``MX``    (cap, N)           weighted running mean of x (for the trust test)
``VX``    (cap, N)           weighted running variance of x
``E``     (cap, K)           forgetting-weighted sum of w e_cv^2 per output
``SSE``   (cap, K)           forgetting-weighted sum of w e^2 per output
``S``     (cap, 4)           W (sum of w), n_data, lambda, w of the last sample
``TR``    (cap,) int64       trustworthy flag (sticky)
``cnt``   (3,) int64         number of RFs, pruned RFs, samples learned
========  =================  ===============================================

The activation kernel ``_kernel`` and the diagonal-metric batched Jacobian are
LWPR's (``_lwpr_kernels._kernel``, ``_lwpr_predict._jacobian_diag_rows``): the
weights and the normalised blend are literally the same computation.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ._lwpr_kernels import _kernel

SW, SN, SLAM, SWL = 0, 1, 2, 3
N_SCAL = 4
(P_INIT_LAMBDA, P_FINAL_LAMBDA, P_TAU_LAMBDA, P_PENALTY, P_W_GEN, P_W_PRUNE, P_INIT_P,
 P_DIAG_ONLY, P_UPDATE_D, P_KERNEL, P_CLIP_T, P_SAFEGUARD_M, P_PRUNE_LWPR, P_GATE_ANY,
 P_CENTRED, P_META, P_META_RATE) = range(17)
N_PAR = 17

W_UPDATE = 0.001        # rfwr.m: an RF is updated only if w > 0.001
VIF_TRUST = 10.0        # rfwr.m: trustworthy once max(vif) < 10 ...
VIF_GATE = 5.0          # ... and the metric is adapted unless vif > 5
H_MAX = 1.0 - 1e-10     # guard of 1 / (1 - h) in the memory traces
NO_PRED_CONF = 1e20     # confidence where no RF contributes (as LWPR)


@njit(cache=True, error_model="numpy")
def _distance(xn, C, D, i, diag, dx, Dd):
    """q = (x - c)' D (x - c) of RF i; fills dx = x - c and Dd = D dx."""
    n = xn.shape[0]
    q = 0.0
    for a in range(n):
        dx[a] = xn[a] - C[i, a]
    if diag:
        for a in range(n):
            Dd[a] = D[i, a, a] * dx[a]
            q += dx[a] * Dd[a]
    else:
        for a in range(n):
            acc = 0.0
            for b in range(n):
                acc += D[i, a, b] * dx[b]
            Dd[a] = acc
            q += dx[a] * acc
    return q


@njit(cache=True, error_model="numpy")
def metric_gradient(M, D, dx, dwdq, dJ1dw, wW, penalty_n, nout, diag, G):
    """dJ/dM of the penalised leave-one-out cost, upper triangle of G (N, N).

    dJ/dM_rm = (dw/dM_rm) (dJ1/dw) / K + (w / W') dJ2/dM_rm, with
    dw/dM_rm = K'(q) 2 dx_m (M dx)_r and dJ2/dM_rm = 4 (gamma / N) sum_{j>=r} D_mj M_rj
    (J2 = (gamma / N) sum D_ij^2, D = M'M); with ``diag`` only the diagonal. ``dx``
    may be longer than N (a workspace row); only its first N entries are read.
    """
    n = M.shape[0]
    for r in range(n):
        for m in range(n):
            G[r, m] = 0.0
    if diag:
        for r in range(n):
            dq = 2.0 * dx[r] * dx[r] * M[r, r]
            G[r, r] = dwdq * dq * dJ1dw / nout + wW * 4.0 * penalty_n * D[r, r] * M[r, r]
        return
    for r in range(n):
        mdx = 0.0
        for j in range(r, n):
            mdx += M[r, j] * dx[j]
        for m in range(r, n):
            pen = 0.0
            for j in range(r, n):
                pen += D[m, j] * M[r, j]
            G[r, m] = dwdq * 2.0 * dx[m] * mdx * dJ1dw / nout + wW * 4.0 * penalty_n * pen


@njit(cache=True, error_model="numpy")
def metric_curvature(M, D, dx, dwdq, ddwdqdq, dJ1dw, ddJ1dw, wW, penalty_n, nout, diag, Hc):
    """Diagonal second derivatives d2J/dM_rm^2 (upper triangle of Hc), for meta-learning.

    d2J/dM_rm^2 = (w / W') d2J2/dM_rm^2 + [d2w/dM_rm^2 dJ1/dw + (dw/dM_rm)^2 d2J1/dw2] / K with
    d2w/dM_rm^2 = K''(q) (dq/dM_rm)^2 + K'(q) 2 dx_m^2 and
    d2J2/dM_rm^2 = 4 (gamma / N)(D_mm + sum_{j>=r} M_rj^2 + M_rm^2).
    """
    n = M.shape[0]
    for r in range(n):
        for m in range(n):
            Hc[r, m] = 0.0
    for r in range(n):
        mdx = 0.0
        msq = 0.0
        for j in range(r, n):
            mdx += M[r, j] * dx[j]
            msq += M[r, j] * M[r, j]
        for m in range(r, n):
            if diag and m != r:
                continue
            dq = 2.0 * dx[m] * (M[r, r] * dx[r] if diag else mdx)
            dw = dwdq * dq
            d2w = ddwdqdq * dq * dq + dwdq * 2.0 * dx[m] * dx[m]
            s2 = M[r, r] * M[r, r] if diag else msq
            d2J2 = 4.0 * penalty_n * (D[m, m] + s2 + M[r, m] * M[r, m])
            Hc[r, m] = wW * d2J2 + (d2w * dJ1dw + dw * dw * ddJ1dw) / nout


@njit(cache=True, error_model="numpy")
def _update_rf(i, xn, yn, w, dwdq, ddwdqdq, C, M, D, AL, MB, MH, B, P, H, R, MX, VX, E, SSE, S,
               TR, par, ws, yrf):
    """One sample into RF i (rfwr.m order); writes the RF's post-update prediction to yrf."""
    n = xn.shape[0]
    n1 = n + 1
    nout = yn.shape[0]
    xh = ws[0]
    Px = ws[1]
    e_cv = ws[2]
    e = ws[3]
    dx = ws[4]
    lam = S[i, SLAM]
    Wold = S[i, SW]
    # 4. weighted running mean and variance of x (trust test only)
    Sacc = lam * Wold
    for a in range(n):
        MX[i, a] = (Sacc * MX[i, a] + w * xn[a]) / (Sacc + w)
    for a in range(n):
        d = xn[a] - MX[i, a]
        VX[i, a] = (Sacc * VX[i, a] + w * d * d) / (Sacc + w)
    centred = par[P_CENTRED] != 0.0
    for a in range(n):
        dx[a] = xn[a] - C[i, a]
        xh[a] = xn[a] - MX[i, a] if centred else dx[a]
    # augmented: xh = [x - c; 1]; centred: xh = [x - mean_x; 0] and the intercept row of B
    # is the weighted running mean of y (rfwr.m), the RLS target t = y - beta0
    xh[n] = 0.0 if centred else 1.0
    if centred:
        for o in range(nout):
            B[i, n, o] = (Sacc * B[i, n, o] + w * yn[o]) / (Sacc + w)
    # 5. weighted RLS with forgetting
    for o in range(nout):
        acc = yn[o] - (B[i, n, o] if centred else 0.0)
        for a in range(n):
            acc -= B[i, a, o] * xh[a]
        if not centred:
            acc -= B[i, n, o]
        e_cv[o] = acc
    xPx = 0.0
    for a in range(n1):
        acc = 0.0
        for b in range(n1):
            acc += P[i, a, b] * xh[b]
        Px[a] = acc
        xPx += xh[a] * acc
    den = lam / w + xPx
    for a in range(n1):
        for b in range(n1):
            P[i, a, b] = (P[i, a, b] - Px[a] * Px[b] / den) / lam
    xPx = 0.0
    for a in range(n1):
        acc = 0.0
        for b in range(n1):
            acc += P[i, a, b] * xh[b]
        Px[a] = acc
        xPx += xh[a] * acc
    for a in range(n1):
        for o in range(nout):
            B[i, a, o] += w * Px[a] * e_cv[o]
    for o in range(nout):
        acc = yn[o] - B[i, n, o]
        for a in range(n):
            acc -= B[i, a, o] * xh[a]
        e[o] = acc
        yrf[o] = yn[o] - acc
    # 6. trustworthy (sticky) and the metric gate
    vmax = 0.0
    n_gate = 0
    for a in range(n):
        vif = P[i, a, a] * VX[i, a]
        if vif > vmax:
            vmax = vif
        if vif > VIF_GATE:
            n_gate += 1
    if vmax < VIF_TRUST and S[i, SN] > 2.0 * n:
        TR[i] = 1
    skip = n_gate == n if par[P_GATE_ANY] == 0.0 else n_gate > 0
    # 7. errors, metric step and memory traces
    if not skip:
        e_cv2 = 0.0
        e2 = 0.0
        for o in range(nout):
            e_cv2 += e_cv[o] * e_cv[o]
            e2 += e[o] * e[o]
        h = w * xPx
        Wn = lam * Wold + w
        Et = 0.0
        SSt = 0.0
        for o in range(nout):
            E[i, o] = lam * E[i, o] + w * e_cv[o] * e_cv[o]
            SSE[i, o] = lam * SSE[i, o] + w * e[o] * e[o]
            Et += E[i, o]
            SSt += SSE[i, o]
        if par[P_UPDATE_D] != 0.0:
            T = SSt / (Et + 1e-10)
            T *= T
            T *= T
            if par[P_CLIP_T] != 0.0 and T > 1.0:
                T = 1.0
            acc = 0.0
            for a in range(n1):
                for o in range(nout):
                    acc += 2.0 * Px[a] * e[o] * H[i, a, o]
                for b in range(n1):
                    acc += 2.0 * Px[a] * Px[b] * R[i, a, b]
            dJ1dw = -Et / (Wn * Wn) + (e_cv2 - acc) / Wn
            diag = par[P_DIAG_ONLY] != 0.0
            G = ws[5:5 + n, :n]
            metric_gradient(M[i], D[i], dx, dwdq, dJ1dw, w / Wn, par[P_PENALTY] / n, nout,
                            diag, G)
            if par[P_META] != 0.0:
                # rfwr.m's d2J1/dw2, then the incremental delta-bar-delta step (Sutton 1992)
                # on b = log(alpha), clipped as in LWPR (step +-0.1, b in [-10, 10])
                s1 = 0.0
                s2 = 0.0
                for a in range(n1):
                    for o in range(nout):
                        pxe = Px[a] * e[o]
                        s1 += (-pxe / Wn - 2.0 * Px[a] * xPx * e[o]) * H[i, a, o]
                        s2 += pxe * H[i, a, o]
                ddJ1 = (-e_cv2 / (Wn * Wn) - 2.0 / Wn * s1 + 2.0 / Wn * e2 * xPx
                        - (e_cv2 - 2.0 * s2) / (Wn * Wn) + 2.0 * Et / (Wn * Wn * Wn))
                Hc = ws[5 + n:5 + 2 * n, :n]
                metric_curvature(M[i], D[i], dx, dwdq, ddwdqdq, dJ1dw, ddJ1, w / Wn,
                                 par[P_PENALTY] / n, nout, diag, Hc)
                rate = par[P_META_RATE]
                for r in range(n):
                    for m in range(r, n):
                        if diag and m != r:
                            continue
                        aux = rate * T * G[r, m] * MH[i, r, m]
                        aux = 0.1 if aux > 0.1 else (-0.1 if aux < -0.1 else aux)
                        bb = MB[i, r, m] - aux
                        bb = 10.0 if bb > 10.0 else (-10.0 if bb < -10.0 else bb)
                        MB[i, r, m] = bb
                        al = np.exp(bb)
                        AL[i, r, m] = al
                        f = 1.0 - al * Hc[r, m] * T
                        MH[i, r, m] = MH[i, r, m] * (f if f > 0.0 else 0.0) - al * T * G[r, m]
            maxM = 0.0
            for r in range(n):
                for m in range(r, n):
                    if abs(M[i, r, m]) > maxM:
                        maxM = abs(M[i, r, m])
            rfwr_m = par[P_SAFEGUARD_M] != 0.0
            for r in range(n):
                for m in range(r, n):
                    if diag and m != r:
                        continue
                    dM = AL[i, r, m] * G[r, m] * T
                    if dM > 0.1 * maxM:
                        AL[i, r, m] *= 0.5
                        if rfwr_m:
                            M[i, r, m] -= AL[i, r, m] * G[r, m] * T
                    else:
                        M[i, r, m] -= dM
            for a in range(n):
                for b in range(a, n):
                    acc = 0.0
                    for c in range(a + 1):
                        acc += M[i, c, a] * M[i, c, b]
                    D[i, a, b] = acc
                    D[i, b, a] = acc
            if h > H_MAX:
                h = H_MAX
            fH = w / (1.0 - h) * T
            fR = w * w * e_cv2 / (1.0 - h) * T
            for a in range(n1):
                for o in range(nout):
                    H[i, a, o] = lam * H[i, a, o] + fH * xh[a] * e_cv[o]
                for b in range(n1):
                    R[i, a, b] = lam * R[i, a, b] + fR * xh[a] * xh[b]
    # 8. counts and forgetting
    S[i, SW] = lam * Wold + w
    S[i, SN] = lam * S[i, SN] + 1.0
    tau = par[P_TAU_LAMBDA]
    S[i, SLAM] = tau * lam + (1.0 - tau) * par[P_FINAL_LAMBDA]
    S[i, SWL] = w


@njit(cache=True, error_model="numpy")
def _init_rf(j, xn, yn, tmpl, C, M, D, AL, MB, MH, B, P, H, R, MX, VX, E, SSE, S, TR, par,
             init_M, init_D, init_alpha):
    """RF j at centre xn: metric from template RF ``tmpl`` (or the initial one if < 0)."""
    n = xn.shape[0]
    n1 = n + 1
    nout = yn.shape[0]
    for a in range(n):
        C[j, a] = xn[a]
        MX[j, a] = 0.0
        VX[j, a] = 0.0
    for a in range(n1):
        for o in range(nout):
            B[j, a, o] = 0.0
            H[j, a, o] = 0.0
        for b in range(n1):
            P[j, a, b] = 0.0
            R[j, a, b] = 0.0
        P[j, a, a] = par[P_INIT_P]
    if par[P_CENTRED] != 0.0:
        P[j, n, n] = 0.0      # the intercept is not an RLS coefficient in the centred form
    if tmpl >= 0:
        for a in range(n):
            for b in range(n):
                M[j, a, b] = M[tmpl, a, b]
                D[j, a, b] = D[tmpl, a, b]
                AL[j, a, b] = AL[tmpl, a, b]
                MB[j, a, b] = MB[tmpl, a, b]
                MH[j, a, b] = 0.0
        # intercept: rfwr.m copies beta0 (centred form); the augmented form takes the
        # template's local model at the new centre
        for o in range(nout):
            acc = B[tmpl, n, o]
            if par[P_CENTRED] == 0.0:
                for a in range(n):
                    acc += B[tmpl, a, o] * (xn[a] - C[tmpl, a])
            B[j, n, o] = acc
    else:
        for a in range(n):
            for b in range(n):
                M[j, a, b] = init_M[a, b]
                D[j, a, b] = init_D[a, b]
                AL[j, a, b] = init_alpha[a, b]
                MB[j, a, b] = np.log(init_alpha[a, b] + 1e-10)
                MH[j, a, b] = 0.0
        for o in range(nout):
            B[j, n, o] = yn[o]
    for o in range(nout):
        E[j, o] = 0.0
        SSE[j, o] = 0.0
    S[j, SW] = 0.0
    S[j, SN] = 0.0
    S[j, SLAM] = par[P_INIT_LAMBDA]
    S[j, SWL] = 0.0
    TR[j] = 0


@njit(cache=True, error_model="numpy")
def _remove_rf(j, last, C, M, D, AL, MB, MH, B, P, H, R, MX, VX, E, SSE, S, TR):
    if j < last:
        C[j] = C[last]
        M[j] = M[last]
        D[j] = D[last]
        AL[j] = AL[last]
        MB[j] = MB[last]
        MH[j] = MH[last]
        B[j] = B[last]
        P[j] = P[last]
        H[j] = H[last]
        R[j] = R[last]
        MX[j] = MX[last]
        VX[j] = VX[last]
        E[j] = E[last]
        SSE[j] = SSE[last]
        S[j] = S[last]
        TR[j] = TR[last]


@njit(cache=True, error_model="numpy")
def update_stream(X, Y, start, C, M, D, AL, MB, MH, B, P, H, R, MX, VX, E, SSE, S, TR, cnt, par,
                  init_M, init_D, init_alpha, norm_in, norm_out, Yp):
    """Learn rows start.. of (X, Y) (raw units, finite) in order; returns the next row.

    Stops early (before touching the model for that row) when the store is full,
    so the caller can grow it and call again. Yp[t] receives the training
    prediction of row t (raw units): the weighted mean of the trustworthy updated
    RFs after their update, 0 if there is none.
    """
    npt, n = X.shape
    nout = Y.shape[1]
    cap = C.shape[0]
    kern = int(par[P_KERNEL])
    diag = par[P_DIAG_ONLY] != 0.0
    xn = np.empty(n)
    yn = np.empty(nout)
    dx = np.empty(n)
    Dd = np.empty(n)
    yrf = np.empty(nout)
    ysum = np.empty(nout)
    ws = np.zeros((5 + 2 * n, n + 1 if n + 1 > nout else nout))
    wk = np.empty(cap)
    dk = np.empty(cap)
    ddk = np.empty(cap)
    for t in range(start, npt):
        nrf = cnt[0]
        if nrf >= cap:
            return t
        for a in range(n):
            xn[a] = X[t, a] / norm_in[a]
        for o in range(nout):
            yn[o] = Y[t, o] / norm_out[o]
        w_max = 0.0
        i_max = -1
        w_sec = 0.0
        i_sec = -1
        for i in range(nrf):
            q = _distance(xn, C, D, i, diag, dx, Dd)
            w, dwdq, ddwdqdq = _kernel(q, kern)
            wk[i] = w
            dk[i] = dwdq
            ddk[i] = ddwdqdq
            if w > w_max:
                w_sec = w_max
                i_sec = i_max
                w_max = w
                i_max = i
            elif w > w_sec:
                w_sec = w
                i_sec = i
        sw = 0.0
        for o in range(nout):
            ysum[o] = 0.0
        for i in range(nrf):
            if wk[i] <= W_UPDATE:
                S[i, SWL] = 0.0
                continue
            _update_rf(i, xn, yn, wk[i], dk[i], ddk[i], C, M, D, AL, MB, MH, B, P, H, R, MX, VX,
                       E, SSE, S, TR, par, ws, yrf)
            if TR[i] != 0:
                sw += wk[i]
                for o in range(nout):
                    ysum[o] += wk[i] * yrf[o]
        for o in range(nout):
            Yp[t, o] = ysum[o] / sw * norm_out[o] if sw > 0.0 else 0.0
        added = False
        if w_max <= par[P_W_GEN]:
            tmpl = -1
            if w_max > 0.1 * par[P_W_GEN] and TR[i_max] != 0:
                tmpl = i_max
            _init_rf(nrf, xn, yn, tmpl, C, M, D, AL, MB, MH, B, P, H, R, MX, VX, E, SSE, S, TR,
                     par, init_M, init_D, init_alpha)
            cnt[0] = nrf + 1
            added = True
        prune_lwpr = par[P_PRUNE_LWPR] != 0.0
        if w_sec > par[P_W_PRUNE] and w_max > par[P_W_PRUNE] and not (prune_lwpr and added):
            s_max = 0.0
            s_sec = 0.0
            for a in range(n):
                if prune_lwpr:
                    s_max += D[i_max, a, a]
                    s_sec += D[i_sec, a, a]
                else:
                    for b in range(n):
                        s_max += D[i_max, a, b]
                        s_sec += D[i_sec, a, b]
            if prune_lwpr:
                # LWPR C: remove the wider RF (smaller trace of D)
                j = i_max if s_max < s_sec else i_sec
            else:
                # rfwr.m: remove the RF whose sum of D entries is larger (the narrower one)
                j = i_max if s_max > s_sec else i_sec
            last = cnt[0] - 1
            _remove_rf(j, last, C, M, D, AL, MB, MH, B, P, H, R, MX, VX, E, SSE, S, TR)
            cnt[0] = last
            cnt[1] += 1
        cnt[2] += 1
    return npt


@njit(cache=True, error_model="numpy")
def predict_rows(X, C, D, B, P, E, S, TR, REF, nrf, kern, diag, centred, norm_in, norm_out,
                 cutoff, want_J, want_conf, Y, J, CONF, WMAX):
    """Blended prediction of raw rows X over the trustworthy RFs with w > cutoff.

    y = sum_k w_k yhat_k / sum_k w_k with yhat_k = beta0_k + B_k' (x - r_k), r_k = REF[k]
    (the centre c_k, or mean_x in the centred form); the
    Jacobian (``want_J``) is [sum_k w_k slope_k + sum_k (yhat_k - y) grad w_k'] /
    sum_k w_k with grad w_k = 2 K'(q_k) D_k (x - c_k) (normalised units, then
    scaled by norm_out / norm_in); conf (``want_conf``) is
    sqrt(sum_k w_k (sigma_k^2 + (yhat_k - y)^2) / sum_k w_k) with
    sigma_k^2 = (E_k / W_k)(1 + xh' P_k xh). Where no RF contributes: y = 0,
    J = 0, conf = 1e20 norm_out. WMAX receives the largest activation (all RFs).
    """
    npt, n = X.shape
    nout = Y.shape[1]
    xn = np.empty(n)
    dx = np.empty(n)
    Dd = np.empty(n)
    xh = np.empty(n + 1)
    yk = np.empty(nout)
    sy = np.empty(nout)
    sy2 = np.empty(nout)
    ssg = np.empty(nout)
    sdw = np.empty(n)
    sydw = np.empty((nout, n))
    for p in range(npt):
        for a in range(n):
            xn[a] = X[p, a] / norm_in[a]
        sw = 0.0
        wmax = 0.0
        for o in range(nout):
            sy[o] = 0.0
            sy2[o] = 0.0
            ssg[o] = 0.0
            for a in range(n):
                sydw[o, a] = 0.0
        for a in range(n):
            sdw[a] = 0.0
        for i in range(nrf):
            q = _distance(xn, C, D, i, diag, dx, Dd)
            w, dwdq, _ = _kernel(q, kern)
            if w > wmax:
                wmax = w
            if not (w > cutoff and TR[i] != 0):
                continue
            for a in range(n):
                xh[a] = xn[a] - REF[i, a]
            xh[n] = 0.0 if centred else 1.0
            for o in range(nout):
                acc = B[i, n, o]
                for a in range(n):
                    acc += B[i, a, o] * xh[a]
                yk[o] = acc
                sy[o] += w * acc
            sw += w
            if want_J:
                two = 2.0 * dwdq
                for a in range(n):
                    sdw[a] += two * Dd[a]
                for o in range(nout):
                    for a in range(n):
                        sydw[o, a] += yk[o] * two * Dd[a] + w * B[i, a, o]
            if want_conf:
                xPx = 0.0
                for a in range(n + 1):
                    acc = 0.0
                    for b in range(n + 1):
                        acc += P[i, a, b] * xh[b]
                    xPx += xh[a] * acc
                for o in range(nout):
                    sy2[o] += w * yk[o] * yk[o]
                    ssg[o] += w * (E[i, o] / S[i, SW]) * (1.0 + xPx)
        WMAX[p] = wmax
        for o in range(nout):
            if sw > 0.0:
                y = sy[o] / sw
                Y[p, o] = y * norm_out[o]
                if want_J:
                    for a in range(n):
                        J[p, o, a] = (sydw[o, a] - y * sdw[a]) / sw * norm_out[o] / norm_in[a]
                if want_conf:
                    var = ssg[o] / sw + sy2[o] / sw - y * y
                    CONF[p, o] = np.sqrt(var if var > 0.0 else 0.0) * norm_out[o]
            else:
                Y[p, o] = 0.0
                if want_J:
                    for a in range(n):
                        J[p, o, a] = 0.0
                if want_conf:
                    CONF[p, o] = NO_PRED_CONF * norm_out[o]
