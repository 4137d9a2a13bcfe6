"""casadi back end of :meth:`Problem.from_casadi`.

:class:`CasadiModel` builds, once per problem, compiled casadi Functions evaluated through
``Function.buffer()`` (preallocated NumPy buffers, low call overhead):

* derivatives: A, B and the exact gradients/Hessians of the costs at every step, one
  ``map`` over the horizon plus the final-cost terms;
* rollout: the closed-loop line-search rollout, ``map`` over α inside ``mapaccum`` over
  time, returning states, clipped controls and costs per step for all α at once;
* batched dynamics/costs for the generic NumPy entry points.

When every user Function is expandable to SX, the mapped Functions are expanded into one
SX graph each, which removes the per-step call overhead of the casadi virtual machine.

Memory layout: a casadi (rows, cols) dense matrix is column-major, so a time-first NumPy
array ``X`` (T+1, n_x) in C order *is* the casadi matrix (n_x, T+1). Matrices per step are
emitted as ``vec(M.T)`` (row-major flattening) so that outputs reshape to (T, rows, cols).
"""
from __future__ import annotations

import logging

import numpy as np

from ._derivatives import Derivatives
from .validation import check_int

__all__ = ["CasadiModel", "check_casadi_functions"]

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


def check_casadi_functions(dynamics, running_cost, final_cost, horizon, backend="auto"):
    """Check the arguments of :meth:`Problem.from_casadi`; returns ``(T, n_x, n_u)``.

    Raises ``ValueError`` for an unknown ``backend``, a bad horizon or wrong Function shapes,
    ``TypeError`` if an argument is not a ``casadi.Function``.
    """
    import casadi as ca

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
    return T, n, m


def _rowvec(ca, M):
    return ca.vec(ca.densify(M).T)


def _c(a):
    """``a`` as a writable C-contiguous float64 array: the numba kernels' one signature."""
    if (type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous
            and a.flags.writeable):
        return a
    return np.array(a, dtype=np.float64, order="C")


class CasadiModel:
    """The compiled casadi Functions of one problem, with the solver's entry points.

    Parameters
    ----------
    dynamics, running_cost, final_cost : casadi.Function
        As for :meth:`Problem.from_casadi`, already checked by :func:`check_casadi_functions`.
    horizon : int
        Number of control steps T (checked).
    u_min, u_max : ndarray, shape (n_u,)
        Checked control bounds (±inf for none).
    backend : {"auto", "numba", "casadi"}
        Evaluation back end of :meth:`derivatives` and :meth:`rollout`, see
        :meth:`Problem.from_casadi`.

    Attributes
    ----------
    kernel_backend : {"numba", "casadi"}
        The back end in use.
    derivatives : callable
        ``derivatives(X, U) -> Derivatives`` along ``X`` (T+1, n_x), ``U`` (T, n_u), one call.
    rollout : callable
        The fused closed-loop rollout of :class:`Problem` (``rollout`` argument): returns
        ``(X, U, cost_per_step)`` for all α at once.
    """

    def __init__(self, dynamics, running_cost, final_cost, horizon, u_min, u_max,
                 backend="auto"):
        import casadi as ca

        self.T, self.n, self.m = horizon, dynamics.size1_in(0), dynamics.size1_in(1)
        self.f, f_sx = _expand(ca, dynamics)
        self.L, l_sx = _expand(ca, running_cost)
        self.Lf, lf_sx = _expand(ca, final_cost)
        self.sx = f_sx and l_sx and lf_sx
        Sym = ca.SX if self.sx else ca.MX
        x = Sym.sym("x", self.n)
        self._step_d, self._final_d, self._deriv = self._derivative_functions(ca, Sym, x)
        self._step_r = self._closed_loop_step(ca, Sym, x, u_min, u_max)
        self._rollouts = {}         # n_alpha -> buffered rollout Function
        self._maps = {}             # (key, N) -> Function mapped over N points
        self.kernel_backend = "casadi"
        self.derivatives, self.rollout = self._casadi_derivatives, self._casadi_rollout
        if backend != "casadi" and self.sx:
            self._try_numba(ca, backend, u_min, u_max)
        elif backend == "numba":
            raise NotImplementedError("backend='numba' needs Functions expandable to SX")

    # --- construction -----------------------------------------------------------------------
    def _derivative_functions(self, ca, Sym, x):
        """Per-step and final derivative Functions, and all of them over the horizon
        (buffered): A, B, lx, lu, lxx, lux, luu, lfx, lfxx in one call."""
        T, n, m = self.T, self.n, self.m
        u = Sym.sym("u", m)
        xn = self.f(x, u)
        ell = self.L(x, u)
        H, g = ca.hessian(ell, ca.vertcat(x, u))
        step_d = ca.Function("ilqg_step_derivs", [x, u], [
            _rowvec(ca, ca.jacobian(xn, x)), _rowvec(ca, ca.jacobian(xn, u)),
            ca.densify(g[:n]), ca.densify(g[n:]), _rowvec(ca, H[:n, :n]),
            _rowvec(ca, H[n:, :n]), _rowvec(ca, H[n:, n:])])
        xf = Sym.sym("xf", n)
        Hf, gf = ca.hessian(self.Lf(xf), xf)
        final_d = ca.Function("ilqg_final_derivs", [xf], [ca.densify(gf), _rowvec(ca, Hf)])
        Xs = ca.MX.sym("X", n, T + 1)
        Us = ca.MX.sym("U", m, T)
        outs = list(step_d.map(T)(Xs[:, :T], Us)) + list(final_d(Xs[:, T]))
        deriv_fun = ca.Function("ilqg_derivatives", [Xs, Us], outs)
        return step_d, final_d, _Buffered(deriv_fun.expand() if self.sx else deriv_fun)

    def _closed_loop_step(self, ca, Sym, x, lo, hi):
        """One closed-loop step ``(x, xb, ub, k, vec K, α) -> (x_next, u, l)``, u clipped."""
        n, m = self.n, self.m
        xb = Sym.sym("xb", n)
        ub = Sym.sym("ub", m)
        kk = Sym.sym("k", m)
        Kv = Sym.sym("K", m * n)
        a = Sym.sym("alpha")
        uc = ub + a * kk + ca.mtimes(ca.reshape(Kv, n, m).T, x - xb)
        if np.isfinite(lo).any() or np.isfinite(hi).any():
            uc = ca.fmin(ca.fmax(uc, ca.DM(np.where(np.isfinite(lo), lo, -1e300))),
                         ca.DM(np.where(np.isfinite(hi), hi, 1e300)))
        return ca.Function("ilqg_closed_loop_step", [x, xb, ub, kk, Kv, a],
                           [self.f(x, uc), uc, self.L(x, uc)])

    def _rollout_function(self, na):
        """The buffered rollout of ``na`` step sizes: ``map`` over α inside ``mapaccum``
        over time, all α advancing together as one (n_x, na) step."""
        import casadi as ca

        T, n, m = self.T, self.n, self.m
        step_a = self._step_r.map("ilqg_closed_loop_steps", "serial", na, [1, 2, 3, 4], [])
        acc = step_a.mapaccum("ilqg_closed_loop", T)
        X0 = ca.MX.sym("x0", n)
        Xb = ca.MX.sym("Xbar", n, T + 1)
        Ub = ca.MX.sym("Ubar", m, T)
        Kk = ca.MX.sym("k", m, T)
        KK = ca.MX.sym("K", m * n, T)
        al = ca.MX.sym("alpha", 1, na)
        Xr, Ur, Lr = acc(ca.repmat(X0, 1, na), Xb[:, :T], Ub, Kk, KK, ca.repmat(al, 1, T))
        lf_all = self.Lf.map(na)(Xr[:, (T - 1) * na:])
        fun = ca.Function("ilqg_rollouts", [X0, Xb, Ub, Kk, KK, al], [Xr, Ur, Lr, lf_all])
        if self.sx:
            fun = fun.expand()      # one SX graph: no per-step call overhead in the VM
        return _Buffered(fun)

    def _try_numba(self, ca, backend, lo, hi):
        """Switch :meth:`derivatives` and :meth:`rollout` to numba kernels translated from
        the SX graphs; with ``backend="auto"``, stay on casadi (logged) if that fails."""
        # kernels are compiled here, not on first call, so that "auto" can still fall back
        try:
            from ._casadi_numba import build_numba_kernels

            self._nb_roll, self._nb_der = build_numba_kernels(
                ca, self.f, self.L, self.Lf, self._step_d, self._final_d)
        except (NotImplementedError, ImportError) as e:
            if backend == "numba":
                raise
            logger.warning("Problem.from_casadi: numba back end unavailable (%s); using "
                           "casadi's evaluator", str(e).split("; use backend")[0].splitlines()[0])
            logger.debug("numba back-end failure in full", exc_info=True)
            return
        self.kernel_backend = "numba"
        self._lo_c, self._hi_c = np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
        self.derivatives, self.rollout = self._numba_derivatives, self._numba_rollout

    # --- derivatives and rollouts (the solver's hot path) --------------------------------
    def _casadi_derivatives(self, X, U):
        T, n, m = self.T, self.n, self.m
        A, B, lx, lu, lxx, lux, luu, lfx, lfxx = self._deriv(X, U)
        return Derivatives(A.reshape(T, n, n), B.reshape(T, n, m), lx.reshape(T, n),
                           lu.reshape(T, m), lxx.reshape(T, n, n), lux.reshape(T, m, n),
                           luu.reshape(T, m, m), lfx, lfxx.reshape(n, n))

    def _numba_derivatives(self, X, U):
        T, n, m = self.T, self.n, self.m
        out = (np.empty((T, n * n)), np.empty((T, n * m)), np.empty((T, n)),
               np.empty((T, m)), np.empty((T, n * n)), np.empty((T, m * n)),
               np.empty((T, m * m)), np.empty(n), np.empty(n * n))
        self._nb_der(_c(X), _c(U), *out)
        A, B, lx, lu, lxx, lux, luu, lfx, lfxx = out
        return Derivatives(A.reshape(T, n, n), B.reshape(T, n, m), lx, lu,
                           lxx.reshape(T, n, n), lux.reshape(T, m, n), luu.reshape(T, m, m),
                           lfx, lfxx.reshape(n, n))

    def _casadi_rollout(self, x0, Xbar, Ubar, k, K, alphas):
        T, n, m = self.T, self.n, self.m
        alphas = np.atleast_1d(np.asarray(alphas, dtype=np.float64))
        na = alphas.size
        if na not in self._rollouts:
            self._rollouts[na] = self._rollout_function(na)
        Xr, Ur, Lr, lf_all = self._rollouts[na](x0, Xbar, Ubar, k, K, alphas)
        X = np.empty((na, T + 1, n))
        X[:, 0] = x0
        X[:, 1:] = Xr.reshape(T, na, n).transpose(1, 0, 2)
        C = np.empty((na, T + 1))
        C[:, :T] = Lr.reshape(T, na).T
        C[:, T] = lf_all
        return X, Ur.reshape(T, na, m).transpose(1, 0, 2), C

    def _numba_rollout(self, x0, Xbar, Ubar, k, K, alphas):
        T, n, m = self.T, self.n, self.m
        alphas = _c(np.atleast_1d(alphas))
        na = alphas.size
        X = np.empty((na, T + 1, n))
        Uo = np.empty((na, T, m))
        C = np.empty((na, T + 1))
        self._nb_roll(_c(x0), _c(Xbar), _c(Ubar), _c(k), _c(K), alphas, self._lo_c,
                      self._hi_c, X, Uo, C)
        return X, Uo, C

    def linearize(self, X, U):
        """``(A, B)`` along ``X`` (T+1, n_x), ``U`` (T, n_u), see :class:`Problem`."""
        d = self.derivatives(np.asarray(X, dtype=np.float64), np.asarray(U, dtype=np.float64))
        return d.A, d.B

    def quadratize(self, X, U):
        """``(lx, lu, lxx, lux, luu, lfx, lfxx)`` along ``X``, ``U``, see :class:`Problem`."""
        d = self.derivatives(np.asarray(X, dtype=np.float64), np.asarray(U, dtype=np.float64))
        return d.lx, d.lu, d.lxx, d.lux, d.luu, d.lfx, d.lfxx

    # --- NumPy-vectorised dynamics and costs -----------------------------------------------
    def _mapped(self, fun, key, N):
        """``fun`` mapped over N points (a small cache of the last sizes used)."""
        if (key, N) not in self._maps:
            if len(self._maps) > 32:
                self._maps.clear()
            self._maps[(key, N)] = fun.map(N)
        return self._maps[(key, N)]

    def _pairs(self, X, U):
        """Leading shape of ``X`` (..., n_x), ``U`` (..., n_u) broadcast, and both flattened
        over it to (N, n_x), (N, n_u)."""
        X = np.asarray(X, dtype=np.float64)
        U = np.asarray(U, dtype=np.float64)
        shape = np.broadcast_shapes(X.shape[:-1], U.shape[:-1])
        Xf = np.broadcast_to(X, shape + (self.n,)).reshape(-1, self.n)
        Uf = np.broadcast_to(U, shape + (self.m,)).reshape(-1, self.m)
        return shape, Xf, Uf

    def dynamics(self, X, U, t=None):
        """Next states (..., n_x) of ``X`` (..., n_x), ``U`` (..., n_u) (broadcast)."""
        shape, Xf, Uf = self._pairs(X, U)
        out = np.asarray(self._mapped(self.f, "f", Xf.shape[0])(Xf.T, Uf.T).full()).T
        return out.reshape(shape + (self.n,))

    def running_cost(self, X, U, t=None):
        """Running costs (...) of ``X`` (..., n_x), ``U`` (..., n_u) (broadcast)."""
        shape, Xf, Uf = self._pairs(X, U)
        out = np.asarray(self._mapped(self.L, "l", Xf.shape[0])(Xf.T, Uf.T).full()).ravel()
        return out.reshape(shape)

    def final_cost(self, X):
        """Final costs (...) of ``X`` (..., n_x)."""
        X = np.asarray(X, dtype=np.float64)
        shape = X.shape[:-1]
        Xf = X.reshape(-1, self.n)
        out = np.asarray(self._mapped(self.Lf, "lf", Xf.shape[0])(Xf.T).full()).ravel()
        return out.reshape(shape)
