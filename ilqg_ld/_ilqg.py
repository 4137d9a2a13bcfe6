"""iLQG / box-DDP main loop (ilqg.md §3, §5–§7).

One iteration: derivatives along the nominal trajectory (one batched call), backward pass
with box-QP (compiled), gradient test, line search over all α in one batched rollout,
accept/reject with the expected-vs-actual reduction test and the Tassa–Erez–Todorov
regularisation schedule.
"""
from __future__ import annotations

import logging
import time
import warnings

import numpy as np

from ._backward import adjoint_gradient, backward_pass
from ._forward import closed_loop_rollouts, finite_rows
from ._options import SolverOptions
from ._problem import Problem
from ._result import ConvergenceWarning, IterationRecord, Result, Status
from .validation import as_float_array

__all__ = ["solve"]

logger = logging.getLogger("ilqg_ld")

_WARN = {Status.MAX_ITER, Status.LAMBDA_MAX, Status.DIVERGED, Status.NON_FINITE}


def _increase(lam, dlam, o):
    dlam = max(dlam * o.lambda_factor, o.lambda_factor)
    return max(lam * dlam, o.lambda_min), dlam


def _decrease(lam, dlam, o):
    dlam = min(dlam / o.lambda_factor, 1.0 / o.lambda_factor)
    # below lambda_min the schedule drops to exactly 0 (a pure Newton step)
    return (lam * dlam if lam > o.lambda_min else 0.0), dlam


def _finite_derivs(d):
    # one reduction per array; NaN/inf propagate into the sums (called under errstate)
    return bool(np.isfinite(sum(float(np.add.reduce(a, axis=None)) for a in d)))


def _noise_penalty(nt, Vxx, Xc, Uc, X, U):
    """½ Σ_t Σ_i c_iᵀ V_xx,t+1 c_i on candidate rollouts (n_alpha,), ilqg.md §8.3.

    The channels are evaluated through their first-order model about the nominal
    trajectory, c_i(x̂, û) = c_i + C_i (û − ū) + D_i (x̂ − x̄).
    """
    c, C, D = nt
    T = U.shape[0]
    dU = Uc - U
    dX = Xc[:, :T] - X[:T]
    cc = (c[None] + np.einsum("tpnm,atm->atpn", C, dU)
          + np.einsum("tpnk,atk->atpn", D, dX))
    return 0.5 * np.einsum("atpn,tnk,atpk->a", cc, Vxx[1:], cc)


def _projected_gradient(g, U, u_min, u_max, tol):
    at_lo = (U <= u_min + tol) & (g > 0)
    at_hi = (U >= u_max - tol) & (g < 0)
    active = at_lo | at_hi
    return np.where(active, 0.0, g), int(active.sum())


def solve(problem: Problem, x0, U0, options: SolverOptions | None = None) -> Result:
    """Optimise a trajectory with box-constrained, noise-aware iLQG.

    Parameters
    ----------
    problem : Problem
        Dynamics, costs, horizon T, bounds and optional noise.
    x0 : array_like, shape (n_x,)
        Initial state (finite).
    U0 : array_like, shape (T, n_u)
        Initial control sequence (finite), e.g. zeros or ``previous.shifted().U`` for a warm
        start; clipped into the bounds.
    options : SolverOptions, optional
        Defaults of the reference (``SolverOptions()``).

    Returns
    -------
    Result
        Trajectory, gains, value function, costs, status and message, stationarity and the
        per-iteration trace. Never raises on numerical trouble inside the solve: a
        non-finite step is rejected, and non-finite derivatives end the solve with
        ``Status.NON_FINITE`` and the best (last accepted) iterate.

    Raises
    ------
    TypeError
        If ``problem`` is not a :class:`Problem` or ``options`` not a :class:`SolverOptions`.
    ValueError
        For wrong shapes or non-finite ``x0``/``U0``, or user callables returning arrays of
        the wrong shape.

    Notes
    -----
    Algorithm: Tassa, Mansard & Todorov (2014) box-QP backward pass with zeroed gain rows
    for clamped controls; Tassa, Erez & Todorov (2012) regularisation schedule and line
    search; control-dependent noise terms of Todorov & Li (2005). Without noise this is
    exactly box-DDP/iLQR (Gauss–Newton, no second-order dynamics terms).

    Examples
    --------
    >>> import numpy as np, ilqg_ld
    >>> prob = ilqg_ld.Problem(lambda X, U, t: X + 0.1 * U, lambda X, U, t: 0.1 * (U**2).sum(-1),
    ...                        lambda X: 10.0 * ((X - 1.0)**2).sum(-1), n_x=1, n_u=1, horizon=10)
    >>> res = ilqg_ld.solve(prob, np.zeros(1), np.zeros((10, 1)))
    >>> res.converged
    True
    """
    t_start = time.perf_counter()
    # non-finite candidates are expected and handled explicitly: no floating-point warnings
    with np.errstate(all="ignore"):
        return _solve(problem, x0, U0, options, t_start)


def _solve(problem, x0, U0, options, t_start):
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be an ilqg_ld.Problem, got {type(problem).__name__}")
    if options is None:
        options = SolverOptions()
    elif not isinstance(options, SolverOptions):
        raise TypeError(f"options must be an ilqg_ld.SolverOptions or None, got "
                        f"{type(options).__name__}")
    o = options
    T, n, m = problem.horizon, problem.n_x, problem.n_u
    x0 = as_float_array(x0, "x0", shape=(n,)).copy()
    U0 = as_float_array(U0, "U0", shape=(T, m)).copy()
    u_min, u_max = np.asarray(problem.u_min), np.asarray(problem.u_max)
    bounded = problem.bounded
    if bounded:
        U0 = np.clip(U0, u_min, u_max)
    alphas = np.asarray(o.alphas, dtype=np.float64)
    noise = problem.noise
    log_iter = logger.info if o.verbosity >= 2 else logger.debug

    # 0. initial rollout of alpha * U0 for all alphas at once; take the first finite one
    # (U0 itself first: one rollout in the common case)
    zX, zU, zK = np.zeros((T + 1, n)), np.zeros((T, m)), np.zeros((T, m, n))
    Xc, Uc, Cc = closed_loop_rollouts(problem, x0, zX, zU, U0, zK, np.ones(1))
    ok = finite_rows(Xc, Cc, o.divergence_limit)
    if not ok[0]:
        scales = np.concatenate([[1.0], alphas[alphas < 1.0]])
        Xc, Uc, Cc = closed_loop_rollouts(problem, x0, zX, zU, U0, zK, scales)
        ok = finite_rows(Xc, Cc, o.divergence_limit)
    trace: list = []
    notes: list = []
    if not ok.any():
        return _finish(problem, o, Status.DIVERGED, Xc[0], Uc[0], Cc[0], None, None, None,
                       0, 0.0, trace, t_start, notes=["every scaled initial rollout diverged"])
    i0 = int(np.argmax(ok))
    if i0 > 0:
        notes.append(f"initial rollout of U0 diverged; started from {scales[i0]:.3g} * U0")
    X, U, cps = Xc[i0].copy(), Uc[i0].copy(), Cc[i0].copy()
    J = float(cps.sum())

    lam, dlam = o.lambda_init, o.dlambda_init
    status = None
    it = 0
    d = nt = bw = None
    d_at_nominal = False
    warned_expected = False
    # parallel: one batched rollout over all alphas; serial: one rollout per alpha, in order
    groups = [alphas] if o.line_search == "parallel" else [alphas[i:i + 1]
                                                           for i in range(alphas.size)]
    while status is None:
        if it >= o.max_iter:
            status = Status.MAX_ITER
            break
        if o.time_limit is not None and time.perf_counter() - t_start > o.time_limit:
            status = Status.TIME_LIMIT
            break
        it += 1
        t0 = time.perf_counter()
        if not d_at_nominal:
            d = problem.derivatives(X, U)
            nt = noise.linearize(X[:T], U, d.A, d.B) if noise is not None else None
            d_at_nominal = True
            checked = False
        t1 = time.perf_counter()
        retries = 0
        while True:
            bw = backward_pass(d, cps, U, u_min, u_max, bounded, lam, o.reg_type, nt, o)
            if bw.ok:
                break
            # non-finite derivatives always make the pass fail (NaN reaches V_xx,0, k or K,
            # or the factorisations), so they are checked here, once, instead of every time
            if not checked:
                checked = True
                if not (_finite_derivs(d) and (nt is None or _finite_derivs(nt))):
                    status = Status.NON_FINITE
                    notes.append(f"non-finite derivatives at iteration {it}")
                    d = None
                    break
            retries += 1
            lam, dlam = _increase(lam, dlam, o)
            if lam > o.lambda_max:
                status = Status.LAMBDA_MAX
                notes.append(f"backward pass failed ({bw.fail_reason} at t={bw.fail_step})")
                break
        t2 = time.perf_counter()
        nan = float("nan")
        if status is not None:
            bw = None
            trace.append(IterationRecord(it, lam, dlam, nan, nan, nan, nan, nan, J, False, 0,
                                         retries, t1 - t0, t2 - t1, 0.0))
            break
        g_norm = bw.g_norm
        # the λ condition guards against steps shrunk by regularisation; a pass that
        # predicts no decrease at all (k = 0, e.g. every control clamped at a bound) is
        # stationary whatever λ, and would otherwise end at lambda_max
        if g_norm < o.tol_grad and (lam < o.lambda_tol_grad or -bw.dV[0] - bw.dV[1] <= 0.0):
            status = Status.TOL_GRAD
            trace.append(IterationRecord(it, lam, dlam, nan, g_norm, nan, nan, nan, J, False,
                                         bw.n_clamped, retries, t1 - t0, t2 - t1, 0.0))
            break

        # line search (§5), with the expected-cost surrogate under noise (§8.3)
        surrogate = nt is not None and o.expected_cost_line_search
        J_ref = J
        if surrogate:
            J_ref = J + float(_noise_penalty(nt, bw.Vxx, X[None], U[None], X, U)[0])
        dV1, dV2 = bw.dV
        accepted = False
        best = None
        for group in groups:
            Xc, Uc, Cc = closed_loop_rollouts(problem, x0, X, U, bw.k, bw.K, group)
            Jc = Cc.sum(axis=1)
            ok = finite_rows(Xc, Cc, o.divergence_limit, Jc)
            if surrogate:
                Jc = Jc + _noise_penalty(nt, bw.Vxx, Xc, Uc, X, U)
            dJ = np.where(ok & np.isfinite(Jc), J_ref - Jc, -np.inf)
            ib = int(np.argmax(dJ))
            a = float(group[ib])
            expected = -a * dV1 - a * a * dV2
            if expected > 0:
                z = dJ[ib] / expected
            else:
                z = float(np.sign(dJ[ib])) if np.isfinite(dJ[ib]) else -np.inf
                # should not happen with a successful backward pass (ilqg.md §5): warn once
                if not warned_expected:
                    warned_expected = True
                    logger.warning("ilqg_ld.solve: non-positive expected reduction %.3g at "
                                   "iteration %d; using z = sign(actual reduction)", expected, it)
            best = (a, float(dJ[ib]), expected, float(z), Xc[ib], Uc[ib], Cc[ib])
            if z > o.z_min:
                accepted = True
                break
        t3 = time.perf_counter()
        a, dJ_best, expected, z, Xb, Ub, Cb = best
        if accepted:
            lam, dlam = _decrease(lam, dlam, o)
            X, U, cps = Xb.copy(), Ub.copy(), Cb.copy()
            J = float(cps.sum())
            d_at_nominal = False
            if dJ_best < o.tol_fun:
                status = Status.TOL_FUN
        else:
            lam, dlam = _increase(lam, dlam, o)
            if lam > o.lambda_max:
                status = Status.LAMBDA_MAX
                if not np.isfinite(dJ_best):
                    notes.append("every line-search candidate was non-finite")
        rec = IterationRecord(it, lam, dlam, a if accepted else nan, g_norm, expected,
                              dJ_best, z, J, accepted, bw.n_clamped, retries, t1 - t0,
                              t2 - t1, t3 - t2)
        trace.append(rec)
        log_iter("iter %3d  cost %.9g  dJ %.3g  exp %.3g  z %.3g  alpha %.3g  lambda %.3g  "
                 "g %.3g  clamped %d", it, J, dJ_best, expected, z, rec.alpha, lam, g_norm,
                 bw.n_clamped)
        if o.callback is not None:
            try:
                o.callback(rec)
            except StopIteration:
                if status is None:
                    status = Status.CALLBACK

    # K, k, V and the stationarity refer to the returned trajectory
    if not d_at_nominal and o.final_backward_pass and status is not Status.NON_FINITE:
        d2 = problem.derivatives(X, U)
        if _finite_derivs(d2):
            nt2 = noise.linearize(X[:T], U, d2.A, d2.B) if noise is not None else None
            lam2, dlam2 = lam, dlam
            for _ in range(50):
                bw2 = backward_pass(d2, cps, U, u_min, u_max, bounded, lam2, o.reg_type, nt2, o)
                if bw2.ok:
                    d, nt, bw = d2, nt2, bw2
                    d_at_nominal = True
                    break
                lam2, dlam2 = _increase(lam2, dlam2, o)
        if not d_at_nominal:
            notes.append("final backward pass at the returned trajectory failed; K, k, Vx, Vxx "
                         "are from the previous trajectory")
    return _finish(problem, o, status, X, U, cps, d, nt, bw, it, lam, trace, t_start,
                   notes=notes, d_at_nominal=d_at_nominal)


def _finish(problem, o, status, X, U, cps, d, nt, bw, it, lam, trace, t_start, notes=(),
            d_at_nominal=False):
    T, n, m = problem.horizon, problem.n_x, problem.n_u
    J = float(np.sum(cps)) if np.isfinite(cps).all() else float("inf")
    if bw is not None:
        K, k, Vx, Vxx = bw.K, bw.k, bw.Vx, bw.Vxx
    else:
        K, k = np.zeros((T, m, n)), np.zeros((T, m))
        Vx, Vxx = np.full((T + 1, n), np.nan), np.full((T + 1, n, n), np.nan)
        notes = list(notes) + ["no backward pass at the returned trajectory: K = 0, Vx and Vxx "
                               "are NaN"]
    if d is not None and d_at_nominal:
        g = adjoint_gradient(d, nt, Vxx if bw is not None else None)
        pg, n_active = _projected_gradient(g, U, problem.u_min, problem.u_max, o.bound_tol)
        stationarity = float(np.max(np.abs(pg)))
    else:
        stationarity, n_active = float("inf"), 0
    if problem.noise is not None and bw is not None:
        # expected cost of the returned policy u = U + K δx under the local model: the
        # v⁰ recursion of ilqg.md §8.2 without the (not applied) feed-forward k
        expected_cost = J + float(bw.noise_cost)
    else:
        expected_cost = J
    n_acc = sum(r.accepted for r in trace)
    msg = (f"{status.describe} Cost {J:.9g} after {it} iterations ({n_acc} accepted), "
           f"stationarity {stationarity:.3g}, {n_active} active bounds, lambda {lam:.3g}.")
    if notes:
        msg += " Notes: " + "; ".join(notes) + "."
    meta = problem.metadata()
    meta.update(line_search=o.line_search, reg_type=o.reg_type, alphas=list(o.alphas),
                expected_cost_line_search=o.expected_cost_line_search,
                solve_time=time.perf_counter() - t_start, notes=list(notes))
    res = Result(X=X, U=U, K=K, k=k, Vx=Vx, Vxx=Vxx, cost=J, cost_per_step=cps,
                 expected_cost=expected_cost, iterations=it, converged=status.converged,
                 status=status, message=msg, stationarity=stationarity,
                 stationarity_relative=stationarity / max(1.0, J) if np.isfinite(J) else float("inf"),
                 n_active_bounds=n_active, lambda_final=float(lam), trace=tuple(trace),
                 metadata=meta, u_min=problem.u_min, u_max=problem.u_max)
    if o.verbosity >= 1:
        logger.info("ilqg_ld.solve: %s", msg)
    if o.warn and status in _WARN:
        warnings.warn(msg, ConvergenceWarning, stacklevel=3)
    return res
