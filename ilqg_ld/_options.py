"""Solver options: one frozen, validated dataclass.

The algorithm's defaults are those of Tassa's public ``iLQG.m``/``boxQP.m`` (the version of
Tassa, Mansard & Todorov 2014); the noise, divergence, budget and reporting options are
project choices.
"""
from __future__ import annotations

import dataclasses
from typing import Callable, Optional

import numpy as np

from .validation import check_choice, check_int, check_real

__all__ = ["SolverOptions"]


def _default_alphas() -> tuple:
    # Tassa, Erez & Todorov 2012: 11 log-spaced step sizes from 1 down to 1e-3.
    return tuple(float(a) for a in 10.0 ** np.linspace(0.0, -3.0, 11))


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """Options of :func:`ilqg_ld.solve` (keyword-only, validated, immutable).

    Parameters
    ----------
    max_iter : int, default=500
        Maximum number of iterations (accepted and rejected). Must be >= 1.
    tol_grad : float, default=1e-4
        Stop (``Status.TOL_GRAD``) when the scaled feed-forward norm
        ``mean_t max_i |k_ti| / (|U_ti| + 1)`` falls below this while λ < ``lambda_tol_grad``
        (or while the backward pass predicts no decrease at all, e.g. every control clamped).
        Must be >= 0.
    tol_fun : float, default=1e-7
        Stop (``Status.TOL_FUN``) after an accepted step whose actual cost reduction is
        below this. Must be >= 0.
    lambda_init : float, default=1.0
        Initial regularisation λ. Must be >= 0.
    dlambda_init : float, default=1.0
        Initial regularisation multiplier dλ. Must be >= 1.
    lambda_factor : float, default=1.6
        Growth factor f of the regularisation schedule. Must be > 1.
    lambda_min : float, default=1e-6
        Below this λ is set to exactly 0 on a decrease. Must be > 0.
    lambda_max : float, default=1e10
        Stop (``Status.LAMBDA_MAX``) when an increase makes λ exceed this. Must be > lambda_min.
    lambda_tol_grad : float, default=1e-5
        The gradient test only applies while λ is below this. Must be > 0.
    reg_type : {"control", "state"}, default="control"
        Regularise Q_uu directly (``"control"``, Tassa regType 1) or V_xx' (``"state"``, regType 2).
    alphas : tuple of float, default=10**linspace(0, -3, 11)
        Line-search step sizes, each in (0, 1], tried in the given order by the serial search.
    line_search : {"parallel", "serial"}, default="parallel"
        ``"parallel"``: one batched rollout over all α, take the best; ``"serial"``: try α in
        order and accept the first that passes the reduction test.
    z_min : float, default=0.0
        Minimum ratio of actual to expected reduction for acceptance.
    expected_cost_line_search : bool, default=True
        With noise, compare candidates by the expected-cost surrogate (a project choice)
        (deterministic cost plus ½ Σ cᵀ V_xx' c); ``False`` compares deterministic costs.
    divergence_limit : float, default=1e8
        A rollout with any ``|x|`` above this counts as diverged. Must be > 0.
    time_limit : float or None, default=None
        Wall-clock budget [s]; the solve stops with ``Status.TIME_LIMIT`` once exceeded
        (checked once per iteration). Must be > 0.
    callback : callable or None, default=None
        ``callback(record)`` after every iteration with the :class:`IterationRecord`;
        raising ``StopIteration`` stops the solve with ``Status.CALLBACK``.
    verbosity : int, default=0
        0 silent, 1 one log line per solve, 2 one log line per iteration (``logging`` at
        INFO level on logger ``ilqg_ld``). Must be in [0, 2].
    warn : bool, default=True
        Emit a :class:`ConvergenceWarning` when a solve ends without converging
        (max_iter, lambda_max, diverged, non-finite).
    final_backward_pass : bool, default=True
        After an accepted final step, recompute derivatives and one backward pass at the
        returned trajectory so that K, k, Vx, Vxx and the stationarity refer to it.
    bound_tol : float, default=1e-9
        A control within this distance of a bound counts as "at the bound" for the
        stationarity measure and ``n_active_bounds``. Must be >= 0.
    qp_max_iter : int, default=100
        Box-QP iteration limit.
    qp_min_grad : float, default=1e-8
        Box-QP stop on small free gradient.
    qp_min_rel_improve : float, default=1e-8
        Box-QP stop on small relative improvement.
    qp_step_dec : float, default=0.6
        Box-QP Armijo step decrease factor, in (0, 1).
    qp_min_step : float, default=1e-22
        Box-QP minimum Armijo step.
    qp_armijo : float, default=0.1
        Box-QP Armijo sufficient-decrease constant, in (0, 1).

    Raises
    ------
    TypeError
        For unknown keywords (raised by the dataclass) or wrongly typed values.
    ValueError
        For out-of-range values; the message names the field.
    """

    max_iter: int = 500
    tol_grad: float = 1e-4
    tol_fun: float = 1e-7
    lambda_init: float = 1.0
    dlambda_init: float = 1.0
    lambda_factor: float = 1.6
    lambda_min: float = 1e-6
    lambda_max: float = 1e10
    lambda_tol_grad: float = 1e-5
    reg_type: str = "control"
    alphas: tuple = dataclasses.field(default_factory=_default_alphas)
    line_search: str = "parallel"
    z_min: float = 0.0
    expected_cost_line_search: bool = True
    divergence_limit: float = 1e8
    time_limit: Optional[float] = None
    callback: Optional[Callable] = None
    verbosity: int = 0
    warn: bool = True
    final_backward_pass: bool = True
    bound_tol: float = 1e-9
    qp_max_iter: int = 100
    qp_min_grad: float = 1e-8
    qp_min_rel_improve: float = 1e-8
    qp_step_dec: float = 0.6
    qp_min_step: float = 1e-22
    qp_armijo: float = 0.1

    def __post_init__(self):
        check_int(self.max_iter, "max_iter", low=1)
        check_real(self.tol_grad, "tol_grad", low=0.0)
        check_real(self.tol_fun, "tol_fun", low=0.0)
        check_real(self.lambda_init, "lambda_init", low=0.0)
        check_real(self.dlambda_init, "dlambda_init", low=1.0)
        check_real(self.lambda_factor, "lambda_factor", low=1.0, low_open=True)
        check_real(self.lambda_min, "lambda_min", low=0.0, low_open=True)
        check_real(self.lambda_max, "lambda_max", low=self.lambda_min, low_open=True)
        check_real(self.lambda_tol_grad, "lambda_tol_grad", low=0.0, low_open=True)
        check_choice(self.reg_type, "reg_type", {"control", "state"})
        check_choice(self.line_search, "line_search", {"parallel", "serial"})
        try:
            alphas = tuple(float(a) for a in self.alphas)
        except TypeError as exc:
            raise TypeError(f"alphas must be a sequence of floats, got {type(self.alphas).__name__}") from exc
        if len(alphas) == 0 or not all(np.isfinite(a) and 0.0 < a <= 1.0 for a in alphas):
            raise ValueError(f"alphas must be a non-empty sequence of values in (0, 1], got {alphas}")
        object.__setattr__(self, "alphas", alphas)
        check_real(self.z_min, "z_min")
        if not isinstance(self.expected_cost_line_search, bool):
            raise TypeError("expected_cost_line_search must be a bool, got "
                            f"{type(self.expected_cost_line_search).__name__}")
        check_real(self.divergence_limit, "divergence_limit", low=0.0, low_open=True)
        if self.time_limit is not None:
            check_real(self.time_limit, "time_limit", low=0.0, low_open=True)
        if self.callback is not None and not callable(self.callback):
            raise TypeError(f"callback must be callable or None, got {type(self.callback).__name__}")
        check_int(self.verbosity, "verbosity", low=0, high=2)
        for name in ("warn", "final_backward_pass"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {type(getattr(self, name)).__name__}")
        check_real(self.bound_tol, "bound_tol", low=0.0)
        check_int(self.qp_max_iter, "qp_max_iter", low=1)
        check_real(self.qp_min_grad, "qp_min_grad", low=0.0)
        check_real(self.qp_min_rel_improve, "qp_min_rel_improve", low=0.0)
        check_real(self.qp_step_dec, "qp_step_dec", low=0.0, high=1.0, low_open=True, high_open=True)
        check_real(self.qp_min_step, "qp_min_step", low=0.0, low_open=True)
        check_real(self.qp_armijo, "qp_armijo", low=0.0, high=1.0, low_open=True, high_open=True)

    def replace(self, **changes) -> "SolverOptions":
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
