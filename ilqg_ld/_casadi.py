"""casadi back end of :meth:`Problem.from_casadi`.

Builds, once per problem, three compiled casadi Functions evaluated through
``Function.buffer()`` (preallocated NumPy buffers, ~10 µs call overhead):

* derivatives: A, B and the exact gradients/Hessians of the costs at every step, one
  ``map`` over the horizon plus the final-cost terms;
* rollout: the closed-loop line-search rollout, ``map`` over α inside ``mapaccum`` over
  time, returning states, clipped controls and costs per step for all α at once;

When every user Function is expandable to SX, the mapped Functions are expanded into one
SX graph each, which removes the per-step call overhead of the casadi virtual machine
(about 2x faster here).
* batched dynamics/costs for the generic NumPy entry points.

Memory layout: a casadi (rows, cols) dense matrix is column-major, so a time-first NumPy
array ``X`` (T+1, n_x) in C order *is* the casadi matrix (n_x, T+1). Matrices per step are
emitted as ``vec(M.T)`` (row-major flattening) so that outputs reshape to (T, rows, cols).
"""
from __future__ import annotations

import logging

import numpy as np

from ._derivatives import Derivatives

__all__ = ["build_casadi_problem"]

logger = logging.getLogger(__name__)


class _Buffered:
    """A casadi Function called through preallocated flat float64 buffers."""

    def __init__(self, fun):
        self.fun = fun
        self.args = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        self.res = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]
        self._trigger = None
        try:
            buf, trigger = fun.buffer()
            for i, a in enumerate(self.args):
                buf.set_arg(i, memoryview(a))
            for i, r in enumerate(self.res):
                buf.set_res(i, memoryview(r))
            self._buf = buf            # keep alive: it points into self.args/self.res
            self._trigger = trigger
        except (AttributeError, NotImplementedError, TypeError):  # older casadi
            self._buf = None

    def __call__(self, *inputs):
        for a, x in zip(self.args, inputs):
            a[:] = np.ravel(x)
        if self._trigger is not None:
            self._trigger()
        else:
            import casadi as ca

            dm = []
            for i, a in enumerate(self.args):
                r, c = self.fun.size_in(i)
                dm.append(ca.DM(a.reshape(c, r).T))
            outs = self.fun.call(dm)
            for r, o in zip(self.res, outs):
                r[:] = np.asarray(o.full()).T.ravel()
        return [r.copy() for r in self.res]


def _check_fun(ca, f, name, n_in, n_out):
    if not isinstance(f, ca.Function):
        raise TypeError(f"{name} must be a casadi.Function, got {type(f).__name__}")
    if f.n_in() != n_in or f.n_out() != n_out:
        raise ValueError(f"{name} must have {n_in} input(s) and {n_out} output(s), got "
                         f"{f.n_in()} and {f.n_out()}")
    for i in range(n_in):
        if f.size2_in(i) != 1:
            raise ValueError(f"{name} input {i} must be a column vector, got shape {f.size_in(i)}")


def _expand(ca, f):
    try:
        return f.expand(), True
    except Exception:  # not expandable to SX (e.g. contains callbacks): stay MX
        return f, False


def build_casadi_problem(cls, dynamics, running_cost, final_cost, horizon, u_min, u_max,
                         noise, dt, integrator, name, backend="auto"):
    import casadi as ca

    from ._problem import _bounds
    from .validation import check_int

    if backend not in ("auto", "numba", "casadi"):
        raise ValueError(f"backend must be one of ['auto', 'casadi', 'numba'], got {backend!r}")
    _check_fun(ca, dynamics, "dynamics", 2, 1)
    _check_fun(ca, running_cost, "running_cost", 2, 1)
    _check_fun(ca, final_cost, "final_cost", 1, 1)
    T = check_int(horizon, "horizon", low=1)
    n, m = dynamics.size1_in(0), dynamics.size1_in(1)
    if dynamics.size_out(0) != (n, 1):
        raise ValueError(f"dynamics must return shape ({n}, 1) (the next state), got "
                         f"{dynamics.size_out(0)}")
    if running_cost.size_in(0) != (n, 1) or running_cost.size_in(1) != (m, 1):
        raise ValueError(f"running_cost inputs must have shapes ({n}, 1) and ({m}, 1), got "
                         f"{running_cost.size_in(0)} and {running_cost.size_in(1)}")
    if running_cost.size_out(0) != (1, 1):
        raise ValueError(f"running_cost must return a scalar, got shape {running_cost.size_out(0)}")
    if final_cost.size_in(0) != (n, 1) or final_cost.size_out(0) != (1, 1):
        raise ValueError(f"final_cost must map ({n}, 1) to a scalar, got "
                         f"{final_cost.size_in(0)} -> {final_cost.size_out(0)}")
    f, f_sx = _expand(ca, dynamics)
    L, l_sx = _expand(ca, running_cost)
    Lf, lf_sx = _expand(ca, final_cost)
    Sym = ca.SX if (f_sx and l_sx and lf_sx) else ca.MX

    def rowvec(M):
        return ca.vec(ca.densify(M).T)

    # --- derivatives over the horizon, one call --------------------------------------------
    x = Sym.sym("x", n)
    u = Sym.sym("u", m)
    xn = f(x, u)
    ell = L(x, u)
    H, g = ca.hessian(ell, ca.vertcat(x, u))
    step_d = ca.Function("ilqg_step_derivs", [x, u], [
        rowvec(ca.jacobian(xn, x)), rowvec(ca.jacobian(xn, u)), ca.densify(g[:n]),
        ca.densify(g[n:]), rowvec(H[:n, :n]), rowvec(H[n:, :n]), rowvec(H[n:, n:])])
    xf = Sym.sym("xf", n)
    Hf, gf = ca.hessian(Lf(xf), xf)
    final_d = ca.Function("ilqg_final_derivs", [xf], [ca.densify(gf), rowvec(Hf)])
    Xs = ca.MX.sym("X", n, T + 1)
    Us = ca.MX.sym("U", m, T)
    outs = list(step_d.map(T)(Xs[:, :T], Us)) + list(final_d(Xs[:, T]))
    deriv_fun = ca.Function("ilqg_derivatives", [Xs, Us], outs)
    deriv = _Buffered(deriv_fun.expand() if Sym is ca.SX else deriv_fun)

    def derivatives(X, U):
        A, B, lx, lu, lxx, lux, luu, lfx, lfxx = deriv(X, U)
        return Derivatives(A.reshape(T, n, n), B.reshape(T, n, m), lx.reshape(T, n),
                           lu.reshape(T, m), lxx.reshape(T, n, n), lux.reshape(T, m, n),
                           luu.reshape(T, m, m), lfx, lfxx.reshape(n, n))

    def linearize(X, U):
        d = derivatives(np.asarray(X, dtype=np.float64), np.asarray(U, dtype=np.float64))
        return d.A, d.B

    def quadratize(X, U):
        d = derivatives(np.asarray(X, dtype=np.float64), np.asarray(U, dtype=np.float64))
        return d.lx, d.lu, d.lxx, d.lux, d.luu, d.lfx, d.lfxx

    # --- fused closed-loop rollout: mapaccum over t, map over alpha ------------------------
    lo = _bounds(u_min, "u_min", m, -np.inf)
    hi = _bounds(u_max, "u_max", m, np.inf)
    xb = Sym.sym("xb", n)
    ub = Sym.sym("ub", m)
    kk = Sym.sym("k", m)
    Kv = Sym.sym("K", m * n)
    a = Sym.sym("alpha")
    uc = ub + a * kk + ca.mtimes(ca.reshape(Kv, n, m).T, x - xb)
    if np.isfinite(lo).any() or np.isfinite(hi).any():
        uc = ca.fmin(ca.fmax(uc, ca.DM(np.where(np.isfinite(lo), lo, -1e300))),
                     ca.DM(np.where(np.isfinite(hi), hi, 1e300)))
    step_r = ca.Function("ilqg_closed_loop_step", [x, xb, ub, kk, Kv, a],
                         [f(x, uc), uc, L(x, uc)])
    mapped = {}

    def build_rollout(na):
        # all alphas advance together: one step function over (n, na), accumulated over t
        step_a = step_r.map("ilqg_closed_loop_steps", "serial", na, [1, 2, 3, 4], [])
        acc = step_a.mapaccum("ilqg_closed_loop", T)
        X0 = ca.MX.sym("x0", n)
        Xb = ca.MX.sym("Xbar", n, T + 1)
        Ub = ca.MX.sym("Ubar", m, T)
        Kk = ca.MX.sym("k", m, T)
        KK = ca.MX.sym("K", m * n, T)
        al = ca.MX.sym("alpha", 1, na)
        Xr, Ur, Lr = acc(ca.repmat(X0, 1, na), Xb[:, :T], Ub, Kk, KK, ca.repmat(al, 1, T))
        lf_all = Lf.map(na)(Xr[:, (T - 1) * na:])
        fun = ca.Function("ilqg_rollouts", [X0, Xb, Ub, Kk, KK, al], [Xr, Ur, Lr, lf_all])
        if Sym is ca.SX:
            fun = fun.expand()      # one SX graph: no per-step call overhead in the VM
        return _Buffered(fun)

    def rollout(x0, Xbar, Ubar, k, K, alphas):
        alphas = np.atleast_1d(np.asarray(alphas, dtype=np.float64))
        na = alphas.size
        if na not in mapped:
            mapped[na] = build_rollout(na)
        Xr, Ur, Lr, lf_all = mapped[na](x0, Xbar, Ubar, k, K, alphas)
        X = np.empty((na, T + 1, n))
        X[:, 0] = x0
        X[:, 1:] = Xr.reshape(T, na, n).transpose(1, 0, 2)
        C = np.empty((na, T + 1))
        C[:, :T] = Lr.reshape(T, na).T
        C[:, T] = lf_all
        return X, Ur.reshape(T, na, m).transpose(1, 0, 2), C

    kernel_backend = "casadi"
    if backend != "casadi" and Sym is ca.SX:
        # kernels are compiled here, not on first call, so that "auto" can still fall back
        try:
            from ._casadi_numba import build_numba_kernels

            nb_roll, nb_der = build_numba_kernels(ca, f, L, Lf, step_d, final_d)
            kernel_backend = "numba"
        except (NotImplementedError, ImportError) as e:
            if backend == "numba":
                raise
            logger.warning("Problem.from_casadi: numba back end unavailable (%s); using "
                           "casadi's evaluator", str(e).split("; use backend")[0].splitlines()[0])
            logger.debug("numba back-end failure in full", exc_info=True)
    elif backend == "numba":
        raise NotImplementedError("backend='numba' needs Functions expandable to SX")
    if kernel_backend == "numba":
        lo_c, hi_c = np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)

        def _c(a):
            # writable C-contiguous float64: one compiled signature only
            if (type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous
                    and a.flags.writeable):
                return a
            return np.array(a, dtype=np.float64, order="C")

        def nb_derivatives(X, U):
            out = (np.empty((T, n * n)), np.empty((T, n * m)), np.empty((T, n)),
                   np.empty((T, m)), np.empty((T, n * n)), np.empty((T, m * n)),
                   np.empty((T, m * m)), np.empty(n), np.empty(n * n))
            nb_der(_c(X), _c(U), *out)
            A, B, lx, lu, lxx, lux, luu, lfx, lfxx = out
            return Derivatives(A.reshape(T, n, n), B.reshape(T, n, m), lx, lu,
                               lxx.reshape(T, n, n), lux.reshape(T, m, n), luu.reshape(T, m, m),
                               lfx, lfxx.reshape(n, n))

        def nb_rollout(x0, Xbar, Ubar, k, K, alphas):
            alphas = _c(np.atleast_1d(alphas))
            na = alphas.size
            X = np.empty((na, T + 1, n))
            Uo = np.empty((na, T, m))
            C = np.empty((na, T + 1))
            nb_roll(_c(x0), _c(Xbar), _c(Ubar), _c(k), _c(K), alphas, lo_c, hi_c, X, Uo, C)
            return X, Uo, C

        derivatives, rollout = nb_derivatives, nb_rollout   # linearize/quadratize follow

    # --- NumPy-vectorised dynamics and costs -------------------------------------------------
    cache = {}

    def batched(fun, key, N):
        if (key, N) not in cache:
            if len(cache) > 32:
                cache.clear()
            cache[(key, N)] = fun.map(N)
        return cache[(key, N)]

    def np_dynamics(X, U, t=None):
        X = np.asarray(X, dtype=np.float64)
        U = np.asarray(U, dtype=np.float64)
        shape = np.broadcast_shapes(X.shape[:-1], U.shape[:-1])
        Xf = np.broadcast_to(X, shape + (n,)).reshape(-1, n)
        Uf = np.broadcast_to(U, shape + (m,)).reshape(-1, m)
        N = Xf.shape[0]
        out = np.asarray(batched(f, "f", N)(Xf.T, Uf.T).full()).T
        return out.reshape(shape + (n,))

    def np_running_cost(X, U, t=None):
        X = np.asarray(X, dtype=np.float64)
        U = np.asarray(U, dtype=np.float64)
        shape = np.broadcast_shapes(X.shape[:-1], U.shape[:-1])
        Xf = np.broadcast_to(X, shape + (n,)).reshape(-1, n)
        Uf = np.broadcast_to(U, shape + (m,)).reshape(-1, m)
        out = np.asarray(batched(L, "l", Xf.shape[0])(Xf.T, Uf.T).full()).ravel()
        return out.reshape(shape)

    def np_final_cost(X):
        X = np.asarray(X, dtype=np.float64)
        shape = X.shape[:-1]
        Xf = X.reshape(-1, n)
        out = np.asarray(batched(Lf, "lf", Xf.shape[0])(Xf.T).full()).ravel()
        return out.reshape(shape)

    prob = cls(np_dynamics, np_running_cost, np_final_cost, n, m, T, u_min=u_min, u_max=u_max,
               linearize=linearize, quadratize=quadratize, noise=noise, dt=dt,
               integrator=integrator, rollout=rollout, name=name)
    prob.derivative_source = "casadi"
    prob.cost_derivative_source = "casadi"
    prob.kernel_backend = kernel_backend
    prob._fused_derivatives = derivatives
    prob.casadi_functions = {"dynamics": dynamics, "running_cost": running_cost,
                             "final_cost": final_cost}
    return prob
