"""Compiled closed-loop explicit-Euler rollouts through an LWPR forward model
(or the sum of two, as in :class:`ilqg_ld.TwoRateLearner`).

The line search of iLQG on a learned model (``LearnedDynamics``) rolls the
model out for several step sizes alpha at once.  Done from Python, every time
step is one LWPR prediction call whose fixed cost (argument checks, dispatch,
rebuilding the per-RF slope tables) dominates.  Here the whole rollout, T steps
times all alphas, is one compiled call: the slope tables are built once (they
depend only on the model) and every step evaluates each RF's local model
exactly as ``_lwpr_predict.predict_batch`` does without confidences (cutoff 0:
the same normalisation, the same per-RF arithmetic, RFs summed in store
order), so a prediction inside the rollout is bit-identical to ``predict`` on
the same input.

Model layout: a second-order system with state x = (q, qdot), q in R^n_q with
n_q = n_out, and the LWPR input z = (q, qdot, u), so n_in = 2 n_q + n_u; LWPR
predicts qddot.  The step is explicit Euler, q+ = q + dt qdot,
qdot+ = qdot + dt qddot(z).

With a diagonal distance metric the RF loop runs over tables transposed to
(n_out, n_in, n_rf), which lets the compiler vectorise the distances and local
predictions across RFs; the per-RF operation order is unchanged, so the values
are the same as the RF-major loop of ``predict_batch``.  When every output holds
the same RF layout (same centres and metric diagonals, as LWPR builds them for
outputs trained on the same inputs with ``update_D`` off), the activations are
computed once per step for all outputs: the same operations on the same
numbers, so again bit-identical, at about two thirds of the cost.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._lwpr_kernels import P_DIAG_D, P_KERNEL, _distance, _kernel
from ._lwpr_predict import _rf_tables, same_rf_layout


@njit(cache=True, error_model="numpy")
def _step_tables(F, V, S, I, Q, cnt, par):
    """Per-call tables of one model: the RF tables and their RF-minor copies."""
    nout = cnt.shape[0]
    n = F.shape[-1]
    diag = par[P_DIAG_D] != 0.0
    C, Dg, MX, G, B0, Tr = _rf_tables(F, V, S, I, Q, cnt, diag)
    kmax = C.shape[1]
    # RF-minor copies: the inner loops below run over RFs (contiguous, vectorisable)
    CT = np.empty((nout, n, kmax))
    DT = np.empty((nout, n, kmax))
    MT = np.empty((nout, n, kmax))
    GT = np.empty((nout, n, kmax))
    for k in range(nout):
        for i in range(cnt[k, 0]):
            for a in range(n):
                CT[k, a, i] = C[k, i, a]
                DT[k, a, i] = Dg[k, i, a]
                MT[k, a, i] = MX[k, i, a]
                GT[k, a, i] = G[k, i, a]
    # outputs trained on the same inputs usually hold identical RF layouts (same
    # centres and metrics, e.g. with update_D off): their activations are then
    # computed once per step and shared (the same operations on the same numbers)
    shared = diag and nout > 1 and same_rf_layout(C, Dg, cnt)
    return MX, G, B0, Tr, CT, DT, MT, GT, shared


@njit(cache=True, error_model="numpy")
def _predict_step(z, F, Q, cnt, par, norm_in, norm_out, MX, G, B0, Tr, CT, DT, MT, GT, shared,
                  xn, dx, Dd, qv, yv, wv, out):
    """out[k] = prediction of output k at the raw input z (cutoff 0, as ``predict``)."""
    n = z.shape[0]
    nout = cnt.shape[0]
    kern = int(par[P_KERNEL])
    diag = par[P_DIAG_D] != 0.0
    for j in range(n):
        xn[j] = z[j] / norm_in[j]
    for k in range(nout):
        nrf = cnt[k, 0]
        fresh = k == 0 or not shared
        if diag:
            if fresh:
                for i in range(nrf):
                    qv[i] = 0.0
                for a in range(n):
                    xa = xn[a]
                    for i in range(nrf):
                        d = xa - CT[k, a, i]
                        qv[i] += d * (DT[k, a, i] * d)
            for i in range(nrf):
                yv[i] = B0[k, i]
            for a in range(n):
                xa = xn[a]
                for i in range(nrf):
                    yv[i] += (xa - MT[k, a, i]) * GT[k, a, i]
        else:
            for i in range(nrf):
                qv[i] = _distance(xn, Q, F, k, i, diag, dx, Dd)
                yr = B0[k, i]
                for a in range(n):
                    yr += (xn[a] - MX[k, i, a]) * G[k, i, a]
                yv[i] = yr
        sw = 0.0
        sy = 0.0
        for i in range(nrf):
            if fresh:
                w, _, _ = _kernel(qv[i], kern)
                wv[i] = w
            else:
                w = wv[i]
            if w > 0.0 and Tr[k, i]:
                sy += w * yv[i]
                sw += w
        out[k] = (sy / sw if sw > 0.0 else 0.0) * norm_out[k]


@njit(cache=True, error_model="numpy")
def _closed_loop_input(t, alpha, x, Xbar, Ubar, kff, K, u_min, u_max, z, u_out):
    """z = (x, u) with u = clip(Ubar_t + alpha kff_t + K_t (x - Xbar_t), u_min, u_max) (NaN
    propagates as in ``np.clip``); u is also written to u_out (n_u,)."""
    nx = x.shape[0]
    nu = Ubar.shape[1]
    for j in range(nu):
        fb = 0.0
        for m in range(nx):
            fb += K[t, j, m] * (x[m] - Xbar[t, m])
        v = (Ubar[t, j] + alpha * kff[t, j]) + fb
        if v < u_min[j]:
            v = u_min[j]
        if v > u_max[j]:
            v = u_max[j]
        z[nx + j] = v
        u_out[j] = v
    for j in range(nx):
        z[j] = x[j]


@njit(cache=True, error_model="numpy")
def _euler_update(x, qdd, dt, x_out):
    """x = (q, qdot) <- (q + dt qdot, qdot + dt qdd) in place; also written to x_out."""
    nout = qdd.shape[0]
    for j in range(nout):
        qn = x[j] + dt * x[nout + j]
        x[nout + j] = x[nout + j] + dt * qdd[j]
        x[j] = qn
    for j in range(x.shape[0]):
        x_out[j] = x[j]


@njit(cache=True, error_model="numpy")
def _rollout_start(p, x0, kmax, m, nout, X):
    """Scratch arrays of one line-search rollout and its start: x = X[p, 0] = x0.

    Returns (x, qdd, qdd2, qv, yv, wv, xn, dx, Dd): the state (2 nout,), two
    acceleration buffers (nout,), LWPR's per-field buffers (kmax,) and its
    per-input buffers (m,) for :func:`_predict_step`.
    """
    nx = 2 * nout
    x = np.empty(nx)
    for j in range(nx):
        x[j] = x0[j]
        X[p, 0, j] = x0[j]
    return (x, np.empty(nout), np.empty(nout), np.empty(kmax), np.empty(kmax), np.empty(kmax),
            np.empty(m), np.empty(m), np.empty(m))


@njit(cache=True, error_model="numpy")
def _rollout_one(p, x0, Xbar, Ubar, kff, K, alphas, u_min, u_max, dt,
                 F, Q, cnt, par, norm_in, norm_out, tabs,
                 F2, Q2, cnt2, par2, norm_in2, norm_out2, tabs2, n_models, X, U):
    """The closed-loop Euler rollout for step size alphas[p] (see rollout_euler_closed_loop)."""
    T = Ubar.shape[0]
    nu = Ubar.shape[1]
    nout = cnt.shape[0]
    nx = 2 * nout
    n = nx + nu
    MX, G, B0, Tr, CT, DT, MT, GT, shared = tabs
    MX2, G2, B02, Tr2, CT2, DT2, MT2, GT2, shared2 = tabs2
    two = n_models == 2
    kmax = max(CT.shape[2], CT2.shape[2])
    z = np.empty(n)
    x, qdd, qdd2, qv, yv, wv, xn, dx, Dd = _rollout_start(p, x0, kmax, n, nout, X)
    alpha = alphas[p]
    for t in range(T):
        _closed_loop_input(t, alpha, x, Xbar, Ubar, kff, K, u_min, u_max, z, U[p, t])
        _predict_step(z, F, Q, cnt, par, norm_in, norm_out, MX, G, B0, Tr, CT, DT, MT, GT,
                      shared, xn, dx, Dd, qv, yv, wv, qdd)
        if two:
            _predict_step(z, F2, Q2, cnt2, par2, norm_in2, norm_out2, MX2, G2, B02, Tr2,
                          CT2, DT2, MT2, GT2, shared2, xn, dx, Dd, qv, yv, wv, qdd2)
            for j in range(nout):
                qdd[j] = qdd[j] + qdd2[j]
        _euler_update(x, qdd, dt, X[p, t + 1])


@njit(cache=True, error_model="numpy", parallel=True)
def rollout_euler_closed_loop(x0, Xbar, Ubar, kff, K, alphas, u_min, u_max, dt,
                              F, Q, cnt, par, norm_in, norm_out, tabs,
                              F2, Q2, cnt2, par2, norm_in2, norm_out2, tabs2, n_models,
                              X, U):
    """Closed-loop Euler rollouts for every alpha; fills X (n_alpha, T+1, 2 n_q), U (n_alpha, T, n_u).

    u_t = clip(Ubar_t + alpha kff_t + K_t (x_t - Xbar_t), u_min, u_max) (NaN
    propagates as in ``np.clip``); qddot = LWPR_1(q, qdot, u) with cutoff 0,
    plus LWPR_2(q, qdot, u) when ``n_models == 2`` (the tables of the second
    model are ignored when ``n_models == 1``). ``tabs``/``tabs2`` are the
    models' :func:`_step_tables`. The alphas run in parallel threads (the
    parallel line search); each rollout is the same serial computation whatever
    the thread count, so results do not depend on it.
    """
    for p in prange(alphas.shape[0]):
        _rollout_one(p, x0, Xbar, Ubar, kff, K, alphas, u_min, u_max, dt,
                     F, Q, cnt, par, norm_in, norm_out, tabs,
                     F2, Q2, cnt2, par2, norm_in2, norm_out2, tabs2, n_models, X, U)


@njit(cache=True, error_model="numpy")
def rollout_euler_closed_loop_serial(*args):
    """:func:`rollout_euler_closed_loop` (same arguments) on one thread: a serial line
    search's one-alpha rollouts would otherwise wait at the threads' barrier."""
    for p in range(args[5].shape[0]):
        _rollout_one(p, *args)


def _f64(arr):
    """C-contiguous writeable float64 (one compiled specialisation, no surprise recompiles)."""
    arr = np.asarray(arr, dtype=np.float64)
    if arr.flags.c_contiguous and arr.flags.writeable:
        return arr
    return np.array(arr, dtype=np.float64, order="C", copy=True)


def rollout_euler_models(models, x0, Xbar, Ubar, k, K, alphas, u_min, u_max, dt):
    """As :func:`rollout_euler` for the sum of one or two LWPR models' predictions.

    ``models`` is a sequence of one or two :class:`ilqg_ld.LWPR` with equal
    n_in and n_out (e.g. the slow and fast models of a
    :class:`ilqg_ld.TwoRateLearner`); qddot(z) = sum of their ``predict(z)``,
    each bit-identical to ``predict`` and added in the given order.
    """
    if len(models) not in (1, 2):
        raise ValueError(f"models must hold one or two LWPR models, got {len(models)}")
    packs = [m._require_state()[0] for m in models]
    if len(packs) == 2 and (packs[0]["n"], packs[0]["nout"]) != (packs[1]["n"], packs[1]["nout"]):
        raise ValueError("models must have the same n_in and n_out")
    return _rollout(models, x0, Xbar, Ubar, k, K, alphas, u_min, u_max, dt)


def rollout_euler(model, x0, Xbar, Ubar, k, K, alphas, u_min, u_max, dt):
    """Closed-loop explicit-Euler rollouts of a learned second-order model, one compiled call.

    Checked wrapper of :func:`rollout_euler_closed_loop`, called as
    ``LWPR._rollout_euler_closed_loop``. For a model with inputs z = (q, qdot, u)
    and outputs qddot (n_out = n_q, n_in = 2 n_q + n_u), every alpha is rolled
    out from x_0 = x0 with u_t = clip(Ubar_t + alpha k_t + K_t (x_t - Xbar_t),
    u_min, u_max), q_{t+1} = q_t + dt qdot_t and qdot_{t+1} = qdot_t + dt
    predict(z_t) (cutoff 0; each prediction is bit-identical to
    ``LWPR.predict``). Shapes are checked; finiteness is not (a diverging
    line-search candidate gives inf/NaN rows, which the line search rejects).

    Parameters
    ----------
    model : ilqg_ld.LWPR
        The learned model.
    x0 : array_like, shape (2 n_q,)
        Initial state (q [rad], qdot [rad/s]).
    Xbar : array_like, shape (T+1, 2 n_q) or (T, 2 n_q)
        Nominal states.
    Ubar : array_like, shape (T, n_u)
        Nominal controls.
    k : array_like, shape (T, n_u)
        Feed-forward corrections.
    K : array_like, shape (T, n_u, 2 n_q)
        Feedback gains.
    alphas : array_like, shape (n_alpha,)
        Step sizes.
    u_min, u_max : float or array_like, shape (n_u,)
        Control bounds (use +-inf for none).
    dt : float
        Time step [s].

    Returns
    -------
    X : ndarray, shape (n_alpha, T+1, 2 n_q)
    U : ndarray, shape (n_alpha, T, n_u)
        The clipped controls applied.
    """
    return _rollout([model], x0, Xbar, Ubar, k, K, alphas, u_min, u_max, dt)


def _rollout(models, x0, Xbar, Ubar, k, K, alphas, u_min, u_max, dt):
    p, st = models[0]._require_state()
    p2, st2 = models[-1]._require_state()
    n, nout = p["n"], p["nout"]
    Ubar = _f64(Ubar)
    if Ubar.ndim != 2:
        raise ValueError(f"Ubar must have shape (T, n_u), got {Ubar.shape}")
    T, nu = Ubar.shape
    nx = 2 * nout
    if n != nx + nu:
        raise ValueError(f"the model has n_in={n} and n_out={nout}: it needs n_u={n - nx} "
                         f"controls (inputs (q, qdot, u) with q of size n_out), got {nu}")
    x0 = _f64(x0)
    Xbar = _f64(Xbar)
    k = _f64(k)
    K = _f64(K)
    alphas = _f64(alphas).reshape(-1)
    u_min = _f64(np.broadcast_to(np.asarray(u_min, dtype=np.float64), (nu,)))
    u_max = _f64(np.broadcast_to(np.asarray(u_max, dtype=np.float64), (nu,)))
    if Xbar.ndim != 2 or Xbar.shape[0] not in (T, T + 1):
        raise ValueError(f"Xbar must have shape ({T + 1}, {nx}) or ({T}, {nx}), got {Xbar.shape}")
    for name, arr, want in (("x0", x0, (nx,)), ("Xbar", Xbar, (Xbar.shape[0], nx)),
                            ("k", k, (T, nu)), ("K", K, (T, nu, nx))):
        if arr.shape != want:
            raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    na = alphas.shape[0]
    X = np.empty((na, T + 1, nx))
    U = np.empty((na, T, nu))
    kernel = rollout_euler_closed_loop if na > 1 else rollout_euler_closed_loop_serial
    kernel(x0, Xbar, Ubar, k, K, alphas, u_min, u_max, float(dt),
           st["F"], st["Q"], st["cnt"], p["par"], p["norm_in"], p["norm_out"],
           models[0]._tables("step"),
           st2["F"], st2["Q"], st2["cnt"], p2["par"], p2["norm_in"],
           p2["norm_out"], models[-1]._tables("step"), len(models), X, U)
    return X, U
