"""Solver result: a frozen dataclass, a status enum with fixed messages, the trace."""
from __future__ import annotations

import dataclasses
import enum
from typing import Any, Mapping, NamedTuple

import numpy as np

__all__ = ["Status", "ConvergenceWarning", "IterationRecord", "Result"]


class ConvergenceWarning(UserWarning):
    """Warning emitted when :func:`ilqg_ld.solve` ends without converging."""


class Status(enum.Enum):
    """Why a solve stopped. ``value`` is a short name (tolGrad, tolFun as in Tassa's ``iLQG.m``)."""

    TOL_GRAD = "tolGrad"
    TOL_FUN = "tolFun"
    MAX_ITER = "max_iter"
    LAMBDA_MAX = "lambda_max"
    DIVERGED = "diverged"
    NON_FINITE = "non_finite"
    CALLBACK = "callback"
    TIME_LIMIT = "time_limit"

    @property
    def converged(self) -> bool:
        """True for the two convergence criteria (tolGrad, tolFun)."""
        return self in (Status.TOL_GRAD, Status.TOL_FUN)

    @property
    def describe(self) -> str:
        """A fixed human-readable explanation, with the fix where one is known."""
        return _MESSAGES[self]


_MESSAGES = {
    Status.TOL_GRAD: "Converged: the scaled feed-forward step is below tol_grad with negligible "
                     "regularisation.",
    Status.TOL_FUN: "Converged: the last accepted step reduced the cost by less than tol_fun.",
    Status.MAX_ITER: "Stopped at the iteration limit before converging. Try increasing max_iter "
                     "or a better initial guess U0.",
    Status.LAMBDA_MAX: "Stopped: the regularisation exceeded lambda_max (no further descent "
                       "found). The trajectory may be at a local optimum of a badly scaled "
                       "problem, or the derivatives are inconsistent with the dynamics/cost.",
    Status.DIVERGED: "Diverged: the initial rollout exceeds divergence_limit, even after "
                     "scaling U0 by every line-search step size. Try a smaller U0.",
    Status.NON_FINITE: "Stopped: the dynamics, the costs or their derivatives returned "
                       "non-finite values (the notes say which and at which step); the last "
                       "finite iterate is returned.",
    Status.CALLBACK: "Stopped by the user callback (it raised StopIteration).",
    Status.TIME_LIMIT: "Stopped: the time_limit budget was used up; the best iterate so far is "
                       "returned.",
}


class IterationRecord(NamedTuple):
    """One row of :attr:`Result.trace` (an immutable named tuple).

    Attributes
    ----------
    iteration : int
        Iteration number, starting at 1.
    lam, dlam : float
        Regularisation λ and multiplier dλ used by this iteration's accepted backward pass.
    alpha : float
        Accepted step size, NaN if the step was rejected (or no line search ran).
    g_norm : float
        Scaled feed-forward norm of the gradient test.
    expected_reduction, actual_reduction, z : float
        Model-predicted and actual cost reduction of the chosen step and their ratio
        (NaN when no line search ran).
    cost : float
        Deterministic cost of the nominal trajectory after this iteration.
    accepted : bool
        Whether the step was accepted.
    n_active_bounds : int
        Number of clamped controls in the backward-pass box-QPs.
    backward_retries : int
        Number of failed backward passes (λ increases) in this iteration.
    time_derivatives, time_backward, time_forward : float
        Wall time [s] in the derivatives, the backward pass(es) and the line search.
    """

    iteration: int
    lam: float
    dlam: float
    alpha: float
    g_norm: float
    expected_reduction: float
    actual_reduction: float
    z: float
    cost: float
    accepted: bool
    n_active_bounds: int
    backward_retries: int
    time_derivatives: float
    time_backward: float
    time_forward: float


@dataclasses.dataclass(frozen=True, eq=False)
class Result:
    """Outcome of :func:`ilqg_ld.solve` (immutable; arrays are read-only).

    Attributes
    ----------
    X : ndarray, shape (T+1, n_x)
        Final nominal state trajectory (units of the problem's state).
    U : ndarray, shape (T, n_u)
        Final nominal controls, inside the bounds.
    K : ndarray, shape (T, n_u, n_x)
        Feedback gains of the last backward pass at the returned trajectory; rows of
        controls clamped by the box-QP are exactly zero.
    k : ndarray, shape (T, n_u)
        Feed-forward terms of that pass (≈ 0 at convergence).
    Vx : ndarray, shape (T+1, n_x)
        Value-function gradients.
    Vxx : ndarray, shape (T+1, n_x, n_x)
        Value-function Hessians (symmetric).
    cost : float
        Deterministic total cost J(X, U).
    cost_per_step : ndarray, shape (T+1,)
        Running costs ℓ_t (t < T, including the Δt factor) and the final cost at index T.
    expected_cost : float
        Expected total cost of the returned closed-loop policy ``policy`` under the noise
        model and the local (linearised) model, ``cost + ½ Σ_t Σ_i c_iᵀ V_xx,t+1 c_i``: the
        v⁰₀ recursion of Todorov & Li (2005) with the feed-forward k (≈ 0 at convergence) not
        applied. Equal to ``cost`` without noise.
    iterations : int
        Number of iterations performed (accepted and rejected).
    converged : bool
        ``status.converged`` (tolGrad or tolFun).
    status : Status
        Why the solve stopped.
    message : str
        Human-readable explanation of ``status`` with figures.
    stationarity : float
        ‖P(∇_U J)‖_∞: infinity norm of the projected open-loop gradient (adjoint sweep) at
        the returned trajectory; with noise, of the expected-cost surrogate.
    stationarity_relative : float
        ``stationarity / max(1, cost)``.
    n_active_bounds : int
        Number of control entries at a bound with the gradient pushing outwards.
    lambda_final : float
        Regularisation λ at exit.
    trace : tuple of IterationRecord
        One record per iteration.
    metadata : mapping
        Problem and solver settings: ``dt``, ``integrator``, ``u_min``, ``u_max``, ``noise``,
        ``line_search``, ``reg_type``, ``derivatives`` (source), ``solve_time`` [s],
        ``qp_solves`` and ``qp_iterations`` (time steps of the iterations' successful
        backward passes whose gains needed box-QP iterations, and the projected-Newton
        iterations of those box-QPs; 0 for an unbounded problem).
    u_min, u_max : ndarray, shape (n_u,)
        Control bounds used (±inf when unbounded).
    """

    X: np.ndarray
    U: np.ndarray
    K: np.ndarray
    k: np.ndarray
    Vx: np.ndarray
    Vxx: np.ndarray
    cost: float
    cost_per_step: np.ndarray
    expected_cost: float
    iterations: int
    converged: bool
    status: Status
    message: str
    stationarity: float
    stationarity_relative: float
    n_active_bounds: int
    lambda_final: float
    trace: tuple
    metadata: Mapping[str, Any]
    u_min: np.ndarray
    u_max: np.ndarray

    def __post_init__(self):
        for f in ("X", "U", "K", "k", "Vx", "Vxx", "cost_per_step", "u_min", "u_max"):
            arr = np.array(getattr(self, f), dtype=np.float64, copy=True)
            arr.setflags(write=False)
            object.__setattr__(self, f, arr)

    @property
    def horizon(self) -> int:
        """Number of control steps T."""
        return self.U.shape[0]

    def policy(self, x, t) -> np.ndarray:
        """Closed-loop control ``clip(U[t] + K[t] (x − X[t]), u_min, u_max)``.

        Parameters
        ----------
        x : array_like, shape (n_x,) or (n_batch, n_x)
            Current state(s).
        t : int
            Time index in [0, T).

        Returns
        -------
        ndarray, shape (n_u,) or (n_batch, n_u)
        """
        t = int(t)
        if not 0 <= t < self.horizon:
            raise ValueError(f"t must be in [0, {self.horizon}), got {t}")
        x = np.asarray(x, dtype=np.float64)
        if x.shape[-1] != self.X.shape[1]:
            raise ValueError(f"trailing dimension of x must be {self.X.shape[1]}, got shape {x.shape}")
        u = self.U[t] + (x - self.X[t]) @ self.K[t].T
        return np.clip(u, self.u_min, self.u_max)

    def trace_array(self, field: str) -> np.ndarray:
        """One trace field over all iterations, shape (n_iter,), e.g. ``trace_array("cost")``."""
        names = set(IterationRecord._fields)
        if field not in names:
            raise ValueError(f"field must be one of {sorted(names)}, got {field!r}")
        return np.array([getattr(r, field) for r in self.trace])

    def shifted(self, steps: int = 1) -> "Result":
        """Copy with trajectories shifted ``steps`` ahead in time, for warm starts (MPC).

        ``U``, ``K``, ``k`` and ``X``, ``Vx``, ``Vxx`` drop their first ``steps`` rows and repeat
        the last row; ``cost_per_step`` and the scalar fields still describe the original solve, and
        ``metadata`` gains
        ``"shifted": steps``.

        Parameters
        ----------
        steps : int, default=1
            Number of control steps to shift by, in [0, T].
        """
        steps = int(steps)
        if not 0 <= steps <= self.horizon:
            raise ValueError(f"steps must be in [0, {self.horizon}], got {steps}")

        def shift(a):
            if steps == 0:
                return a
            return np.concatenate([a[steps:], np.repeat(a[-1:], steps, axis=0)])

        meta = dict(self.metadata)
        meta["shifted"] = meta.get("shifted", 0) + steps
        return dataclasses.replace(
            self, X=shift(self.X), U=shift(self.U), K=shift(self.K), k=shift(self.k),
            Vx=shift(self.Vx), Vxx=shift(self.Vxx), metadata=meta)

    def __repr__(self) -> str:
        return (f"Result(status={self.status.name}, cost={self.cost:.6g}, "
                f"iterations={self.iterations}, stationarity={self.stationarity:.2e}, "
                f"T={self.horizon}, n_x={self.X.shape[1]}, n_u={self.U.shape[1]})")
