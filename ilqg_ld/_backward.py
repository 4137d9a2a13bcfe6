"""Riccati backward pass with box-QP and noise terms, compiled with numba.

Box-DDP gains and value update of Tassa, Mansard & Todorov (2014), regularisation of Tassa,
Erez & Todorov (2012), control-dependent noise terms of Todorov & Li (2005); the
state-dependent (D_i) noise terms are the project's generalisation.

The matrices are tiny (n_x, n_u ≲ 10) and there are T of them in sequence, so explicit
loops in one compiled function beat both NumPy (call overhead per step) and BLAS.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ._boxqp import box_qp_core, chol_solve, chol_sub

__all__ = ["BackwardResult", "backward_pass", "adjoint_gradient"]

# status codes of the compiled kernel
OK = 0
CHOLESKY_FAILED = 1
QP_FAILED = 2
NON_FINITE = 3


@njit(cache=True, error_model="numpy")
def _backward_kernel(A, B, lx, lu, lxx, lux, luu, lfx, lfxx, lcost, U, u_min, u_max, bounded,
                     lam, reg_state, nc, nC, nD, qp_max_iter, qp_min_grad, qp_min_rel_improve,
                     qp_step_dec, qp_min_step, qp_armijo, k, K, Vx, Vxx, free_out, out):
    T, n, m = B.shape
    p = nc.shape[1]
    for i in range(n):
        Vx[T, i] = lfx[i]
        for j in range(n):
            Vxx[T, i, j] = lfxx[i, j]
    dV1 = 0.0
    dV2 = 0.0
    v0 = lcost[T]
    n_clamped_total = 0
    q0_total = 0.0
    Qx = np.empty(n)
    Qu = np.empty(m)
    Qxx = np.empty((n, n))
    Qux = np.empty((m, n))
    Quu = np.empty((m, m))
    Qux_r = np.empty((m, n))
    Quu_r = np.empty((m, m))
    VA = np.empty((n, n))
    VB = np.empty((n, m))
    Vc = np.empty(n)
    VC = np.empty((n, m))
    VD = np.empty((n, n))
    L = np.zeros((m, m))
    kprev = np.zeros(m)
    kt = np.empty(m)
    free = np.empty(m, dtype=np.bool_)
    lo = np.empty(m)
    hi = np.empty(m)
    rhs = np.empty(m)
    sol = np.empty(m)
    Quu_k = np.empty(m)
    QuuK = np.empty((m, n))
    Kl = np.empty((m, n))
    W = np.empty((n, n))
    qp_work = np.empty((5, m))
    qp_bwork = np.empty((2, m), dtype=np.bool_)
    qp_count = np.zeros(1)
    n_qp = 0
    for t in range(T - 1, -1, -1):
        # Loops are ordered so the innermost index writes independent accumulators (no
        # serial add chain): at these tiny sizes the kernel is latency-bound otherwise.
        for i in range(n):
            for j in range(n):
                VA[i, j] = 0.0
            for j in range(m):
                VB[i, j] = 0.0
            for q in range(n):
                v = Vxx[t + 1, i, q]
                for j in range(n):
                    VA[i, j] += v * A[t, q, j]
                for j in range(m):
                    VB[i, j] += v * B[t, q, j]
        for i in range(n):
            Qx[i] = lx[t, i]
            for j in range(n):
                Qxx[i, j] = lxx[t, i, j]
        for i in range(m):
            Qu[i] = lu[t, i]
            for j in range(n):
                Qux[i, j] = lux[t, i, j]
            for j in range(m):
                Quu[i, j] = luu[t, i, j]
        for q in range(n):
            vq = Vx[t + 1, q]
            for i in range(n):
                a = A[t, q, i]
                Qx[i] += a * vq
                for j in range(n):
                    Qxx[i, j] += a * VA[q, j]
            for i in range(m):
                b = B[t, q, i]
                Qu[i] += b * vq
                for j in range(n):
                    Qux[i, j] += b * VA[q, j]
                for j in range(m):
                    Quu[i, j] += b * VB[q, j]
        # exact symmetry of Aᵀ V' A and Bᵀ V' B (V' is symmetric up to rounding)
        for i in range(n):
            for j in range(i + 1, n):
                s = 0.5 * (Qxx[i, j] + Qxx[j, i])
                Qxx[i, j] = s
                Qxx[j, i] = s
        for i in range(m):
            for j in range(i + 1, m):
                s = 0.5 * (Quu[i, j] + Quu[j, i])
                Quu[i, j] = s
                Quu[j, i] = s
        # noise terms: expectation of ½ (c + Cδu + Dδx)ᵀ V' (c + Cδu + Dδx) per channel
        q0 = 0.0
        for c in range(p):
            for i in range(n):
                s = 0.0
                for q in range(n):
                    s += Vxx[t + 1, i, q] * nc[t, c, q]
                Vc[i] = s
                for j in range(m):
                    s = 0.0
                    for q in range(n):
                        s += Vxx[t + 1, i, q] * nC[t, c, q, j]
                    VC[i, j] = s
                for j in range(n):
                    s = 0.0
                    for q in range(n):
                        s += Vxx[t + 1, i, q] * nD[t, c, q, j]
                    VD[i, j] = s
            for i in range(n):
                q0 += 0.5 * nc[t, c, i] * Vc[i]
            for i in range(m):
                s = 0.0
                for q in range(n):
                    s += nC[t, c, q, i] * Vc[q]
                Qu[i] += s
                for j in range(m):
                    s = 0.0
                    for q in range(n):
                        s += nC[t, c, q, i] * VC[q, j]
                    Quu[i, j] += s
                for j in range(n):
                    s = 0.0
                    for q in range(n):
                        s += nC[t, c, q, i] * VD[q, j]
                    Qux[i, j] += s
            for i in range(n):
                s = 0.0
                for q in range(n):
                    s += nD[t, c, q, i] * Vc[q]
                Qx[i] += s
                for j in range(n):
                    s = 0.0
                    for q in range(n):
                        s += nD[t, c, q, i] * VD[q, j]
                    Qxx[i, j] += s
        # regularised copies (Tassa, Erez & Todorov 2012)
        for i in range(m):
            for j in range(m):
                Quu_r[i, j] = Quu[i, j]
            for j in range(n):
                Qux_r[i, j] = Qux[i, j]
        if lam > 0.0:
            if reg_state:
                # Ṽ = V' + λI in every term that contains V' (dynamics and noise channels)
                for i in range(m):
                    for j in range(m):
                        s = 0.0
                        for q in range(n):
                            s += B[t, q, i] * B[t, q, j]
                        for c in range(p):
                            for q in range(n):
                                s += nC[t, c, q, i] * nC[t, c, q, j]
                        Quu_r[i, j] += lam * s
                    for j in range(n):
                        s = 0.0
                        for q in range(n):
                            s += B[t, q, i] * A[t, q, j]
                        for c in range(p):
                            for q in range(n):
                                s += nC[t, c, q, i] * nD[t, c, q, j]
                        Qux_r[i, j] += lam * s
            else:
                for i in range(m):
                    Quu_r[i, i] += lam
        # gains: the unconstrained Newton step first; when it lies strictly inside the box
        # it is the box-QP minimiser (convex QP, no active bound), so the projected-Newton
        # iterations are skipped. Otherwise Tassa's box-QP, warm-started from k_{t+1}.
        for i in range(m):
            free[i] = True
        full_ok = chol_sub(Quu_r, free, L)
        if full_ok:
            for i in range(m):
                rhs[i] = Qu[i]
            chol_solve(L, m, rhs, sol)
            for i in range(m):
                kt[i] = -sol[i]
        elif not bounded:
            out[0] = CHOLESKY_FAILED
            out[1] = t
            return
        if bounded:
            interior = full_ok
            for i in range(m):
                lo[i] = u_min[i] - U[t, i]
                hi[i] = u_max[i] - U[t, i]
                if not (lo[i] < kt[i] < hi[i]):
                    interior = False
            if not interior:
                res = box_qp_core(Quu_r, Qu, lo, hi, kprev, qp_max_iter, qp_min_grad,
                                  qp_min_rel_improve, qp_step_dec, qp_min_step, qp_armijo, kt,
                                  free, L, qp_work, qp_bwork, qp_count)
                n_qp += 1
                if res < 1:
                    out[0] = QP_FAILED
                    out[1] = t
                    return
        nf = 0
        for i in range(m):
            k[t, i] = kt[i]
            free_out[t, i] = free[i]
            if free[i]:
                nf += 1
        n_clamped_total += m - nf
        for i in range(m):
            for j in range(n):
                Kl[i, j] = 0.0
        if nf > 0:
            for j in range(n):
                q = 0
                for i in range(m):
                    if free[i]:
                        rhs[q] = Qux_r[i, j]
                        q += 1
                chol_solve(L, nf, rhs, sol)
                q = 0
                for i in range(m):
                    if free[i]:
                        Kl[i, j] = -sol[q]
                        q += 1
        for i in range(m):
            for j in range(n):
                K[t, i, j] = Kl[i, j]
        # value update with the unregularised Q's, valid for any K, k (local buffers:
        # writing through the 3-D outputs inside these loops defeats LLVM's optimisation)
        for i in range(m):
            s = 0.0
            for j in range(m):
                s += Quu[i, j] * kt[j]
            Quu_k[i] = s
            for j in range(n):
                QuuK[i, j] = 0.0
            for q in range(m):
                w = Quu[i, q]
                for j in range(n):
                    QuuK[i, j] += w * Kl[q, j]
        for i in range(n):
            s = Qx[i]
            for a in range(m):
                s += Kl[a, i] * (Quu_k[a] + Qu[a]) + Qux[a, i] * kt[a]
            Vx[t, i] = s
        # V_xx = Qxx + KᵀQuuK + KᵀQux + QuxᵀK, then symmetrised ½(W + Wᵀ)
        for i in range(n):
            for j in range(n):
                W[i, j] = Qxx[i, j]
        for a in range(m):
            for i in range(n):
                ka = Kl[a, i]
                qa = Qux[a, i]
                for j in range(n):
                    W[i, j] += ka * (QuuK[a, j] + Qux[a, j]) + qa * Kl[a, j]
        for i in range(n):
            Vxx[t, i, i] = W[i, i]
            for j in range(i + 1, n):
                s = 0.5 * (W[i, j] + W[j, i])
                Vxx[t, i, j] = s
                Vxx[t, j, i] = s
        kQu = 0.0
        kQk = 0.0
        for i in range(m):
            kQu += kt[i] * Qu[i]
            kQk += kt[i] * Quu_k[i]
        dV1 += kQu
        dV2 += 0.5 * kQk
        v0 = lcost[t] + v0 + q0 + kQu + 0.5 * kQk
        q0_total += q0
        for i in range(m):
            kprev[i] = kt[i]
    # finiteness of everything the solver uses, and the gradient-test norm
    # g = mean_t max_i |k_ti| / (|U_ti| + 1) (Tassa's iLQG.m), without extra NumPy passes
    total = dV1 + dV2 + v0
    g_sum = 0.0
    for t in range(T):
        g_max = 0.0
        for i in range(m):
            total += k[t, i]
            r = abs(k[t, i]) / (abs(U[t, i]) + 1.0)
            if r > g_max:
                g_max = r
            for j in range(n):
                total += K[t, i, j]
        g_sum += g_max
    for i in range(n):
        total += Vx[0, i]
        for j in range(n):
            total += Vxx[0, i, j]
    out[0] = OK if np.isfinite(total) else NON_FINITE
    out[1] = -1
    out[2] = dV1
    out[3] = dV2
    out[4] = v0
    out[5] = n_clamped_total
    out[6] = q0_total
    out[7] = g_sum / T
    out[8] = n_qp
    out[9] = qp_count[0]


class BackwardResult(NamedTuple):
    """Output of :func:`backward_pass`."""

    ok: bool
    fail_reason: str        #: "" when ok, else "cholesky" / "box_qp" / "non_finite"
    fail_step: int
    k: np.ndarray           #: (T, n_u)
    K: np.ndarray           #: (T, n_u, n_x)
    Vx: np.ndarray          #: (T+1, n_x)
    Vxx: np.ndarray         #: (T+1, n_x, n_x)
    dV: np.ndarray          #: (2,) linear and quadratic expected-change terms
    v0: float               #: expected cost-to-go of the updated policy (with noise terms)
    noise_cost: float       #: ½ Σ_t Σ_i c_iᵀ V_xx,t+1 c_i, noise part of the expected cost
    free: np.ndarray        #: (T, n_u) bool, controls free in the box-QP
    n_clamped: int
    g_norm: float           #: mean_t max_i |k_ti| / (|U_ti| + 1), the gradient-test norm
    qp_solves: int = 0      #: time steps whose gains needed the box-QP iterations
    qp_iterations: int = 0  #: projected-Newton iterations of those box-QPs, summed


_EMPTY = {}
_SPECIALISED = {}
# Above these sizes full unrolling stops paying off; the generic kernel is used.
_MAX_SPECIAL_NX, _MAX_SPECIAL_NU = 12, 8


def _kernel_for(n, m):
    """The backward kernel compiled for fixed (n_x, n_u).

    With the dimensions as literal constants LLVM unrolls and vectorises the tiny inner
    loops, which makes a pass markedly faster (latency-bound otherwise). The specialised copy
    is generated from this module's source, so there is a single implementation; it is
    cached on disk like the casadi kernels.
    """
    key = (n, m)
    if key in _SPECIALISED:
        return _SPECIALISED[key]
    kernel = _backward_kernel
    if n <= _MAX_SPECIAL_NX and m <= _MAX_SPECIAL_NU:
        try:
            import inspect

            from ._codegen import load_generated

            src = inspect.getsource(_backward_kernel.py_func)
            line = "    T, n, m = B.shape\n"
            head = "@njit(cache=True, error_model=\"numpy\")\n"
            if src.count(line) == 1 and src.startswith(head):
                src = src.replace(line, f"    T = B.shape[0]\n    n = {n}\n    m = {m}\n")
                src = src.replace(head, "@njit(cache=CACHE, error_model=\"numpy\")\n", 1)
                header = ("import numpy as np\nfrom numba import njit\n"
                          "from ilqg_ld._boxqp import box_qp_core, chol_solve, chol_sub\n"
                          "from ilqg_ld._backward import OK, CHOLESKY_FAILED, QP_FAILED, "
                          "NON_FINITE\n\n\n")
                kernel = load_generated(header + src, f"backward_{n}x{m}")["_backward_kernel"]
        except (OSError, TypeError, KeyError):   # no source available: generic kernel
            kernel = _backward_kernel
    _SPECIALISED[key] = kernel
    return kernel


def _empty_noise(T, n, m):
    key = (T, n, m)
    if key not in _EMPTY:
        _EMPTY[key] = (np.zeros((T, 0, n)), np.zeros((T, 0, n, m)), np.zeros((T, 0, n, n)))
    return _EMPTY[key]


def backward_pass(d, lcost, U, u_min, u_max, bounded, lam, reg_type, noise_terms, options):
    """One Riccati sweep (Tassa, Mansard & Todorov 2014) at regularisation ``lam``.

    Parameters
    ----------
    d : Derivatives
        Dynamics and cost derivatives along the nominal trajectory.
    lcost : ndarray, shape (T+1,)
        Cost per step of the nominal trajectory (for the expected cost v⁰).
    U : ndarray, shape (T, n_u)
        Nominal controls (for the box-QP bounds ``u_min − U_t ≤ δu ≤ u_max − U_t``).
    u_min, u_max : ndarray, shape (n_u,)
    bounded : bool
        Use the box-QP (True) or plain Cholesky gains.
    lam : float
        Regularisation λ >= 0.
    reg_type : {"control", "state"}
    noise_terms : tuple (c, C, D) or None
        Scaled noise channels, shapes (T, p, n_x), (T, p, n_x, n_u), (T, p, n_x, n_x).
    options : SolverOptions
        Box-QP constants.

    Returns
    -------
    BackwardResult
    """
    T, n, m = d.B.shape
    # every entry is written by a successful pass
    k = np.empty((T, m))
    K = np.empty((T, m, n))
    Vx = np.empty((T + 1, n))
    Vxx = np.empty((T + 1, n, n))
    free = np.empty((T, m), dtype=np.bool_)
    out = np.zeros(10)
    nc, nC, nD = noise_terms if noise_terms is not None else _empty_noise(T, n, m)
    _kernel_for(n, m)(d.A, d.B, d.lx, d.lu, d.lxx, d.lux, d.luu, d.lfx, d.lfxx, lcost, U,
                     u_min, u_max, bool(bounded), float(lam), reg_type == "state", nc, nC, nD,
                     options.qp_max_iter, options.qp_min_grad, options.qp_min_rel_improve,
                     options.qp_step_dec, options.qp_min_step, options.qp_armijo,
                     k, K, Vx, Vxx, free, out)
    code = int(out[0])
    if code != OK:
        reason = {CHOLESKY_FAILED: "cholesky", QP_FAILED: "box_qp"}.get(code, "non_finite")
        for a in (k, K, Vx, Vxx):          # partly written: make the failure explicit
            a.fill(np.nan)
        return BackwardResult(False, reason, int(out[1]), k, K, Vx, Vxx,
                              np.full(2, np.nan), float("nan"), float("nan"), free, 0,
                              float("nan"))
    return BackwardResult(True, "", -1, k, K, Vx, Vxx, out[2:4].copy(), float(out[4]),
                          float(out[6]), free, int(out[5]), float(out[7]), int(out[8]),
                          int(out[9]))


@njit(cache=True, error_model="numpy")
def _adjoint_kernel(A, B, lx, lu, lfx, nc, nC, nD, Vxx, g):
    T, n, m = B.shape
    p = nc.shape[1]
    pv = lfx.copy()
    px = np.empty(n)
    Vc = np.empty(n)
    for t in range(T - 1, -1, -1):
        for i in range(m):
            s = lu[t, i]
            for q in range(n):
                s += B[t, q, i] * pv[q]
            g[t, i] = s
        for i in range(n):
            s = lx[t, i]
            for q in range(n):
                s += A[t, q, i] * pv[q]
            px[i] = s
        for c in range(p):
            # gradient of ½ cᵀ V' c through c(x, u) = c + C δu + D δx (V' held fixed)
            for i in range(n):
                s = 0.0
                for q in range(n):
                    s += Vxx[t + 1, i, q] * nc[t, c, q]
                Vc[i] = s
            for i in range(m):
                s = 0.0
                for q in range(n):
                    s += nC[t, c, q, i] * Vc[q]
                g[t, i] += s
            for i in range(n):
                s = 0.0
                for q in range(n):
                    s += nD[t, c, q, i] * Vc[q]
                px[i] += s
        for i in range(n):
            pv[i] = px[i]


def adjoint_gradient(d, noise_terms=None, Vxx=None):
    """Open-loop gradient ∇_U J by an adjoint sweep.

    It feeds the stationarity measure of :class:`Result` (a project choice).

    ``p_T = ℓ_f,x``; for t = T−1..0: ``g_t = ℓ_u + B_tᵀ p_{t+1}``, ``p_t = ℓ_x + A_tᵀ p_{t+1}``.

    Parameters
    ----------
    d : Derivatives
    noise_terms : tuple (c, C, D), optional
        With ``Vxx``, adds the gradient of the expected-cost surrogate
        ½ Σ cᵢᵀ V_xx,t+1 cᵢ (V_xx held fixed).
    Vxx : ndarray, shape (T+1, n_x, n_x), optional

    Returns
    -------
    ndarray, shape (T, n_u)
    """
    T, n, m = d.B.shape
    g = np.empty((T, m))
    if noise_terms is None or Vxx is None:
        nc, nC, nD = _empty_noise(T, n, m)
        Vxx = np.zeros((T + 1, n, n))
    else:
        nc, nC, nD = noise_terms
    _adjoint_kernel(d.A, d.B, d.lx, d.lu, np.ascontiguousarray(d.lfx), nc, nC, nD,
                    np.ascontiguousarray(Vxx), g)
    return g
