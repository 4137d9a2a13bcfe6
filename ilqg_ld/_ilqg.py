"""iLQG / box-DDP main loop (Tassa, Mansard & Todorov 2014; Tassa, Erez & Todorov 2012).

One iteration: derivatives along the nominal trajectory (one batched call), backward pass
with box-QP (compiled), gradient test, line search over all α in one batched rollout,
accept/reject with the expected-vs-actual reduction test and the Tassa–Erez–Todorov
regularisation schedule.
"""
from __future__ import annotations

import logging
import time
import warnings
from typing import NamedTuple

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


def _where_non_finite(X, C):
    """Where the rollout ``X`` (T+1, n_x) with costs ``C`` (T+1,) first turns non-finite.

    A phrase such as ``"the dynamics returned non-finite values at step 7"``, or None if the
    rollout is finite (it then only exceeds ``divergence_limit``).
    """
    bad_x = np.flatnonzero(~np.isfinite(X).all(axis=-1))
    if bad_x.size:
        return f"the dynamics returned non-finite values at step {int(bad_x[0]) - 1}"
    bad_c = np.flatnonzero(~np.isfinite(C))
    if bad_c.size:
        t = int(bad_c[0])
        if t == C.shape[0] - 1:
            return "the final cost returned a non-finite value"
        return f"the running cost returned non-finite values at step {t}"
    return None


def _finite_copy(X, C):
    """``X`` with every row from the first non-finite one on held at the last finite state,
    and ``C`` with non-finite entries set to +inf (a returned trajectory has no NaN)."""
    X = X.copy()
    bad = np.flatnonzero(~np.isfinite(X).all(axis=-1))
    if bad.size:
        X[int(bad[0]):] = X[int(bad[0]) - 1]
    return X, np.where(np.isfinite(C), C, np.inf)


def _where_derivs_non_finite(problem, d):
    """Which derivative is first non-finite and at which step, as a phrase for the notes."""
    T = problem.horizon
    groups = (("the dynamics Jacobians", (d.A, d.B),
               "linearize" if problem.linearize is not None else "dynamics"),
              ("the running-cost derivatives", (d.lx, d.lu, d.lxx, d.lux, d.luu),
               "quadratize" if problem.quadratize is not None else "running_cost"))
    if problem._fused_derivatives is not None:
        groups = tuple((what, arrs, "the casadi Functions") for what, arrs, _ in groups)
    for what, arrs, source in groups:
        bad = np.zeros(T, dtype=bool)
        for a in arrs:
            bad |= ~np.isfinite(a.reshape(T, -1)).all(axis=1)
        if bad.any():
            if source in ("dynamics", "running_cost"):
                source = f"the {source} (evaluated for finite differences)"
            return (f"{what} are non-finite at step {int(np.argmax(bad))}: {source} returned "
                    "non-finite values there")
    return "the final-cost derivatives are non-finite"


def _noise_penalty(nt, Vxx, Xc, Uc, X, U):
    """½ Σ_t Σ_i c_iᵀ V_xx,t+1 c_i on candidate rollouts (n_alpha,).

    The channels are evaluated through their first-order model about the nominal
    trajectory, c_i(x̂, û) = c_i + C_i (û − ū) + D_i (x̂ − x̄). This expected-cost surrogate
    for the noisy line search is a project choice (Todorov & Li 2005 do not specify one).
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


def solve(problem: Problem, x0, U0, *, options: SolverOptions | None = None) -> Result:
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
        Keyword-only. Default ``SolverOptions()`` (Tassa's ``iLQG.m`` defaults).

    Returns
    -------
    Result
        Trajectory, gains, value function, costs, status and message, stationarity and the
        per-iteration trace. Never raises on numerical trouble inside the solve: a
        non-finite step is rejected; non-finite derivatives, a non-finite initial rollout
        (every scaled copy of U0) or line-search rollouts that are all non-finite when λ
        reaches ``lambda_max`` end the solve with ``Status.NON_FINITE``, a note naming the
        function and step that returned non-finite values, and the last finite (accepted)
        iterate. No returned array contains NaN: without a backward pass at the returned
        trajectory K, k, Vx and Vxx are zero; after a non-finite initial rollout ``U`` is
        ``U0`` (clipped), ``X`` is held at its last finite state and the cost is +inf.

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


class _Context(NamedTuple):
    """What stays fixed during one solve: the problem, the options and the checked inputs."""

    problem: Problem
    o: SolverOptions
    x0: np.ndarray          #: (n_x,)
    u_min: np.ndarray       #: (n_u,)
    u_max: np.ndarray       #: (n_u,)
    bounded: bool
    alphas: np.ndarray      #: (n_alpha,) line-search step sizes
    groups: list            #: α groups rolled out together, in order
    log_iter: object        #: logger method for the per-iteration line
    t_start: float


class _Iterate:
    """What changes during one solve: the nominal trajectory, the λ schedule, the last
    derivatives and backward pass, and the trace and notes so far."""

    __slots__ = ("X", "U", "cps", "J", "lam", "dlam", "d", "nt", "bw", "at_nominal",
                 "checked", "warned_expected", "it", "trace", "notes", "qp")

    def __init__(self, X, U, cps, lam, dlam, notes):
        self.X, self.U, self.cps = X, U, cps
        self.J = float(cps.sum())
        self.lam, self.dlam = lam, dlam
        self.d = self.nt = self.bw = None
        self.at_nominal = False        # d, nt (and bw) were computed at X, U
        self.checked = False           # d, nt were tested for finiteness
        self.warned_expected = False
        self.it = 0
        self.trace: list = []
        self.notes: list = notes
        self.qp = [0, 0]


def _solve(problem, x0, U0, options, t_start):
    """The main loop of :func:`solve`: iterate until a stop status, then build the Result."""
    ctx, U0 = _prepare(problem, x0, U0, options, t_start)
    s, status = _initial_iterate(ctx, U0)
    while status is None:
        status = _budget_used(ctx, s)
        if status is None:
            status = _iteration(ctx, s)
    _refresh_at_returned(ctx, s, status)
    return _finish(ctx, s, status)


def _prepare(problem, x0, U0, options, t_start):
    """Check the arguments; the solve's :class:`_Context` and ``U0`` clipped into the bounds."""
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
    # parallel: one batched rollout over all alphas; serial: one rollout per alpha, in order
    groups = [alphas] if o.line_search == "parallel" else [alphas[i:i + 1]
                                                           for i in range(alphas.size)]
    log_iter = logger.info if o.verbosity >= 2 else logger.debug
    return _Context(problem, o, x0, u_min, u_max, bounded, alphas, groups, log_iter,
                    t_start), U0


def _initial_iterate(ctx, U0):
    """The starting :class:`_Iterate`, the rollout of α U0 for the first finite α, and None.

    U0 itself first (one rollout in the common case), then all α < 1 at once. If every
    scaled rollout diverges: the rollout of U0 and ``Status.DIVERGED``.
    """
    problem, o, x0 = ctx.problem, ctx.o, ctx.x0
    T, n, m = problem.horizon, problem.n_x, problem.n_u
    zX, zU, zK = np.zeros((T + 1, n)), np.zeros((T, m)), np.zeros((T, m, n))
    Xc, Uc, Cc = closed_loop_rollouts(problem, x0, zX, zU, U0, zK, np.ones(1))
    ok = finite_rows(Xc, Cc, o.divergence_limit)
    if not ok[0]:
        scales = np.concatenate([[1.0], ctx.alphas[ctx.alphas < 1.0]])
        Xc, Uc, Cc = closed_loop_rollouts(problem, x0, zX, zU, U0, zK, scales)
        ok = finite_rows(Xc, Cc, o.divergence_limit)
    if not ok.any():
        where = _where_non_finite(Xc[0], Cc[0])
        X, cps = _finite_copy(Xc[0], Cc[0])
        if where is None:
            notes = ["every scaled initial rollout exceeded divergence_limit"]
            return _Iterate(X, U0.copy(), cps, 0.0, None, notes), Status.DIVERGED
        notes = [f"in the initial rollout of U0 {where} (and every scaled copy of U0 was "
                 "non-finite too); X is held at the last finite state from there on"]
        return _Iterate(X, U0.copy(), cps, 0.0, None, notes), Status.NON_FINITE
    notes = []
    i0 = int(np.argmax(ok))
    if i0 > 0:
        notes.append(f"initial rollout of U0 diverged; started from {scales[i0]:.3g} * U0")
    return _Iterate(Xc[i0].copy(), Uc[i0].copy(), Cc[i0].copy(), o.lambda_init,
                    o.dlambda_init, notes), None


def _budget_used(ctx, s):
    """``Status.MAX_ITER`` or ``Status.TIME_LIMIT`` when a budget is used up, else None."""
    o = ctx.o
    if s.it >= o.max_iter:
        return Status.MAX_ITER
    if o.time_limit is not None and time.perf_counter() - ctx.t_start > o.time_limit:
        return Status.TIME_LIMIT
    return None


def _iteration(ctx, s):
    """One box-DDP iteration (Tassa, Mansard & Todorov 2014): derivatives, backward pass,
    gradient test, line search, acceptance; appends its :class:`IterationRecord`. Returns the
    stop status or None."""
    s.it += 1
    t0 = time.perf_counter()
    _linearize(ctx, s)
    t1 = time.perf_counter()
    status, retries = _regularised_backward_pass(ctx, s)
    t2 = time.perf_counter()
    if status is not None:
        s.bw = None
        _stop_record(s, float("nan"), 0, retries, t1 - t0, t2 - t1)
        return status
    if _gradient_converged(ctx.o, s.bw, s.lam):
        _stop_record(s, s.bw.g_norm, s.bw.n_clamped, retries, t1 - t0, t2 - t1)
        return Status.TOL_GRAD
    accepted, best = _line_search(ctx, s)
    t3 = time.perf_counter()
    status = _accept_or_reject(ctx, s, accepted, best)
    return _report(ctx, s, status, accepted, best, retries, (t1 - t0, t2 - t1, t3 - t2))


def _noise_terms(ctx, X, U, d):
    """Scaled noise channels (c, C, D) along ``X``, ``U`` with the Jacobians of ``d``, or None."""
    noise = ctx.problem.noise
    return noise.linearize(X[:ctx.problem.horizon], U, d.A, d.B) if noise is not None else None


def _linearize(ctx, s):
    """Derivatives (and noise channels) at the nominal trajectory, unless already there."""
    if not s.at_nominal:
        s.d = ctx.problem.derivatives(s.X, s.U)
        s.nt = _noise_terms(ctx, s.X, s.U, s.d)
        s.at_nominal = True
        s.checked = False


def _backward(ctx, d, nt, cps, U, lam):
    """One backward pass at regularisation ``lam`` with the solve's bounds and options."""
    o = ctx.o
    return backward_pass(d, cps, U, ctx.u_min, ctx.u_max, ctx.bounded, lam, o.reg_type, nt, o)


def _regularised_backward_pass(ctx, s):
    """Backward passes with λ increased after each failure, until one succeeds (``s.bw``).

    Returns ``(status, retries)``: status None on success, ``Status.NON_FINITE`` if the
    derivatives are not finite, ``Status.LAMBDA_MAX`` once λ exceeds ``lambda_max``.
    """
    o = ctx.o
    retries = 0
    while True:
        s.bw = _backward(ctx, s.d, s.nt, s.cps, s.U, s.lam)
        if s.bw.ok:
            s.qp[0] += s.bw.qp_solves
            s.qp[1] += s.bw.qp_iterations
            return None, retries
        # non-finite derivatives always make the pass fail (NaN reaches V_xx,0, k or K,
        # or the factorisations), so they are checked here, once, instead of every time
        if not s.checked:
            s.checked = True
            if not (_finite_derivs(s.d) and (s.nt is None or _finite_derivs(s.nt))):
                where = (_where_derivs_non_finite(ctx.problem, s.d) if not _finite_derivs(s.d)
                         else "the noise channels are non-finite")
                s.notes.append(f"non-finite derivatives at iteration {s.it} ({where})")
                s.d = None
                return Status.NON_FINITE, retries
        retries += 1
        s.lam, s.dlam = _increase(s.lam, s.dlam, o)
        if s.lam > o.lambda_max:
            s.notes.append(f"backward pass failed ({s.bw.fail_reason} at t={s.bw.fail_step})")
            return Status.LAMBDA_MAX, retries


def _gradient_converged(o, bw, lam):
    """The tolGrad test of Tassa's ``iLQG.m`` on a successful backward pass at regularisation λ."""
    # the λ condition guards against steps shrunk by regularisation; a pass that
    # predicts no decrease at all (k = 0, e.g. every control clamped at a bound) is
    # stationary whatever λ, and would otherwise end at lambda_max
    return bw.g_norm < o.tol_grad and (lam < o.lambda_tol_grad or -bw.dV[0] - bw.dV[1] <= 0.0)


def _stop_record(s, g_norm, n_clamped, retries, t_derivatives, t_backward):
    """Append the record of an iteration that ended before its line search."""
    nan = float("nan")
    s.trace.append(IterationRecord(s.it, s.lam, s.dlam, nan, g_norm, nan, nan, nan, s.J, False,
                                   n_clamped, retries, t_derivatives, t_backward, 0.0))


def _line_search(ctx, s):
    """Closed-loop rollouts of the α groups in order until one passes ``z > z_min``
    (Tassa, Erez & Todorov 2012).

    Under noise the costs are the expected-cost surrogate (a project choice). Returns ``(accepted,
    best)`` with ``best = (α, actual reduction, expected reduction, z, X, U, cost_per_step)``
    of the best candidate of the last group rolled out.
    """
    problem, o, bw, nt, X, U = ctx.problem, ctx.o, s.bw, s.nt, s.X, s.U
    surrogate = nt is not None and o.expected_cost_line_search
    J_ref = s.J
    if surrogate:
        J_ref = s.J + float(_noise_penalty(nt, bw.Vxx, X[None], U[None], X, U)[0])
    dV1, dV2 = bw.dV
    best = None
    for group in ctx.groups:
        Xc, Uc, Cc = closed_loop_rollouts(problem, ctx.x0, X, U, bw.k, bw.K, group)
        Jc = Cc.sum(axis=1)
        ok = finite_rows(Xc, Cc, o.divergence_limit, Jc)
        if surrogate:
            Jc = Jc + _noise_penalty(nt, bw.Vxx, Xc, Uc, X, U)
        dJ = np.where(ok & np.isfinite(Jc), J_ref - Jc, -np.inf)
        ib = int(np.argmax(dJ))
        a = float(group[ib])
        expected = -a * dV1 - a * a * dV2
        z = _reduction_ratio(s, dJ[ib], expected)
        best = (a, float(dJ[ib]), expected, float(z), Xc[ib], Uc[ib], Cc[ib])
        if z > o.z_min:
            return True, best
    return False, best


def _reduction_ratio(s, dJ, expected):
    """z = actual / expected reduction; sign(actual) (warned once) if expected <= 0."""
    if expected > 0:
        return dJ / expected
    # should not happen: a successful backward pass predicts a decrease; warn once
    if not s.warned_expected:
        s.warned_expected = True
        logger.warning("ilqg_ld.solve: non-positive expected reduction %.3g at "
                       "iteration %d; using z = sign(actual reduction)", expected, s.it)
    return float(np.sign(dJ)) if np.isfinite(dJ) else -np.inf


def _accept_or_reject(ctx, s, accepted, best):
    """Apply the line-search outcome and the λ schedule; the stop status or None.

    Accepted: the candidate becomes the nominal trajectory, λ decreases and a reduction
    below ``tol_fun`` ends the solve (tolFun); if the accepted α is below
    ``lambda_raise_alpha``, λ increases instead (at most to ``lambda_max``) and the solve
    goes on. Rejected: λ increases, up to ``lambda_max``.
    """
    o = ctx.o
    dJ_best, Xb, Ub, Cb = best[1], best[4], best[5], best[6]
    if accepted:
        # a step accepted only at a small α raises λ (the model was trusted too far)
        short = best[0] < o.lambda_raise_alpha
        if short:
            s.lam, s.dlam = _increase(s.lam, s.dlam, o)
            s.lam = min(s.lam, o.lambda_max)
        else:
            s.lam, s.dlam = _decrease(s.lam, s.dlam, o)
        s.X, s.U, s.cps = Xb.copy(), Ub.copy(), Cb.copy()
        s.J = float(s.cps.sum())
        s.at_nominal = False
        # a small reduction of a step cut short by the line search is no sign of convergence
        if dJ_best < o.tol_fun and not short:
            return Status.TOL_FUN
    else:
        s.lam, s.dlam = _increase(s.lam, s.dlam, o)
        if s.lam > o.lambda_max:
            if not np.isfinite(dJ_best):
                where = _where_non_finite(Xb, Cb)
                if where is not None:
                    s.notes.append(f"every line-search candidate was non-finite ({where} in "
                                   f"the rollout with alpha {best[0]:.3g})")
                    return Status.NON_FINITE
                s.notes.append("every line-search candidate exceeded divergence_limit")
            return Status.LAMBDA_MAX
    return None


def _report(ctx, s, status, accepted, best, retries, times):
    """Append, log and pass to the callback the iteration's record; the stop status
    (``Status.CALLBACK`` if the callback raised StopIteration and nothing else stopped)."""
    a, dJ_best, expected, z = best[:4]
    bw = s.bw
    rec = IterationRecord(s.it, s.lam, s.dlam, a if accepted else float("nan"), bw.g_norm,
                          expected, dJ_best, z, s.J, accepted, bw.n_clamped, retries, *times)
    s.trace.append(rec)
    ctx.log_iter("iter %3d  cost %.9g  dJ %.3g  exp %.3g  z %.3g  alpha %.3g  lambda %.3g  "
                 "g %.3g  clamped %d", s.it, s.J, dJ_best, expected, z, rec.alpha, s.lam,
                 bw.g_norm, bw.n_clamped)
    if ctx.o.callback is not None:
        try:
            ctx.o.callback(rec)
        except StopIteration:
            if status is None:
                status = Status.CALLBACK
    return status


def _refresh_at_returned(ctx, s, status):
    """Derivatives and a backward pass at the returned trajectory, so that K, k, V and the
    stationarity refer to it (λ raised on failure, at most 50 passes); else a note.

    With ``feedback_gains = "smallest_lambda"`` the pass starts at λ = 0 (then
    ``lambda_min``, raised by the schedule), also when the last pass already was at
    the returned trajectory but at a larger λ, so that K is not shrunk by the
    regularisation the iterations ended with. Skipped when disabled
    (``final_backward_pass``), and after non-finite derivatives or a diverged initial
    rollout.
    """
    o = ctx.o
    smallest = o.feedback_gains == "smallest_lambda"
    if (not o.final_backward_pass or status in (Status.NON_FINITE, Status.DIVERGED)
            or (s.at_nominal and not (smallest and s.lam > 0.0 and s.d is not None))):
        return
    d = s.d if s.at_nominal else ctx.problem.derivatives(s.X, s.U)
    if s.at_nominal or _finite_derivs(d):
        nt = s.nt if s.at_nominal else _noise_terms(ctx, s.X, s.U, d)
        lam, dlam = (0.0, o.dlambda_init) if smallest else (s.lam, s.dlam)
        for _ in range(50):
            bw = _backward(ctx, d, nt, s.cps, s.U, lam)
            if bw.ok:
                s.d, s.nt, s.bw = d, nt, bw
                s.at_nominal = True
                return
            lam, dlam = _increase(lam, dlam, o)
    if not s.at_nominal:
        s.notes.append("final backward pass at the returned trajectory failed; K, k, Vx, Vxx "
                       "are from the previous trajectory")


def _finish(ctx, s, status):
    """The :class:`Result` of the iterate ``s`` stopped with ``status``; logs and warns."""
    problem, o = ctx.problem, ctx.o
    X, U, cps, d, nt, bw, it, lam = s.X, s.U, s.cps, s.d, s.nt, s.bw, s.it, s.lam
    notes = s.notes
    T, n, m = problem.horizon, problem.n_x, problem.n_u
    J = float(np.sum(cps)) if np.isfinite(cps).all() else float("inf")
    if bw is not None:
        K, k, Vx, Vxx = bw.K, bw.k, bw.Vx, bw.Vxx
    else:
        K, k = np.zeros((T, m, n)), np.zeros((T, m))
        Vx, Vxx = np.zeros((T + 1, n)), np.zeros((T + 1, n, n))
        notes = list(notes) + ["no backward pass at the returned trajectory: K, k, Vx and Vxx "
                               "are zero"]
    if d is not None and s.at_nominal:
        g = adjoint_gradient(d, nt, Vxx if bw is not None else None)
        pg, n_active = _projected_gradient(g, U, problem.u_min, problem.u_max, o.bound_tol)
        stationarity = float(np.max(np.abs(pg)))
    else:
        stationarity, n_active = float("inf"), 0
    if problem.noise is not None and bw is not None:
        # expected cost of the returned policy u = U + K δx under the local model: the
        # v⁰ recursion of Todorov & Li (2005) without the (not applied) feed-forward k
        expected_cost = J + float(bw.noise_cost)
    else:
        expected_cost = J
    n_acc = sum(r.accepted for r in s.trace)
    msg = (f"{status.describe} Cost {J:.9g} after {it} iterations ({n_acc} accepted), "
           f"stationarity {stationarity:.3g}, {n_active} active bounds, lambda {lam:.3g}.")
    if notes:
        msg += " Notes: " + "; ".join(notes) + "."
    meta = problem.metadata()
    meta.update(line_search=o.line_search, reg_type=o.reg_type, alphas=list(o.alphas),
                expected_cost_line_search=o.expected_cost_line_search,
                solve_time=time.perf_counter() - ctx.t_start, notes=list(notes),
                qp_solves=int(s.qp[0]), qp_iterations=int(s.qp[1]))
    res = Result(X=X, U=U, K=K, k=k, Vx=Vx, Vxx=Vxx, cost=J, cost_per_step=cps,
                 expected_cost=expected_cost, iterations=it, converged=status.converged,
                 status=status, message=msg, stationarity=stationarity,
                 stationarity_relative=stationarity / max(1.0, J) if np.isfinite(J) else float("inf"),
                 n_active_bounds=n_active, lambda_final=float(lam), trace=tuple(s.trace),
                 metadata=meta, u_min=problem.u_min, u_max=problem.u_max)
    if o.verbosity >= 1:
        logger.info("ilqg_ld.solve: %s", msg)
    if o.warn and status in _WARN:
        warnings.warn(msg, ConvergenceWarning, stacklevel=3)
    return res
