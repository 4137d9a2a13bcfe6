"""Optimal-control problem definition for :func:`ilqg_ld.solve`.

A problem is a discrete map ``x_{t+1} = Φ(x_t, u_t, t)``, a running cost ``ℓ_t(x_t, u_t)``
(which **already includes the Δt factor**), a final cost ``ℓ_f(x_T)``, a horizon T and
optional box bounds on u. All callables are vectorised over leading batch axes.
"""
from __future__ import annotations

import numbers
from typing import Callable, Optional

import numpy as np

from ._derivatives import (Derivatives, fd_cost_derivatives, fd_dynamics_jacobians,
                           fd_final_derivatives)
from ._noise import NoiseModel
from .validation import as_float_array, check_int

__all__ = ["Problem", "NoiseModel"]


def _bounds(value, name, n_u, default):
    if value is None:
        return np.full(n_u, default)
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n_u, float(arr))
    if arr.shape != (n_u,):
        raise ValueError(f"{name} must be a scalar or have shape ({n_u},), got {arr.shape}")
    if np.any(np.isnan(arr)):
        i = int(np.flatnonzero(np.isnan(arr))[0])
        raise ValueError(f"{name} must not contain NaN (use {'-' if default < 0 else '+'}inf for "
                         f"no bound), got {name}[{i}] = nan")
    # -inf is "no lower bound", +inf "no upper bound"; the opposite infinity is an empty box
    wrong = np.flatnonzero(arr == -default)
    if wrong.size:
        i = int(wrong[0])
        raise ValueError(f"{name} must be finite or {'-' if default < 0 else '+'}inf (no bound), "
                         f"got {name}[{i}] = {arr[i]}")
    return arr


def _check_bounds(u_min, u_max, n_u):
    """Both bound vectors (n_u,), checked: no NaN, no empty side, ``u_min <= u_max``."""
    lo = _bounds(u_min, "u_min", n_u, -np.inf)
    hi = _bounds(u_max, "u_max", n_u, np.inf)
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"u_min must be <= u_max elementwise; violated at index {i} "
                         f"(u_min={lo[i]}, u_max={hi[i]})")
    return lo, hi


def _check_dt(dt):
    """``dt`` as a float, or None; a finite float > 0."""
    if dt is None:
        return None
    if isinstance(dt, bool) or not isinstance(dt, numbers.Real):
        raise TypeError(f"dt must be a real number or None, got {type(dt).__name__}")
    v = float(dt)
    if not (np.isfinite(v) and v > 0.0):
        raise ValueError(f"dt must be None or a finite number > 0, got {v}")
    return v


class Problem:
    """A finite-horizon, box-constrained optimal-control problem.

    Parameters
    ----------
    dynamics : callable
        ``dynamics(X, U, t) -> X_next``: the discrete step, vectorised. ``X`` shape
        (..., n_x), ``U`` (..., n_u), ``t`` an int array broadcastable to ``X.shape[:-1]``;
        returns (..., n_x).
    running_cost : callable
        ``running_cost(X, U, t) -> (...)``: ℓ_t including the Δt factor, vectorised likewise.
    final_cost : callable
        ``final_cost(X) -> (...)``: ℓ_f, vectorised over leading axes of ``X`` (..., n_x).
    n_x, n_u : int
        State and control dimensions (>= 1).
    horizon : int
        Number of control steps T (>= 1); trajectories have T+1 states.
    u_min, u_max : float or array_like, shape (n_u,), optional
        Control bounds (None for none). Must satisfy ``u_min <= u_max`` elementwise;
        ``u_min`` must be finite or -inf (no lower bound), ``u_max`` finite or +inf (no
        upper bound); NaN is rejected.
    linearize : callable, optional
        ``linearize(X, U) -> (A, B)`` for a whole trajectory in one call: ``X`` shape (T+1, n_x)
        (row t is x_t), ``U`` (T, n_u); returns ``A`` (T, n_x, n_x) = ∂x_{t+1}/∂x_t and ``B``
        (T, n_x, n_u) = ∂x_{t+1}/∂u_t. Default: batched central finite differences of
        ``dynamics``.
    quadratize : callable, optional
        ``quadratize(X, U) -> (lx, lu, lxx, lux, luu, lfx, lfxx)`` with shapes (T, n_x),
        (T, n_u), (T, n_x, n_x), (T, n_u, n_x), (T, n_u, n_u), (n_x,), (n_x, n_x) for
        ``X`` (T+1, n_x), ``U`` (T, n_u). Default: batched finite differences of the costs.
    noise : NoiseModel, optional
        Control-dependent (and optionally additive/state-dependent) noise; the backward
        pass then optimises the expected cost (Todorov & Li 2005).
    dt : float, optional
        Time step [s], reported in results. Must be None or a finite number > 0.
    integrator : str, optional
        A label only, reported in results: the name of the discretisation by which the
        caller obtained ``dynamics`` (e.g. ``"semi_implicit_euler"``). ``Problem`` integrates
        nothing: ``dynamics`` must already be the discrete step. For a continuous-time
        ``ẋ = f(x, u, t)`` use :meth:`Problem.from_ode`, which applies the integrator.
    rollout : callable, optional
        Fused closed-loop line-search rollout, ``rollout(x0, Xbar, Ubar, k, K, alphas)`` with
        ``x0`` (n_x,), ``Xbar`` (T+1, n_x), ``Ubar`` (T, n_u), ``k`` (T, n_u), ``K``
        (T, n_u, n_x), ``alphas`` (n_alpha,), returning ``(X, U)`` or ``(X, U, cost_per_step)``
        with shapes (n_alpha, T+1, n_x), (n_alpha, T, n_u), (n_alpha, T+1). It must compute
        ``u_t = clip(Ubar_t + α k_t + K_t (x_t − Xbar_t), u_min, u_max)`` and
        ``x_{t+1} = dynamics(x_t, u_t, t)`` from ``x_0 = x0`` for every α, exactly as the
        default NumPy loop does; derivative/dynamics sources with a compiled model (casadi,
        the learned-model adapter) supply one to run the whole line search in one call.
    name : str, optional
        Label used in logs and metadata.

    Notes
    -----
    The total cost is ``J = Σ_{t<T} ℓ_t(x_t, u_t) + ℓ_f(x_T)``. The problem is immutable
    in use: :func:`ilqg_ld.solve` never modifies it.
    """

    def __init__(self, dynamics: Callable, running_cost: Callable, final_cost: Callable,
                 n_x: int, n_u: int, horizon: int, u_min=None, u_max=None,
                 linearize: Optional[Callable] = None, quadratize: Optional[Callable] = None,
                 noise: Optional[NoiseModel] = None, *, dt: Optional[float] = None,
                 integrator: Optional[str] = None, rollout: Optional[Callable] = None,
                 name: Optional[str] = None):
        for fname, f in (("dynamics", dynamics), ("running_cost", running_cost),
                         ("final_cost", final_cost)):
            if not callable(f):
                raise TypeError(f"{fname} must be callable, got {type(f).__name__}")
        for fname, f in (("linearize", linearize), ("quadratize", quadratize),
                         ("rollout", rollout)):
            if f is not None and not callable(f):
                raise TypeError(f"{fname} must be callable or None, got {type(f).__name__}")
        if noise is not None and not isinstance(noise, NoiseModel):
            raise TypeError(f"noise must be a NoiseModel or None, got {type(noise).__name__}")
        self.n_x = check_int(n_x, "n_x", low=1)
        self.n_u = check_int(n_u, "n_u", low=1)
        self.horizon = check_int(horizon, "horizon", low=1)
        self.u_min, self.u_max = _check_bounds(u_min, u_max, self.n_u)
        dt = _check_dt(dt)
        self.u_min.setflags(write=False)
        self.u_max.setflags(write=False)
        self.dynamics = dynamics
        self.running_cost = running_cost
        self.final_cost = final_cost
        self.linearize = linearize
        self.quadratize = quadratize
        self.noise = noise
        self.dt = dt
        self.integrator = integrator
        self.rollout = rollout
        self.name = name
        self._fused_derivatives = None   # set by from_casadi: all derivatives in one call
        self._integrated_by = "user"     # "ilqg_ld" when from_ode built the discrete step
        self.derivative_source = "user" if linearize is not None else "finite_differences"
        self.cost_derivative_source = "user" if quadratize is not None else "finite_differences"

    # constructors -----------------------------------------------------------------------
    @classmethod
    def from_ode(cls, ode, running_cost, final_cost, n_x, n_u, horizon, u_min=None, u_max=None,
                 quadratize=None, noise=None, *, dt, integrator="rk4", substeps=1,
                 name=None) -> "Problem":
        """Build a problem whose discrete step integrates a continuous-time ODE.

        The step is ``x_{t+1} = Φ(x_t, u_t, t)`` with ``Φ`` the integrator applied to
        ``ẋ = ode(x, u, t)`` over ``dt``, the control held constant over the step
        (zero-order hold); Jacobians by central finite differences of ``Φ``.

        Parameters
        ----------
        ode : callable
            ``ode(X, U, t) -> Xdot``: the time derivative [state units/s], vectorised like
            ``dynamics`` of :class:`Problem` (``t`` is the step index, the same in every
            sub-step); returns an array of the shape of ``X`` (..., n_x).
        running_cost, final_cost, n_x, n_u, horizon, u_min, u_max, quadratize, noise
            As for :class:`Problem` (``running_cost`` includes the Δt factor).
        dt : float
            Keyword-only, required: the control interval [s], a finite number > 0.
        integrator : {"rk4", "euler"}, default="rk4"
            The classical fourth-order Runge–Kutta method or explicit Euler (order 1).
        substeps : int, default=1
            Equal sub-steps of ``dt / substeps`` per control step. Must be >= 1.
        name : str, optional

        Returns
        -------
        Problem
            With ``dt``, ``integrator`` and ``metadata()["integrated_by"] == "ilqg_ld"``
            (``"user"`` for a problem built from a discrete step).

        Raises
        ------
        TypeError
            If ``ode`` is not callable or ``dt``/``substeps`` have the wrong type.
        ValueError
            For ``dt`` missing, not finite or <= 0, an unknown ``integrator``,
            ``substeps`` < 1, or (when called) ``ode`` returning the wrong shape.

        Examples
        --------
        >>> import numpy as np, ilqg_ld
        >>> prob = ilqg_ld.Problem.from_ode(lambda X, U, t: -X + U,
        ...                                 lambda X, U, t: 0.01 * (U**2).sum(-1),
        ...                                 lambda X: ((X - 1.0)**2).sum(-1), 1, 1, 20, dt=0.1)
        >>> bool(np.isclose(prob.step(np.zeros(1), np.ones(1), 0)[0], 1 - np.exp(-0.1)))
        True
        """
        from ._integrators import ODE_INTEGRATORS, ode_step
        from .validation import check_choice

        if not callable(ode):
            raise TypeError(f"ode must be callable, got {type(ode).__name__}")
        if dt is None:
            raise ValueError("dt must be given (the integration step [s]) for Problem.from_ode")
        dt = _check_dt(dt)
        check_choice(integrator, "integrator", ODE_INTEGRATORS)
        substeps = check_int(substeps, "substeps", low=1)
        label = integrator if substeps == 1 else f"{integrator} x{substeps}"
        prob = cls(ode_step(ode, integrator, dt, substeps), running_cost, final_cost, n_x, n_u,
                   horizon, u_min=u_min, u_max=u_max, quadratize=quadratize, noise=noise,
                   dt=dt, integrator=label, name=name)
        prob._integrated_by = "ilqg_ld"
        return prob

    @classmethod
    def from_casadi(cls, dynamics, running_cost, final_cost, horizon, u_min=None, u_max=None,
                    noise=None, *, dt=None, integrator=None, name=None,
                    backend: str = "auto") -> "Problem":
        """Build a problem from casadi Functions with exact, batched derivatives.

        Parameters
        ----------
        dynamics : casadi.Function
            ``(x, u) -> x_next`` with dense column inputs (n_x, 1), (n_u, 1).
        running_cost : casadi.Function
            ``(x, u) -> l`` (scalar, including the Δt factor).
        final_cost : casadi.Function
            ``(x) -> lf`` (scalar).
        horizon : int
            Number of control steps T.
        u_min, u_max : float or array_like, shape (n_u,), optional
            Control bounds, as for :class:`Problem` (checked before any compilation).
        noise : NoiseModel, optional
        dt : float, optional
            Time step [s] (metadata). Must be None or a finite number > 0.
        integrator : str, optional
            Discretisation name (metadata).
        name : str, optional
        backend : {"auto", "numba", "casadi"}, default="auto"
            How the derivative and rollout Functions are evaluated: ``"casadi"`` through
            casadi's virtual machine (``Function.buffer()``); ``"numba"`` by translating the
            expanded SX instructions into numba-compiled loops (a faster line search;
            compiled here, in ``from_casadi``, once per model, which is slow for a large
            graph, then loaded from the disk cache); ``"auto"`` uses numba when
            every Function expands to SX and the translation compiles, else casadi, with a
            logged warning naming the reason. ``"numba"`` raises ``NotImplementedError``
            naming the unsupported casadi operation instead of falling back.
            The casadi path reuses preallocated buffers, so one such problem must not be
            solved from several threads at once; the numba path has no shared state.

        Returns
        -------
        Problem
            With ``linearize``, ``quadratize`` (exact Jacobians, gradients and Hessians for
            the whole horizon in one call) and a fused ``rollout`` over all α;
            ``metadata()["kernels"]`` names the back end used.
        """
        from ._casadi import CasadiModel, check_casadi_functions

        T, n, m = check_casadi_functions(dynamics, running_cost, final_cost, horizon, backend)
        lo, hi = _check_bounds(u_min, u_max, m)
        _check_dt(dt)
        model = CasadiModel(dynamics, running_cost, final_cost, T, lo, hi, backend)
        prob = cls(model.dynamics, model.running_cost, model.final_cost, n, m, T, u_min=u_min,
                   u_max=u_max, linearize=model.linearize, quadratize=model.quadratize,
                   noise=noise, dt=dt, integrator=integrator, rollout=model.rollout, name=name)
        prob.derivative_source = "casadi"
        prob.cost_derivative_source = "casadi"
        prob.kernel_backend = model.kernel_backend
        prob._fused_derivatives = model.derivatives
        prob.casadi_functions = {"dynamics": dynamics, "running_cost": running_cost,
                                 "final_cost": final_cost}
        return prob

    # evaluation helpers used by the solver --------------------------------------------------
    def step(self, X, U, t, *, _check=True):
        """Apply the dynamics with an output shape check; see ``dynamics``."""
        out = np.asarray(self.dynamics(X, U, t), dtype=np.float64)
        if _check and out.shape != np.shape(X):
            raise ValueError(f"dynamics returned shape {out.shape}, expected {np.shape(X)} "
                             "(same as its X argument)")
        return out

    def cost_per_step(self, X, U):
        """Running and final costs, shape (..., T+1), for ``X`` (..., T+1, n_x), ``U`` (..., T, n_u)."""
        T = self.horizon
        lc = np.asarray(self.running_cost(X[..., :T, :], U, np.arange(T)), dtype=np.float64)
        if lc.shape != U.shape[:-1]:
            raise ValueError(f"running_cost returned shape {lc.shape}, expected {U.shape[:-1]}")
        lf = np.asarray(self.final_cost(X[..., T, :]), dtype=np.float64)
        if lf.shape != X.shape[:-2]:
            raise ValueError(f"final_cost returned shape {lf.shape}, expected {X.shape[:-2]}")
        return np.concatenate([lc, lf[..., None]], axis=-1)

    def simulate(self, x0, U):
        """Open-loop rollout ``X`` (T+1, n_x) of ``U`` (T, n_u) from ``x0`` (n_x,)."""
        x0 = as_float_array(x0, "x0", shape=(self.n_x,), finite=False)
        U = as_float_array(U, "U", shape=(self.horizon, self.n_u), finite=False)
        X = np.empty((self.horizon + 1, self.n_x))
        X[0] = x0
        for t in range(self.horizon):
            X[t + 1] = self.step(X[t], U[t], np.asarray(t))
        return X

    def derivatives(self, X, U) -> Derivatives:
        """Dynamics Jacobians and cost derivatives along ``X`` (T+1, n_x), ``U`` (T, n_u)."""
        T, n, m = self.horizon, self.n_x, self.n_u
        if self._fused_derivatives is not None:
            return self._fused_derivatives(X, U)
        if self.linearize is not None:
            AB = self.linearize(X, U)
            A = np.ascontiguousarray(AB[0], dtype=np.float64)
            B = np.ascontiguousarray(AB[1], dtype=np.float64)
            if A.shape != (T, n, n) or B.shape != (T, n, m):
                raise ValueError(f"linearize must return A of shape {(T, n, n)} and B of shape "
                                 f"{(T, n, m)}, got {A.shape} and {B.shape}")
        else:
            A, B = fd_dynamics_jacobians(self.dynamics, X[:T], U, n)
        if self.quadratize is not None:
            q = self.quadratize(X, U)
            want = ((T, n), (T, m), (T, n, n), (T, m, n), (T, m, m), (n,), (n, n))
            if len(q) != 7:
                raise ValueError("quadratize must return 7 arrays (lx, lu, lxx, lux, luu, lfx, "
                                 f"lfxx), got {len(q)}")
            q = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in q)
            for nm, a, w in zip(("lx", "lu", "lxx", "lux", "luu", "lfx", "lfxx"), q, want):
                if a.shape != w:
                    raise ValueError(f"quadratize returned {nm} of shape {a.shape}, expected {w}")
            lx, lu, lxx, lux, luu, lfx, lfxx = q
        else:
            lx, lu, lxx, lux, luu = fd_cost_derivatives(self.running_cost, X[:T], U, n)
            lfx, lfxx = fd_final_derivatives(self.final_cost, X[T])
        return Derivatives(A, B, lx, lu, lxx, lux, luu, lfx, lfxx)

    def metadata(self) -> dict:
        """Problem settings reported in :attr:`Result.metadata`."""
        return {
            "name": self.name,
            "dt": self.dt,
            "integrator": self.integrator,
            "integrated_by": self._integrated_by,
            "horizon": self.horizon,
            "n_x": self.n_x,
            "n_u": self.n_u,
            "u_min": self.u_min.tolist(),
            "u_max": self.u_max.tolist(),
            "derivatives": self.derivative_source,
            "cost_derivatives": self.cost_derivative_source,
            "fused_rollout": self.rollout is not None,
            "kernels": getattr(self, "kernel_backend", "numpy"),
            "noise": None if self.noise is None else self.noise.describe(),
        }

    @property
    def bounded(self) -> bool:
        """True if any control bound is finite."""
        return bool(np.isfinite(self.u_min).any() or np.isfinite(self.u_max).any())

    def __repr__(self) -> str:
        return (f"Problem(n_x={self.n_x}, n_u={self.n_u}, horizon={self.horizon}, "
                f"bounded={self.bounded}, derivatives={self.derivative_source!r}, "
                f"noise={self.noise is not None})")
