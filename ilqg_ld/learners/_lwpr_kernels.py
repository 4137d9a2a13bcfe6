"""Compiled LWPR kernels: the per-sample update (prediction is in ``_lwpr_predict``).

The receptive fields (RFs) of all outputs live in a struct-of-arrays store of a
fixed capacity ``cap`` (grown by the Python wrapper, see ``_lwpr.py``):

========  ==============================  =========================================
array     shape                           fields (index constants below)
========  ==============================  =========================================
``F``     (n_out, cap, 9, n_in, n_in)     D, M, alpha, b, h (meta trace), U, P,
                                          SXresYres, SSXres; U, P, SXY, SSX hold
                                          one PLS direction per *row*
``Q``     (n_out, cap, 2, n_in)           c and a copy of diag(D): all the
                                          distance scan reads, kept contiguous
``V``     (n_out, cap, 12, n_in)          mean_x, var_x, beta, SSs2, SSYres,
                                          sum_w, sum_e_cv2, n_data, lambda, s, H, r
``S``     (n_out, cap, 7)                 beta0, sum_e2, SSp, w, and the robust-mode
                                          residual statistics (sum w e^2, sum w, n)
``I``     (n_out, cap, 2)                 n_reg, trustworthy
``cnt``   (n_out, 3) int64                number of RFs, pruned, refused adds
``mstat`` (1 + 2 n_in,)                   model n_data, mean_x, var_x (raw inputs)
========  ==============================  =========================================

Everything here works on normalised inputs/outputs (x / norm_in, y / norm_out);
only the prediction kernels scale their results back.  The update follows the
operation order of the official LWPR C library v1.2.6 (``lwpr_aux_update_one``
in ``src/lwpr_aux.c``), including its hard-coded constants.  Deliberate
differences (all documented in ``_lwpr.py``):

* the activations of all RFs are computed in one pass before any RF is
  updated (the library interleaves them; an RF's update never touches another
  RF's metric, so the results are identical);
* with a diagonal distance metric (``diag_only`` and diagonal ``init_D``) the
  distance uses only the diagonal; this drops exact-zero products and is
  bit-identical to the full product;
* optional residual clipping (``robust_clip``) and RF cap (``max_rfs``), both
  off by default.
"""
from __future__ import annotations

import numpy as np
from numba import njit

# ---- field indices -------------------------------------------------------
FD, FM, FALPHA, FB, FH, FU, FP, FSXY, FSSX = 0, 1, 2, 3, 4, 5, 6, 7, 8
N_MAT = 9
(VMX, VVX, VBETA, VSS2, VSSY, VSW, VSE, VN, VLAM, VS, VHH, VRR) = range(12)
N_VEC = 12
QC, QDG = 0, 1
SB0, SSE2, SSP, SW, SRE, SRW, SRN = 0, 1, 2, 3, 4, 5, 6
N_SCAL = 7
INREG, ITRUST = 0, 1
N_INT = 2

# ---- packed parameter vector (built by _lwpr.LWPR._pack) ------------------
(P_INIT_LAMBDA, P_FINAL_LAMBDA, P_TAU_LAMBDA, P_INIT_S2, P_ADD_THR, P_PENALTY,
 P_W_GEN, P_W_PRUNE, P_META_RATE, P_DIAG_ONLY, P_UPDATE_D, P_META, P_KERNEL,
 P_DIAG_D, P_CLIP, P_MAX_RFS) = range(16)
N_PAR = 16

KERNEL_GAUSSIAN, KERNEL_BISQUARE = 0, 1

# hard-coded constants of the LWPR C library v1.2.6 (not parameters there)
W_UPDATE = 0.001        # RF is updated only if w > W_UPDATE
NO_PRED_CONF = 1e20     # confidence when no RF contributes

# robust mode: an RF's own residual scale is used once it has seen this many
# (forgetting-weighted) samples since becoming trustworthy
ROBUST_MIN_N = 20.0

# return codes of the update kernels: OK; refused with the state untouched
# (BAD_X, BAD_Y: non-finite sample; FULL: grow the store; WS_SMALL: grow the
# scratch; BAD_SCALE: the sample overflows once normalised; JOURNAL_FULL: take a
# new checkpoint); NONFINITE: the update produced a non-finite value and the
# state must be rolled back (``_lwpr_guard``)
OK, BAD_X, BAD_Y, FULL, WS_SMALL, BAD_SCALE, NONFINITE, JOURNAL_FULL = range(8)


@njit(cache=True, error_model="numpy", inline="always")
def _kernel(q, kernel):
    """Activation w and its first two q-derivatives.

    Gaussian exp(-q/2), or BiSquare (1 - q/4)^2 for q < 4 (else 0) as coded in
    the LWPR C library v1.2.6 (its header documents (1 - q/2)^2).
    """
    if kernel == KERNEL_GAUSSIAN:
        w = np.exp(-0.5 * q)
        return w, -0.5 * w, 0.25 * w
    t = 1.0 - 0.25 * q
    if t < 0.0:
        return 0.0, 0.0, 0.0
    return t * t, -0.5 * t, 0.125


@njit(cache=True, error_model="numpy", inline="always")
def _distance(xn, Q, F, k, i, diag, dx, Dd):
    """q = (xn - c)' D (xn - c) of RF i; fills dx = xn - c and Dd = D dx.

    Indexes the store directly (no array views: their reference counting
    dominated the cost of this innermost loop).
    """
    n = xn.shape[0]
    q = 0.0
    for j in range(n):
        dx[j] = xn[j] - Q[k, i, QC, j]
    if diag:
        for j in range(n):
            Dd[j] = Q[k, i, QDG, j] * dx[j]
            q += dx[j] * Dd[j]
    else:
        for j in range(n):
            acc = 0.0
            for m in range(n):
                acc += F[k, i, FD, j, m] * dx[m]
            Dd[j] = acc
            q += dx[j] * acc
    return q


@njit(cache=True, error_model="numpy", inline="always")
def _project_rf(z, F, k, i, nreg, s, xu):
    """PLS projections of z through the directions of RF i (store-indexed)."""
    n = z.shape[0]
    for a in range(n):
        xu[a] = z[a]
    for j in range(nreg):
        acc = 0.0
        for a in range(n):
            acc += F[k, i, FU, j, a] * xu[a]
        s[j] = acc
        if j < nreg - 1:
            for a in range(n):
                xu[a] -= acc * F[k, i, FP, j, a]

@njit(cache=True, error_model="numpy")
def _init_rf(F, V, S, I, Q, k, i, xn, yn, tmpl, par, init):
    """Create RF i of output k at xn, from template RF ``tmpl`` (or init if < 0)."""
    n = xn.shape[0]
    F[k, i] = 0.0
    V[k, i] = 0.0
    Q[k, i] = 0.0
    S[k, i] = 0.0
    I[k, i] = 0
    if tmpl >= 0:
        F[k, i, FD] = F[k, tmpl, FD]
        F[k, i, FM] = F[k, tmpl, FM]
        F[k, i, FALPHA] = F[k, tmpl, FALPHA]
        S[k, i, SB0] = S[k, tmpl, SB0]
        nreg = I[k, tmpl, INREG]
    else:
        F[k, i, FD] = init[0]
        F[k, i, FM] = init[1]
        F[k, i, FALPHA] = init[2]
        S[k, i, SB0] = yn
        nreg = 2 if n > 1 else 1
    I[k, i, INREG] = nreg
    Q[k, i, QC] = xn
    for r in range(n):
        Q[k, i, QDG, r] = F[k, i, FD, r, r]
    for j in range(nreg):
        V[k, i, VSS2, j] = par[P_INIT_S2]
        F[k, i, FU, j, j] = 1.0
        F[k, i, FP, j, j] = 1.0
        V[k, i, VSW, j] = 1e-10
        V[k, i, VN, j] = 1e-10
        V[k, i, VLAM, j] = par[P_INIT_LAMBDA]
    alpha = F[k, i, FALPHA]
    b = F[k, i, FB]
    for r in range(n):
        for m in range(r, n):
            b[r, m] = np.log(alpha[r, m] + 1e-10)


@njit(cache=True, error_model="numpy", inline="always")
def _rf_prediction(V, S, F, I, k, i, xn, z, s, xu):
    """(y_rf, R') of RF i at normalised input xn.

    R' rule of the LWPR C library v1.2.6: the last PLS direction is used only
    once its sample count n exceeds 2 n_in.
    """
    n = xn.shape[0]
    nreg = I[k, i, INREG]
    if V[k, i, VN, nreg - 1] <= 2.0 * n:
        nreg -= 1
    for j in range(n):
        z[j] = xn[j] - V[k, i, VMX, j]
    _project_rf(z, F, k, i, nreg, s, xu)
    y = S[k, i, SB0]
    for j in range(nreg):
        y += s[j] * V[k, i, VBETA, j]
    return y, nreg


@njit(cache=True, error_model="numpy")
def _rf_scale(V, S, I, k, i, n):
    """Residual variance of trustworthy RF i for robust mode, or -1 if unknown.

    Its own robust statistics once established; otherwise (e.g. a model that
    learned without robust mode) the library's CV error E/W of the last used
    direction when the error statistics are active.
    """
    if I[k, i, ITRUST] == 0:
        return -1.0
    if S[k, i, SRN] >= ROBUST_MIN_N:
        return S[k, i, SRE] / S[k, i, SRW]
    if V[k, i, VN, 0] * (1.0 - V[k, i, VLAM, 0]) <= 0.1:
        return -1.0
    nreg = I[k, i, INREG]
    if V[k, i, VN, nreg - 1] <= 2.0 * n:
        nreg -= 1
    j = nreg - 1 if nreg > 0 else 0
    return V[k, i, VSE, j] / V[k, i, VSW, j]


@njit(cache=True, error_model="numpy")
def _clip(yn, centre, var, k_clip):
    lim = k_clip * np.sqrt(var)
    if yn - centre > lim:
        return centre + lim
    if yn - centre < -lim:
        return centre - lim
    return yn


@njit(cache=True, error_model="numpy")
def _robust_reference(F, V, S, I, Q, k, nrf, xn, diag, kern, w_gen, ws):
    """Pre-update model prediction and pooled residual variance at xn (robust mode).

    Returns (y_model, var_pool); var_pool < 0 (no fallback clipping) unless some
    RF with an established residual scale has activation > w_gen here.
    """
    n = xn.shape[0]
    dx = ws[5 * n + 10]
    Dd = ws[5 * n + 11]
    z = ws[n]
    s = ws[n + 1]
    xu = ws[n + 4]
    sw = 0.0
    sy = 0.0
    swv = 0.0
    svar = 0.0
    wv_max = 0.0
    for i in range(nrf):
        q = _distance(xn, Q, F, k, i, diag, dx, Dd)
        w, _, _ = _kernel(q, kern)
        if w > W_UPDATE and I[k, i, ITRUST] != 0:
            y_r, _ = _rf_prediction(V, S, F, I, k, i, xn, z, s, xu)
            sw += w
            sy += w * y_r
            var = _rf_scale(V, S, I, k, i, n)
            if var >= 0.0:
                swv += w
                svar += w * var
                if w > wv_max:
                    wv_max = w
    if sw > 0.0 and wv_max > w_gen:
        return sy / sw, svar / swv
    return 0.0, -1.0


@njit(cache=True, error_model="numpy", inline="always")
def _ddJ1_dwdw(V, k, i, n, nreg, w, e2, e_cv2, h, W, E, ws):
    """Second derivative of the leave-one-out cost J1 with respect to the weight w, the
    curvature the meta-learning step needs (LWPR C library v1.2.6)."""
    sPse = 0.0
    for j in range(nreg):
        sPse += V[k, i, VS, j] * ws[5 * n + 7, j]
    d2 = 2.0 * (e2 * h / w - e_cv2 / W) + E / (W * W)
    for j in range(nreg):
        d2 += 4.0 * (ws[5 * n + 7, j] / W + ws[5 * n + 6, j] * sPse) * V[k, i, VHH, j]
    return d2 / W


@njit(cache=True, error_model="numpy", inline="always")
def _meta_step(F, k, i, r, m, g, ddJ, meta_rate, trans):
    """Incremental delta-bar-delta step (Sutton 1992) of metric element (r, m) of RF i:
    the log learning rate b moves against g h, clipped as the LWPR C library v1.2.6 does
    (step to +-0.1, b to +-10, the memory term's factor to >= 0)."""
    aux = meta_rate * trans * g * F[k, i, FH, r, m]
    if aux > 0.1:
        aux = 0.1
    elif aux < -0.1:
        aux = -0.1
    bb = F[k, i, FB, r, m] - aux
    if bb > 10.0:
        bb = 10.0
    elif bb < -10.0:
        bb = -10.0
    F[k, i, FB, r, m] = bb
    al = np.exp(bb)
    F[k, i, FALPHA, r, m] = al
    aux = 1.0 - al * ddJ * trans
    if aux < 0.0:
        aux = 0.0
    F[k, i, FH, r, m] = F[k, i, FH, r, m] * aux - al * trans * g


@njit(cache=True, error_model="numpy", inline="always")
def _update_metric_diag(F, V, Q, k, i, n, nreg, w, wW, dwdq, ddwdqdq, dJ1dw, e2, e_cv2, h, W, E,
                        trans, meta, meta_rate, pen2, ws):
    """diag_only metric step, one fused pass per diagonal element; returns a check sum.

    Each element only depends on its own values and on max|M| (taken first),
    so fusing the library's separate loops gives bit-identical results. The
    check sum (of D_rr >= 0, alpha_rr >= 0 and h_rr^2) is finite only if every
    value written is (M_rr through D_rr = M_rr^2, b_rr through alpha_rr = exp(b_rr)).
    """
    chk = 0.0
    ddJ1dwdw = 0.0
    if meta:
        ddJ1dwdw = _ddJ1_dwdw(V, k, i, n, nreg, w, e2, e_cv2, h, W, E, ws)
    maxM = 0.0
    for r in range(n):
        am = abs(F[k, i, FM, r, r])
        if am > maxM:
            maxM = am
    for r in range(n):
        dxr = ws[5 * n + 8, r]
        Mrr = F[k, i, FM, r, r]
        Drr = F[k, i, FD, r, r]
        aux = 2.0 * Mrr
        dqdM = dxr * dxr * aux
        dwdM = dqdM * dwdq
        g = wW * (pen2 * Drr * aux) + dwdM * dJ1dw
        if meta:
            ddwdMdM = ddwdqdq * dqdM * dqdM + 2.0 * dwdq * dxr * dxr
            ddJ = wW * (pen2 * (2.0 * Drr + aux * aux)) + ddwdMdM * dJ1dw + dwdM * dwdM * ddJ1dwdw
            _meta_step(F, k, i, r, r, g, ddJ, meta_rate, trans)
        dM = F[k, i, FALPHA, r, r] * trans * g
        if dM > 0.1 * maxM:
            F[k, i, FALPHA, r, r] *= 0.5
        else:
            Mrr -= dM
            F[k, i, FM, r, r] = Mrr
        Drr = Mrr * Mrr
        F[k, i, FD, r, r] = Drr
        Q[k, i, QDG, r] = Drr
        chk += Drr + F[k, i, FALPHA, r, r]
        if meta:
            hh = F[k, i, FH, r, r]
            chk += hh * hh
    return chk


@njit(cache=True, error_model="numpy", inline="always")
def _update_metric(F, V, S, I, Q, k, i, xn, w, dwdq, ddwdqdq, e_cv, e, par, ws):
    """Distance-metric update of one RF; returns a check sum of the values written
    (finite only if they all are; the full metric's D, M, alpha, b, h excepted,
    see ``_metric_finite``).

    The gradient step on M (D = M'M) of Vijayakumar, D'Souza & Schaal (2005),
    in the form and order of ``lwpr_aux_update_distance_metric`` (LWPR C
    library v1.2.6), with its optional incremental delta-bar-delta meta step.
    """
    n = xn.shape[0]
    nreg = I[k, i, INREG]
    diag_only = par[P_DIAG_ONLY] != 0.0
    meta = par[P_META] != 0.0
    penalty = par[P_PENALTY] / n

    for j in range(nreg):
        ws[5 * n + 5, j] = V[k, i, VN, j] * (1.0 - V[k, i, VLAM, 0]) > 0.1
    if not ws[5 * n + 5, 0]:
        return 0.0
    chk = 0.0
    e2 = e * e
    e_cv2 = e_cv * e_cv
    h = 0.0
    for j in range(nreg):
        if ws[5 * n + 5, j]:
            h += V[k, i, VS, j] * V[k, i, VS, j] / V[k, i, VSS2, j]
    h *= w
    W = V[k, i, VSW, 0]
    if nreg == 1:
        E = V[k, i, VSE, 0]
    elif V[k, i, VN, nreg - 1] > 2.0 * n:
        E = V[k, i, VSE, nreg - 1]
    else:
        E = V[k, i, VSE, nreg - 2]
    trans = S[k, i, SSE2] / (E + 1e-10)
    trans *= trans
    trans *= trans
    if trans > 1.0:
        trans = 1.0
    dJ1dw = -E / W + e_cv2
    for j in range(nreg):
        if ws[5 * n + 5, j]:
            ws[5 * n + 6, j] = V[k, i, VS, j] / V[k, i, VSS2, j]
            ws[5 * n + 7, j] = e * ws[5 * n + 6, j]
            dJ1dw -= 2.0 * ws[5 * n + 7, j] * V[k, i, VHH, j] + 2.0 * ws[5 * n + 6, j] * ws[5 * n + 6, j] * V[k, i, VRR, j]
        else:
            ws[5 * n + 6, j] = 0.0
            ws[5 * n + 7, j] = 0.0
    dJ1dw /= W
    wW = w / W
    for j in range(n):
        ws[5 * n + 8, j] = xn[j] - Q[k, i, QC, j]
    pen2 = penalty + penalty

    if diag_only:
        chk = _update_metric_diag(F, V, Q, k, i, n, nreg, w, wW, dwdq, ddwdqdq, dJ1dw, e2,
                                  e_cv2, h, W, E, trans, meta, par[P_META_RATE], pen2, ws)
    else:
        # derivatives of w and of the penalty J2 with respect to M (upper triangle)
        for r in range(n):
            for m in range(r, n):
                sum_aux = 0.0
                sum_aux1 = 0.0
                dq = 0.0
                for a in range(r, n):
                    M_ra = F[k, i, FM, r, a]
                    dq += ws[5 * n + 8, a] * M_ra
                    sum_aux += F[k, i, FD, a, m] * M_ra
                    if meta:
                        if a == m:
                            sum_aux1 += 2.0 * M_ra * M_ra
                        else:
                            sum_aux1 += M_ra * M_ra
                if meta:
                    dq *= 2.0 * ws[5 * n + 8, m]
                    ws[n + 5 + r, m] = dq * dwdq
                    ws[3 * n + 5 + r, m] = ddwdqdq * dq * dq + 2.0 * dwdq * ws[5 * n + 8, m] * ws[5 * n + 8, m]
                    ws[4 * n + 5 + r, m] = 2.0 * pen2 * (F[k, i, FD, m, m] + sum_aux1)
                else:
                    ws[n + 5 + r, m] = 2.0 * ws[5 * n + 8, m] * dq * dwdq
                ws[2 * n + 5 + r, m] = 2.0 * pen2 * sum_aux

        # one-sided safeguard uses max |M| before any element changes
        maxM = 0.0
        for r in range(n):
            for m in range(r, n):
                am = abs(F[k, i, FM, r, m])
                if am > maxM:
                    maxM = am
        for r in range(n):
            for m in range(r, n):
                ws[2 * n + 5 + r, m] = wW * ws[2 * n + 5 + r, m] + ws[n + 5 + r, m] * dJ1dw

        if meta:
            ddJ1dwdw = _ddJ1_dwdw(V, k, i, n, nreg, w, e2, e_cv2, h, W, E, ws)
            meta_rate = par[P_META_RATE]
            for r in range(n):
                for m in range(r, n):
                    g = ws[2 * n + 5 + r, m]
                    dwm = ws[n + 5 + r, m]
                    ddJ = wW * ws[4 * n + 5 + r, m] + ws[3 * n + 5 + r, m] * dJ1dw + dwm * dwm * ddJ1dwdw
                    # incremental delta-bar-delta (Sutton 1992) with the library's clips
                    _meta_step(F, k, i, r, m, g, ddJ, meta_rate, trans)

        for r in range(n):
            for m in range(r, n):
                dM = F[k, i, FALPHA, r, m] * trans * ws[2 * n + 5 + r, m]
                if dM > 0.1 * maxM:
                    F[k, i, FALPHA, r, m] *= 0.5
                else:
                    F[k, i, FM, r, m] -= dM

        # D = M'M (lower triangle computed, mirrored)
        for j in range(n):
            for a in range(j, n):
                acc = 0.0
                for b in range(j + 1):
                    acc += F[k, i, FM, b, a] * F[k, i, FM, b, j]
                F[k, i, FD, a, j] = acc
                F[k, i, FD, j, a] = acc
            Q[k, i, QDG, j] = F[k, i, FD, j, j]

    for j in range(nreg):
        if ws[5 * n + 5, j]:
            hv = V[k, i, VLAM, j] * V[k, i, VHH, j] + (w / (1.0 - h)) * V[k, i, VS, j] * e_cv * trans
            rv = V[k, i, VLAM, j] * V[k, i, VRR, j] + (w * w * e_cv2 / (1.0 - h)) * V[k, i, VS, j] * V[k, i, VS, j] * trans
            V[k, i, VHH, j] = hv
            V[k, i, VRR, j] = rv
            chk += hv * hv + rv * rv
    return chk


@njit(cache=True, error_model="numpy", inline="always")
def _update_rf(F, V, S, I, Q, k, i, xn, yn, w, dwdq, ddwdqdq, par, ws, y_ref, var_ref):
    """Update RF i of output k with one sample; returns (y_rf, check sum).

    Weighted means, incremental PLS, distance metric, a new PLS direction, then
    counts and forgetting, in the order of ``lwpr_aux_update_one`` (LWPR C
    library v1.2.6).

    The check sum adds values >= 0 and squares of signed values so that it is
    finite only if every value the update writes is finite (conservatively, it
    also overflows if a signed value exceeds ~1e154): var_x (which covers
    mean_x, through (x - mean_x)^2), beta0, the sums of squares of SXresYres
    (which cover U), SSs2, SSYres, beta, the last row of P (P covers SSXres; its
    other rows enter the re-projected s), SSp, s, the error sums, y_rf, the
    robust statistics and the metric's sum. sum_w, n,
    lambda and a new direction are finite by construction (bounded recursions
    of finite values); the full metric is checked by ``_metric_finite``.
    """
    n = xn.shape[0]
    chk = 0.0

    nreg = I[k, i, INREG]

    clip = par[P_CLIP]
    if clip > 0.0:
        # opt-in robust mode: clip the target at clip * (residual RMS) around
        # the RF's own pre-update prediction once it has a residual scale,
        # else around the model's prediction with the pooled scale
        if I[k, i, ITRUST] != 0:
            y_old, _ = _rf_prediction(V, S, F, I, k, i, xn, ws[n], ws[n + 1], ws[n + 4])
            var = _rf_scale(V, S, I, k, i, n)
            if var >= 0.0:
                yn = _clip(yn, y_old, var, clip)
            elif var_ref >= 0.0:
                yn = _clip(yn, y_ref, var_ref, clip)
            res = yn - y_old
            lam1 = V[k, i, VLAM, 0]
            S[k, i, SRE] = lam1 * S[k, i, SRE] + w * res * res
            S[k, i, SRW] = lam1 * S[k, i, SRW] + w
            S[k, i, SRN] = lam1 * S[k, i, SRN] + 1.0
            chk += S[k, i, SRE] + S[k, i, SRW]
        elif var_ref >= 0.0:
            yn = _clip(yn, y_ref, var_ref, clip)

    # weighted means (old V[k, i, VSW, 0], old lambda[0])
    swl = V[k, i, VSW, 0] * V[k, i, VLAM, 0]
    inv_fac = 1.0 / (swl + w)
    for j in range(n):
        mx = (swl * V[k, i, VMX, j] + w * xn[j]) * inv_fac
        V[k, i, VMX, j] = mx
        zz = xn[j] - mx
        ws[n, j] = zz
        vx = (swl * V[k, i, VVX, j] + w * zz * zz) * inv_fac
        V[k, i, VVX, j] = vx
        chk += vx
    beta0 = (swl * S[k, i, SB0] + w * yn) * inv_fac
    S[k, i, SB0] = beta0
    chk += beta0 * beta0
    r = yn - beta0

    # PLS projections with the old U, P, keeping every residual z_j
    for a in range(n):
        ws[0 + 0, a] = ws[n, a]
    for j in range(nreg):
        acc = 0.0
        for a in range(n):
            acc += F[k, i, FU, j, a] * ws[0 + j, a]
        V[k, i, VS, j] = acc
        if j < nreg - 1:
            for a in range(n):
                ws[0 + j + 1, a] = ws[0 + j, a] - F[k, i, FP, j, a] * acc
    # cumulative predictions and CV residuals (old beta), activation sums, targets
    yres = 0.0
    for j in range(nreg):
        yres = V[k, i, VBETA, j] * V[k, i, VS, j] + yres
        V[k, i, VSW, j] = V[k, i, VSW, j] * V[k, i, VLAM, j] + w
        ws[n + 2, j] = r - yres
    ws[n + 3, 0] = r
    for j in range(nreg - 1):
        ws[n + 3, j + 1] = ws[n + 2, j]
    # sufficient statistics, U, beta, P per direction; then SSp
    ws2 = 0.0
    for j in range(nreg):
        lam_slow = 0.9 + 0.1 * V[k, i, VLAM, j]
        wyt = w * ws[n + 3, j]
        wsj = w * V[k, i, VS, j]
        unorm = 0.0
        for a in range(n):
            hv = F[k, i, FSXY, j, a] * lam_slow + wyt * ws[0 + j, a]
            F[k, i, FSXY, j, a] = hv
            unorm += hv * hv
        chk += unorm
        if unorm > 1e-24:
            unorm = 1.0 / np.sqrt(unorm)
            for a in range(n):
                F[k, i, FU, j, a] = unorm * F[k, i, FSXY, j, a]
        V[k, i, VSS2, j] = V[k, i, VLAM, j] * V[k, i, VSS2, j] + V[k, i, VS, j] * wsj
        V[k, i, VSSY, j] = V[k, i, VLAM, j] * V[k, i, VSSY, j] + ws[n + 3, j] * wsj
        for a in range(n):
            F[k, i, FSSX, j, a] = V[k, i, VLAM, j] * F[k, i, FSSX, j, a] + wsj * ws[0 + j, a]
        inv = 1.0 / V[k, i, VSS2, j]
        bj = V[k, i, VSSY, j] * inv
        V[k, i, VBETA, j] = bj
        chk += V[k, i, VSS2, j] + V[k, i, VSSY, j] * V[k, i, VSSY, j] + bj * bj
        for a in range(n):
            F[k, i, FP, j, a] = inv * F[k, i, FSSX, j, a]
        if j == nreg - 1:
            # rows j < nreg - 1 of P are covered by the re-projection below (a
            # non-finite P_j makes s_{j+1} non-finite); the last row is not used there
            for a in range(n):
                pa = F[k, i, FP, j, a]
                chk += pa * pa
        ws2 += wsj * wsj * inv
    S[k, i, SSP] = V[k, i, VLAM, nreg - 1] * S[k, i, SSP] + ws2
    chk += S[k, i, SSP]
    # re-project with the new U, P
    _project_rf(ws[n], F, k, i, nreg, V[k, i, VS], ws[n + 4])
    for j in range(nreg):
        chk += V[k, i, VS, j] * V[k, i, VS, j]
    # residual with the R' rule (old n of the last direction)
    ypred = 0.0
    if V[k, i, VN, nreg - 1] > 2.0 * n:
        for j in range(nreg):
            ypred += V[k, i, VBETA, j] * V[k, i, VS, j]
        e_cv_r = ws[n + 2, nreg - 1]
    else:
        for j in range(nreg - 1):
            ypred += V[k, i, VBETA, j] * V[k, i, VS, j]
        # nIn = 1: R' = 0, where the C library reads e_cv[-1] (out of bounds, unused
        # before the metric gate opens); taking r is a project choice
        e_cv_r = ws[n + 2, nreg - 2] if nreg >= 2 else r
    e = r - ypred
    # error accumulation, once n_1 (1 - lambda_1) > 0.1
    if V[k, i, VN, 0] * (1.0 - V[k, i, VLAM, 0]) > 0.1:
        S[k, i, SSE2] = S[k, i, SSE2] * V[k, i, VLAM, nreg - 1] + w * e * e
        chk += S[k, i, SSE2]
        for j in range(nreg):
            V[k, i, VSE, j] = V[k, i, VSE, j] * V[k, i, VLAM, j] + w * ws[n + 2, j] * ws[n + 2, j]
            chk += V[k, i, VSE, j]
    y_rf = ypred + beta0
    chk += y_rf * y_rf
    # trustworthy once the old n_1 > 2 n_in; never reset
    if V[k, i, VN, 0] > 2.0 * n:
        I[k, i, ITRUST] = 1

    if par[P_UPDATE_D] != 0.0:
        chk += _update_metric(F, V, S, I, Q, k, i, xn, w, dwdq, ddwdqdq, e_cv_r, e, par, ws)

    # add a PLS direction
    if nreg < n:
        mse_r = V[k, i, VSE, nreg - 1] / V[k, i, VSW, nreg - 1] + 1e-10
        mse_r1 = V[k, i, VSE, nreg - 2] / V[k, i, VSW, nreg - 2] + 1e-10
        if (mse_r < par[P_ADD_THR] * mse_r1 and V[k, i, VN, nreg - 1] > 0.99 * V[k, i, VN, 0]
                and V[k, i, VN, nreg - 1] * (1.0 - V[k, i, VLAM, nreg - 1]) > 0.5):
            jn = nreg
            for a in range(n):
                F[k, i, FU, jn, a] = 0.0
                F[k, i, FP, jn, a] = 0.0
                F[k, i, FSXY, jn, a] = 0.0
                F[k, i, FSSX, jn, a] = 0.0
            for f in range(N_VEC):
                if f != VMX and f != VVX:
                    V[k, i, f, jn] = 0.0
            F[k, i, FU, jn, jn] = 1.0
            F[k, i, FP, jn, jn] = 1.0
            V[k, i, VSS2, jn] = par[P_INIT_S2]
            V[k, i, VSW, jn] = 1e-10
            V[k, i, VLAM, jn] = par[P_INIT_LAMBDA]
            nreg += 1
            I[k, i, INREG] = nreg
            S[k, i, SSP] = 0.0
    # counts and forgetting
    tau = par[P_TAU_LAMBDA]
    lfin = par[P_FINAL_LAMBDA]
    for j in range(nreg):
        V[k, i, VN, j] = V[k, i, VN, j] * V[k, i, VLAM, j] + 1.0
        V[k, i, VLAM, j] = tau * V[k, i, VLAM, j] + lfin * (1.0 - tau)
    return y_rf, chk


@njit(cache=True, error_model="numpy", inline="always")
def _metric_finite(F, k, i, n, meta):
    """Whether D, M, alpha (and b, h when ``meta``) of RF i are finite (full-metric case).

    The diagonal case folds this check into the update (``_update_metric_diag``);
    a full metric update costs O(n^3), this scan O(n^2). ``v - v == 0`` is false
    exactly for inf and NaN.
    """
    ok = True
    last = FH if meta else FALPHA
    for f in range(FD, last + 1):
        for r in range(n):
            for a in range(n):
                v = F[k, i, f, r, a]
                ok &= (v - v) == 0.0
    return ok


@njit(cache=True, error_model="numpy")
def _scan(xn, Q, F, k, nrf, diag, kern, dx, Dd, wbuf):
    """Activations (w, w', w'') of all RFs of output k into wbuf; returns the top two.

    The running top-2 uses strict comparisons over *all* RFs, including those
    below the update threshold, as in the LWPR C library v1.2.6.
    """
    w_max = 0.0
    w_sec = 0.0
    i_max = -1
    i_sec = -1
    n = xn.shape[0]
    for i in range(nrf):
        # the diagonal distance and the kernel are written out here: calls to
        # small compiled helpers cost more than the arithmetic in this loop
        if diag:
            q = 0.0
            for a in range(n):
                d = xn[a] - Q[k, i, QC, a]
                q += d * (Q[k, i, QDG, a] * d)
        else:
            q = _distance(xn, Q, F, k, i, diag, dx, Dd)
        if kern == KERNEL_GAUSSIAN:
            w = np.exp(-0.5 * q)
            dwdq = -0.5 * w
            ddwdqdq = 0.25 * w
        else:
            t = 1.0 - 0.25 * q
            if t < 0.0:
                w = 0.0
                dwdq = 0.0
                ddwdqdq = 0.0
            else:
                w = t * t
                dwdq = -0.5 * t
                ddwdqdq = 0.125
        wbuf[0, i] = w
        wbuf[1, i] = dwdq
        wbuf[2, i] = ddwdqdq
        if w > w_sec:
            if w > w_max:
                i_sec = i_max
                w_sec = w_max
                i_max = i
                w_max = w
            else:
                i_sec = i
                w_sec = w
    return i_max, i_sec, w_max, w_sec


@njit(cache=True, error_model="numpy")
def _update_sample(x, y, F, V, S, I, Q, cnt, mstat, par, init, norm_in, norm_out, yp, ws,
                   wbuf):
    """One full update(x, y) of all outputs (``lwpr_update`` of the LWPR C library v1.2.6).

    Returns OK; BAD_SCALE (nothing written) if the normalised sample overflows;
    NONFINITE if some value written is not finite (the caller rolls back).
    """
    n = x.shape[0]
    nout = y.shape[0]
    xn = ws[5 * n + 9]
    dx = ws[5 * n + 10]
    Dd = ws[5 * n + 11]
    ok = True
    for j in range(n):
        v = x[j] / norm_in[j]
        xn[j] = v
        ok &= (v - v) == 0.0
    for k in range(nout):
        v = y[k] / norm_out[k]
        ok &= (v - v) == 0.0
    if not ok:
        return BAD_SCALE
    # model statistics of the raw input (informational)
    nd = mstat[0]
    inv_n1 = 1.0 / (nd + 1.0)
    mstat[0] = nd + 1.0
    for j in range(n):
        mx = (mstat[1 + j] * nd + x[j]) * inv_n1
        mstat[1 + j] = mx
        aux = x[j] - mx
        v = (mstat[1 + n + j] * nd + aux * aux) * inv_n1
        mstat[1 + n + j] = v
        ok &= (mx - mx) == 0.0
        ok &= (v - v) == 0.0
    full = par[P_DIAG_ONLY] == 0.0
    meta = par[P_META] != 0.0
    update_D = par[P_UPDATE_D] != 0.0
    kern = int(par[P_KERNEL])
    diag = par[P_DIAG_D] != 0.0
    max_rfs = int(par[P_MAX_RFS])
    for k in range(nout):
        yn = y[k] / norm_out[k]
        nrf = cnt[k, 0]
        yp_sum = 0.0
        sw = 0.0
        y_ref, var_ref = 0.0, -1.0
        if par[P_CLIP] > 0.0:
            y_ref, var_ref = _robust_reference(F, V, S, I, Q, k, nrf, xn, diag, kern,
                                               par[P_W_GEN], ws)
        # activations of every RF first, with the pre-update metrics: an RF's
        # update never changes another RF's D, so this equals the library's
        # interleaved loop, and the tight scan is faster
        i_max, i_sec, w_max, w_sec = _scan(xn, Q, F, k, nrf, diag, kern, dx, Dd, wbuf)
        for i in range(nrf):
            w = wbuf[0, i]
            if w > W_UPDATE:
                S[k, i, SW] = w
                y_rf, chk = _update_rf(F, V, S, I, Q, k, i, xn, yn, w, wbuf[1, i], wbuf[2, i],
                                       par, ws, y_ref, var_ref)
                ok &= (chk - chk) == 0.0
                if full and update_D:
                    ok &= _metric_finite(F, k, i, n, meta)
                if I[k, i, ITRUST] != 0:
                    yp_sum += w * y_rf
                    sw += w
            else:
                S[k, i, SW] = 0.0
        v = (yp_sum / sw if sw > 0.0 else 0.0) * norm_out[k]
        yp[k] = v
        ok &= (v - v) == 0.0
        # add XOR prune
        if w_max <= par[P_W_GEN]:
            if max_rfs <= 0 or nrf < max_rfs:
                tmpl = -1
                if w_max > 0.1 * par[P_W_GEN] and I[k, i_max, ITRUST] != 0:
                    tmpl = i_max
                _init_rf(F, V, S, I, Q, k, nrf, xn, yn, tmpl, par, init)
                cnt[k, 0] = nrf + 1
            else:
                cnt[k, 2] += 1
        elif w_sec > par[P_W_PRUNE]:
            tr_max = 0.0
            tr_sec = 0.0
            for j in range(n):
                tr_max += F[k, i_max, FD, j, j]
                tr_sec += F[k, i_sec, FD, j, j]
            # the C library removes the wider RF (smaller trace); ties remove i_sec
            prune = i_max if tr_max < tr_sec else i_sec
            last = nrf - 1
            if prune < last:
                F[k, prune] = F[k, last]
                V[k, prune] = V[k, last]
                Q[k, prune] = Q[k, last]
                S[k, prune] = S[k, last]
                I[k, prune] = I[k, last]
            cnt[k, 0] = last
            cnt[k, 1] += 1
    return OK if ok else NONFINITE


@njit(cache=True, error_model="numpy")
def all_finite(X, Y):
    """Whether every entry of the 2-D arrays X and Y is finite (one pass, no temporaries)."""
    ok = True
    for t in range(X.shape[0]):
        for j in range(X.shape[1]):
            v = X[t, j]
            ok &= (v - v) == 0.0
        for j in range(Y.shape[1]):
            v = Y[t, j]
            ok &= (v - v) == 0.0
    return ok


@njit(cache=True, error_model="numpy")
def journal_append(J, j0, X, Y):
    """Copy rows (X, Y) into rows j0.. of the journal J (x then y per row, see
    ``_lwpr_guard``); False, and nothing written, if they do not fit."""
    m = X.shape[0]
    if j0 + m > J.shape[0]:
        return False
    n = X.shape[1]
    for t in range(m):
        for j in range(n):
            J[j0 + t, j] = X[t, j]
        for j in range(Y.shape[1]):
            J[j0 + t, n + j] = Y[t, j]
    return True


@njit(cache=True, error_model="numpy")
def _workspace(n):
    """Scratch rows of one update; every entry is written before it is read."""
    return np.zeros((5 * n + 12, n))


@njit(cache=True, error_model="numpy")
def _has_room(cnt, cap):
    for k in range(cnt.shape[0]):
        if cnt[k, 0] >= cap:
            return False
    return True


@njit(cache=True, error_model="numpy")
def update_one(x, y, F, V, S, I, Q, cnt, mstat, par, init, norm_in, norm_out, yp, ws, wbuf, J,
               jpos):
    """Validated single update with caller-owned scratch ``ws`` and ``wbuf``.

    On success the sample is appended to the journal ``J`` (row ``jpos``: x then
    y, see ``_lwpr_guard``) and OK is returned.  Otherwise the state is untouched
    for BAD_X, BAD_Y, FULL (grow the store), WS_SMALL (``wbuf`` must have at least
    ``cap`` columns), JOURNAL_FULL (no row ``jpos``) and BAD_SCALE, and must be
    rolled back for NONFINITE.
    """
    for j in range(x.shape[0]):
        if not np.isfinite(x[j]):
            return BAD_X
    for j in range(y.shape[0]):
        if not np.isfinite(y[j]):
            return BAD_Y
    if not _has_room(cnt, F.shape[1]):
        return FULL
    if wbuf.shape[1] < F.shape[1]:
        return WS_SMALL
    if jpos >= J.shape[0]:
        return JOURNAL_FULL
    code = _update_sample(x, y, F, V, S, I, Q, cnt, mstat, par, init, norm_in, norm_out, yp,
                          ws, wbuf)
    if code == OK:
        n = x.shape[0]
        for j in range(n):
            J[jpos, j] = x[j]
        for j in range(y.shape[0]):
            J[jpos, n + j] = y[j]
    return code


@njit(cache=True, error_model="numpy")
def update_stream(X, Y, start, F, V, S, I, Q, cnt, mstat, par, init, norm_in, norm_out, Yp):
    """Update rows start.. of (X, Y) in order; returns (first row not processed, code).

    Stops early when some output's store is full (code FULL: the caller grows
    the capacity and resumes), or at a row whose update is BAD_SCALE or
    NONFINITE (the caller rolls the whole call back).  Inputs must be finite.
    """
    ws = _workspace(X.shape[1])
    cap = F.shape[1]
    wbuf = np.empty((3, cap))
    for t in range(start, X.shape[0]):
        if not _has_room(cnt, cap):
            return t, FULL
        code = _update_sample(X[t], Y[t], F, V, S, I, Q, cnt, mstat, par, init, norm_in,
                              norm_out, Yp[t], ws, wbuf)
        if code != OK:
            return t, code
    return X.shape[0], OK
