"""Fixed-step integrators that turn a continuous-time ODE into the discrete step of a Problem.

``Problem`` takes a discrete map ``x_{t+1} = Φ(x_t, u_t, t)``; :meth:`Problem.from_ode`
builds Φ from ``ẋ = f(x, u, t)`` with the control held constant over each step (zero-order
hold) by one of the classical explicit schemes below (e.g. Hairer, Nørsett & Wanner,
*Solving Ordinary Differential Equations I*, 1993, §II.1: explicit Euler, order 1; the
classical Runge–Kutta method, order 4).
"""
from __future__ import annotations

import numpy as np

__all__ = ["ODE_INTEGRATORS", "ode_step"]

#: The integrators :meth:`Problem.from_ode` implements.
ODE_INTEGRATORS = ("euler", "rk4")


class _OdeStep:
    """The discrete step ``Φ(X, U, t)`` of ``ode`` over ``dt`` in ``substeps`` equal sub-steps."""

    def __init__(self, ode, integrator, dt, substeps):
        self.ode, self.integrator, self.dt, self.substeps = ode, integrator, dt, substeps

    def _f(self, X, U, t):
        out = np.asarray(self.ode(X, U, t), dtype=np.float64)
        if out.shape != X.shape:
            raise ValueError(f"ode returned shape {out.shape}, expected {X.shape} (same as its "
                             "X argument)")
        return out

    def __call__(self, X, U, t):
        X = np.asarray(X, dtype=np.float64)
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            k1 = self._f(X, U, t)
            if self.integrator == "euler":
                X = X + h * k1
                continue
            k2 = self._f(X + 0.5 * h * k1, U, t)
            k3 = self._f(X + 0.5 * h * k2, U, t)
            k4 = self._f(X + h * k3, U, t)
            X = X + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return X


def ode_step(ode, integrator, dt, substeps):
    """The discrete step of ``ẋ = ode(X, U, t)`` over ``dt`` with ``U`` held.

    Parameters
    ----------
    ode : callable
        ``ode(X, U, t) -> Xdot``, vectorised like a Problem's dynamics: ``X`` (..., n_x),
        ``U`` (..., n_u), ``t`` the step index (int array); returns (..., n_x) [state units/s].
    integrator : {"euler", "rk4"}
        Explicit Euler (order 1) or the classical fourth-order Runge–Kutta method.
    dt : float
        Step length [s], > 0.
    substeps : int
        Equal sub-steps of ``dt / substeps`` per step (>= 1); ``t`` is the same in each.

    Returns
    -------
    callable
        ``step(X, U, t) -> X_next`` of shape (..., n_x).
    """
    return _OdeStep(ode, integrator, float(dt), int(substeps))
