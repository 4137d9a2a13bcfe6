"""Solver options: one frozen, validated dataclass.

The algorithm's defaults are those of Tassa's public ``iLQG.m``/``boxQP.m`` (the version of
Tassa, Mansard & Todorov 2014); the noise, divergence, budget and reporting options are
project choices.
"""
from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple, Optional

import numpy as np

from .validation import check_choice, check_int, check_real

__all__ = ["SolverOptions"]


def _default_alphas() -> tuple:
    # Tassa, Erez & Todorov 2012: 11 log-spaced step sizes from 1 down to 1e-3.
    return tuple(float(a) for a in 10.0 ** np.linspace(0.0, -3.0, 11))


class _Range(NamedTuple):
    """A numeric field's accepted range; ``low`` may name another field (a cross-field bound,
    always open)."""

    kind: type
    low: object = None
    high: Optional[float] = None
    low_open: bool = False
    high_open: bool = False
    none_ok: bool = False

    def describe(self) -> str:
        """The numpydoc phrase stating the range, e.g. ``"Must be in (0, 1)"``."""
        fmt = (lambda v: v if isinstance(v, str) else f"{v:g}")
        if self.high is None:
            return f"Must be {'>' if self.low_open else '>='} {fmt(self.low)}"
        return (f"Must be in {'(' if self.low_open else '['}{fmt(self.low)}, {fmt(self.high)}"
                f"{')' if self.high_open else ']'}")


# The numeric fields' ranges, checked in this order by SolverOptions.__post_init__; the class
# docstring states each one as ``_Range.describe()`` (tests/test_solver_inputs.py checks it).
_CONSTRAINTS = {
    "max_iter": _Range(int, 1),
    "tol_grad": _Range(float, 0.0),
    "tol_fun": _Range(float, 0.0),
    "lambda_init": _Range(float, 0.0),
    "dlambda_init": _Range(float, 1.0),
    "lambda_factor": _Range(float, 1.0, low_open=True),
    "lambda_min": _Range(float, 0.0, low_open=True),
    "lambda_max": _Range(float, "lambda_min", low_open=True),
    "lambda_tol_grad": _Range(float, 0.0, low_open=True),
    "lambda_raise_alpha": _Range(float, 0.0, 1.0),
    "z_min": _Range(float, 0.0, 1.0, high_open=True),
    "divergence_limit": _Range(float, 0.0, low_open=True),
    "time_limit": _Range(float, 0.0, low_open=True, none_ok=True),
    "verbosity": _Range(int, 0, 2),
    "bound_tol": _Range(float, 0.0),
    "qp_max_iter": _Range(int, 1),
    "qp_min_grad": _Range(float, 0.0),
    "qp_min_rel_improve": _Range(float, 0.0),
    "qp_step_dec": _Range(float, 0.0, 1.0, low_open=True, high_open=True),
    "qp_min_step": _Range(float, 0.0, low_open=True),
    "qp_armijo": _Range(float, 0.0, 1.0, low_open=True, high_open=True),
}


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
        Initial regularisation λ. Must be >= 0, and 0 or in [lambda_min, lambda_max].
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
    lambda_raise_alpha : float, default=0.0
        An accepted step whose line-search α is below this raises λ (as a rejected step
        does, capped at ``lambda_max``) instead of lowering it, and does not end the solve
        by ``tol_fun``: the local model was trusted too far, so the next step is more
        regularised (a step-length reading of the Levenberg–Marquardt update; a project
        choice). The default 0 is the schedule of Tassa's ``iLQG.m`` (every accepted step
        lowers λ). Must be in [0, 1].
    reg_type : {"control", "state"}, default="control"
        Regularise Q_uu directly (``"control"``, Tassa regType 1) or V_xx' (``"state"``, regType 2).
    alphas : tuple of float, default=10**linspace(0, -3, 11)
        Line-search step sizes, tried in the given order by the serial search. Must be a
        non-empty, strictly decreasing sequence of values in (0, 1].
    line_search : {"parallel", "serial"}, default="parallel"
        ``"parallel"``: one batched rollout over all α, take the best; ``"serial"``: try α in
        order and accept the first that passes the reduction test.
    z_min : float, default=0.0
        Minimum ratio z of actual to expected reduction for acceptance (a step is accepted
        when z > z_min; Tassa, Erez & Todorov 2012). Must be in [0, 1).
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
    feedback_gains : {"smallest_lambda", "last_lambda"}, default="smallest_lambda"
        The regularisation of the backward pass whose K, k, Vx, Vxx the result
        returns (with ``final_backward_pass``). ``"smallest_lambda"``: one more pass
        at the returned trajectory with λ = 0, raised by the schedule from
        ``lambda_min`` until the pass succeeds, so that the feedback gains K of the
        returned policy are those of the local model, not shrunk by the λ the
        iterations ended with (after a stall at ``lambda_max``, or a warm start that
        stops after a few iterations at a large λ, K would otherwise be near zero).
        ``"last_lambda"``: the pass at the λ the iterations ended with.
    bound_tol : float, default=1e-9
        A control within this distance of a bound counts as "at the bound" for the
        stationarity measure and ``n_active_bounds``. Must be >= 0.
    qp_max_iter : int, default=100
        Box-QP iteration limit. Must be >= 1.
    qp_min_grad : float, default=1e-8
        Box-QP stop on small free gradient. Must be >= 0.
    qp_min_rel_improve : float, default=1e-8
        Box-QP stop on small relative improvement. Must be >= 0.
    qp_step_dec : float, default=0.6
        Box-QP Armijo step decrease factor. Must be in (0, 1).
    qp_min_step : float, default=1e-22
        Box-QP minimum Armijo step. Must be > 0.
    qp_armijo : float, default=0.1
        Box-QP Armijo sufficient-decrease constant. Must be in (0, 1).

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
    lambda_raise_alpha: float = 0.0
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
    feedback_gains: str = "smallest_lambda"
    bound_tol: float = 1e-9
    qp_max_iter: int = 100
    qp_min_grad: float = 1e-8
    qp_min_rel_improve: float = 1e-8
    qp_step_dec: float = 0.6
    qp_min_step: float = 1e-22
    qp_armijo: float = 0.1

    def __post_init__(self):
        for name, rule in _CONSTRAINTS.items():
            value = getattr(self, name)
            if value is None and rule.none_ok:
                continue
            low = getattr(self, rule.low) if isinstance(rule.low, str) else rule.low
            if rule.kind is int:
                check_int(value, name, low=low, high=rule.high)
            elif isinstance(rule.low, str) and check_real(value, name) <= low:
                raise ValueError(f"{name} must be > {rule.low} ({low}), got {float(value)}")
            else:
                check_real(value, name, low=low, high=rule.high, low_open=rule.low_open,
                           high_open=rule.high_open)
        if self.lambda_init != 0.0 and not self.lambda_min <= self.lambda_init <= self.lambda_max:
            raise ValueError(f"lambda_init must be 0 or in [lambda_min, lambda_max] = "
                             f"[{self.lambda_min}, {self.lambda_max}], got {float(self.lambda_init)}")
        check_choice(self.reg_type, "reg_type", {"control", "state"})
        check_choice(self.line_search, "line_search", {"parallel", "serial"})
        check_choice(self.feedback_gains, "feedback_gains", {"smallest_lambda", "last_lambda"})
        if isinstance(self.alphas, (str, bytes)):
            raise TypeError(f"alphas must be a sequence of floats, got {type(self.alphas).__name__}")
        try:
            alphas = tuple(float(a) for a in self.alphas)
        except TypeError as exc:
            raise TypeError(f"alphas must be a sequence of floats, got {type(self.alphas).__name__}") from exc
        if len(alphas) == 0 or not all(np.isfinite(a) and 0.0 < a <= 1.0 for a in alphas):
            raise ValueError(f"alphas must be a non-empty sequence of values in (0, 1], got {alphas}")
        if any(b >= a for a, b in zip(alphas, alphas[1:])):
            raise ValueError(f"alphas must be strictly decreasing (no duplicates), got {alphas}")
        object.__setattr__(self, "alphas", alphas)
        for name in ("expected_cost_line_search", "warn", "final_backward_pass"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {type(getattr(self, name)).__name__}")
        if self.callback is not None and not callable(self.callback):
            raise TypeError(f"callback must be callable or None, got {type(self.callback).__name__}")

    def replace(self, **changes) -> "SolverOptions":
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
