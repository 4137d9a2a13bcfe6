"""A plant as an iLQG problem: the one builder of plans on a plant's own model."""
from __future__ import annotations

import numpy as np

from ilqg_ld import Problem
from ilqg_ld.validation import check_int, check_real


def plant_problem(plant, cost, horizon, dt, field=None, *, name=None) -> Problem:
    """An :class:`ilqg_ld.Problem` that plans on the plant's own (non-learned) model.

    Plants with a symbolic form (``plant.casadi_dynamics``: the analytic arms)
    give a casadi problem with exact derivatives; numerical simulators
    (``MujocoArm``, whose ``casadi_dynamics`` raises ``NotImplementedError``)
    give one whose dynamics are ``plant.step`` and whose derivatives are
    ``plant.linearize`` (for a user's MJCF arm without a field,
    :func:`ilqg_ld.mujoco_problem` of its ``mujoco_dynamics(dt)``: the same step).

    Parameters
    ----------
    plant : arm_models.Plant
        The plant.
    cost : object
        The task cost: ``running(X, U, t)`` (including the dt factor), ``final(X)``,
        ``quadratize(X, U)`` (the :class:`ilqg_ld.Problem` hook) and, for the
        casadi path, ``casadi_functions() -> (running, final)``, e.g.
        :class:`arm_models.ReachCost`.
    horizon : int
        Number of control steps T (>= 1).
    dt : float
        Control interval [s] (> 0).
    field : Field, optional
        Hand force field included in the plan: the oracle planner. None plans
        without a field (the field-ignoring or null-field planner). Knot k is at
        trial time k dt.
    name : str, optional
        Label of the problem; default ``"oracle"`` with a field, else ``"analytic"``.

    Returns
    -------
    ilqg_ld.Problem
    """
    horizon = check_int(horizon, "horizon", low=1)
    dt = check_real(dt, "dt", low=0.0, low_open=True)
    if name is None:
        name = "oracle" if field is not None else "analytic"
    try:
        f = plant.casadi_dynamics(dt, field=field)
    except NotImplementedError:
        return _simulator_problem(plant, cost, horizon, dt, field, name)
    running, final = cost.casadi_functions()
    return Problem.from_casadi(f, running, final, horizon, u_min=plant.u_min, u_max=plant.u_max,
                               dt=dt, integrator=getattr(plant, "integrator", None), name=name)


def _simulator_problem(plant, cost, horizon, dt, field, name) -> Problem:
    """Dynamics ``plant.step`` and derivatives ``plant.linearize`` (finite differences);
    without a field, a plant with ``mujoco_dynamics(dt)`` (a user's MJCF arm) plans
    through :func:`ilqg_ld.mujoco_problem` (batched line search, same step)."""
    if field is None and hasattr(plant, "mujoco_dynamics"):
        from ilqg_ld import mujoco_problem

        return mujoco_problem(plant.mujoco_dynamics(dt), cost, horizon, name=name)

    def dynamics(X, U, t):
        return plant.step(X, U, dt, field, np.asarray(t) * dt)

    def linearize(X, U):
        T = U.shape[0]
        return plant.linearize(X[:T], U, dt, field, np.arange(T) * dt)

    return Problem(dynamics, cost.running, cost.final, plant.n_x, plant.n_u, horizon,
                   u_min=plant.u_min, u_max=plant.u_max, linearize=linearize,
                   quadratize=cost.quadratize, dt=dt, integrator=getattr(plant, "integrator", None),
                   name=name)
