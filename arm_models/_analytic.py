"""Shared machinery of the analytic (NumPy + casadi) arm plants.

Subclasses (``KawatoArm``, ``TodorovLiArm``) provide the continuous-time right-hand
side in NumPy (``_xdot``) and casadi (``_xdot_casadi``); this base class adds params
and preset resolution, the fixed-step integrators, the casadi form of the field
torque and the casadi discrete step, so that ``step`` and ``casadi_dynamics`` are the
same map. What every plant shares with ``MujocoArm`` (input checks, control bounds,
kinematics, field torque, motor noise) is :class:`arm_models._plant.PlantBase`.

Integrators (constructor option ``integrator``, with ``substeps`` equal sub-steps of
``dt / substeps`` per ``step``, controls held constant):

- ``"euler"`` (default): explicit Euler, x+ = x + h f(x, u, t). This is the
  discretisation of the iLQG-LD papers (Mitrovic, Klanke & Vijayakumar 2008) and of the
  planner, whose linearisation is then A_k = I + h f_x, B_k = h f_u; every study in
  ``scenarios/`` uses it, with ``substeps=1`` at dt = 0.01 s.
- ``"semi_implicit"``: symplectic Euler, qdot+ = qdot + h qddot(x), q+ = q + h qdot+,
  activations explicit.
- ``"rk4"``: classical Runge-Kutta 4, field time advanced per stage.
"""
from __future__ import annotations

import numpy as np

from ilqg_ld.validation import (
    as_float_array,
    check_choice,
    check_int,
    check_real,
    check_trailing_dim,
)

from ._fields import as_field
from ._plant import CONTROL_BOUNDS, PlantBase, broadcast_leading, check_activation_range

INTEGRATORS = ("euler", "semi_implicit", "rk4")


class AnalyticArm(PlantBase):
    """Base of the analytic 2-link, 6-muscle plants (see module docstring).

    Parameters are those of the subclasses; ``params`` is an instance of
    ``_params_type``, a preset name, or None for the default preset.
    """

    name = "analytic"
    n_q = 2
    n_u = 6
    n_act = 0
    _unstable_hint = "the explicit step is unstable (reduce dt or increase substeps)"

    #: the parameter dataclass (with named presets) that ``params`` must be
    _params_type = None

    def __init__(self, params=None, *, integrator: str = "euler", substeps: int = 1,
                 control_bounds: str = "clip"):
        cls = self._params_type
        if params is None:
            params = cls()
        elif isinstance(params, str):
            params = cls.from_preset(params)
        elif not isinstance(params, cls):
            raise TypeError(f"params must be {cls.__name__} or a preset name, "
                            f"got {type(params).__name__}")
        self.params = params
        self.integrator = check_choice(integrator, "integrator", INTEGRATORS)
        self.substeps = check_int(substeps, "substeps", low=1)
        self.control_bounds = check_choice(control_bounds, "control_bounds", CONTROL_BOUNDS)
        self.rigid_body = params.rigid_body()
        self.n_x = 2 * self.n_q + self.n_act
        self._init_control_bounds()

    # ------------------------------------------------------------ validation
    def _check_state(self, X, name="X") -> np.ndarray:
        X = as_float_array(X, name)
        check_trailing_dim(X, self.n_x, name)
        if self.n_act:
            check_activation_range(X[..., 2 * self.n_q:], f"{name}[..., {2 * self.n_q}:] "
                                                          "(activations)")
        return X

    def _check_xut(self, X, U, t):
        X = self._check_state(X)
        U = self._check_controls(U)
        t = as_float_array(t, "t")
        broadcast_leading([("X", X), ("U", U), ("t", t)], (1, 1, 0))
        return X, U, t

    # ------------------------------------------------------------- protocol
    def dynamics(self, X, U, field=None, t=0.0) -> np.ndarray:
        """Continuous-time state derivative.

        Parameters
        ----------
        X : array_like, shape (..., n_x)
            States (q [rad], qdot [rad/s][, a [0, 1]]).
        U : array_like, shape (..., n_u)
            Muscle commands in [0, 1] (clipped or rejected, see ``control_bounds``).
        field : Field, optional
            Hand force field; None means no field.
        t : float or array_like, default=0.0
            Time within the trial [s], passed to the field.

        Returns
        -------
        ndarray, shape (..., n_x)
            xdot (qdot [rad/s], qddot [rad/s^2][, adot [1/s]]).

        Raises
        ------
        ValueError
            On non-finite input, wrong trailing dimensions, non-broadcasting leading
            dimensions, or out-of-bound controls with ``control_bounds='raise'``.
        TypeError
            If ``field`` is not a Field.
        """
        X, U, t = self._check_xut(X, U, t)
        return self._check_finite_result(self._xdot(X, U, as_field(field), t), "dynamics")

    def step(self, X, U, dt, field=None, t=0.0, *, _check: bool = True) -> np.ndarray:
        """One discrete step of length ``dt`` with the plant's integrator.

        Parameters
        ----------
        X : array_like, shape (..., n_x)
            States at time ``t``.
        U : array_like, shape (..., n_u)
            Commands, held constant over the step.
        dt : float
            Step length [s], > 0; split into ``substeps`` equal sub-steps.
        field : Field, optional
            Hand force field; None means no field.
        t : float or array_like, default=0.0
            Time within the trial at the start of the step [s].

        Returns
        -------
        ndarray, shape (..., n_x)
            States at ``t + dt``.

        Raises
        ------
        ValueError, TypeError
            As for :meth:`dynamics`; also for ``dt <= 0``.
        FloatingPointError
            If the step produces a non-finite state (never returned silently).
        """
        if _check:
            X, U, t = self._check_xut(X, U, t)
            dt = check_real(dt, "dt", low=0.0, low_open=True)
        field = as_field(field)
        h = dt / self.substeps
        # overflow is reported below as one clear error instead of numpy warnings
        with np.errstate(over="ignore", invalid="ignore"):
            for i in range(self.substeps):
                X = self._substep(X, U, h, field, t + i * h)
        return self._check_finite_result(X, "step")

    def _substep(self, X, U, h, field, t):
        f = self._xdot
        if self.integrator == "euler":
            return X + h * f(X, U, field, t)
        if self.integrator == "semi_implicit":
            d = f(X, U, field, t)
            qd_new = X[..., 2:4] + h * d[..., 2:4]
            parts = [X[..., 0:2] + h * qd_new, qd_new]
            if self.n_act:
                parts.append(X[..., 4:] + h * d[..., 4:])
            return np.concatenate(parts, axis=-1)
        k1 = f(X, U, field, t)
        k2 = f(X + 0.5 * h * k1, U, field, t + 0.5 * h)
        k3 = f(X + 0.5 * h * k2, U, field, t + 0.5 * h)
        k4 = f(X + h * k3, U, field, t + h)
        return X + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def rollout(self, x0, U, dt, field=None, t0=0.0) -> np.ndarray:
        """Open-loop rollout with :meth:`step`.

        Parameters
        ----------
        x0 : array_like, shape (..., n_x)
            Initial state(s).
        U : array_like, shape (..., T, n_u)
            Command sequence (leading axes broadcast with ``x0``'s).
        dt : float
            Step length [s].
        field : Field, optional
            Hand force field; None means no field.
        t0 : float, default=0.0
            Time of ``x0`` within the trial [s].

        Returns
        -------
        ndarray, shape (..., T+1, n_x)
            States, ``X[..., 0, :] = x0``.
        """
        x, U, dt, t0 = self._check_rollout_args(x0, U, dt, t0)
        out = [x]
        for k in range(U.shape[-2]):
            x = self.step(x, U[..., k, :], dt, field, t0 + k * dt, _check=False)
            out.append(x)
        lead = np.broadcast_shapes(out[0].shape[:-1], U.shape[:-2])
        return np.stack([np.broadcast_to(o, lead + (self.n_x,)) for o in out], axis=-2)

    # ------------------------------------------------------------- field
    def _field_torque_casadi(self, q, qdot, field, t):
        import casadi as ca

        if field.is_null:
            return ca.DM.zeros(2, 1)
        rb = self.rigid_body
        J = rb.hand_jacobian_casadi(q)
        F = field.casadi(rb.hand_position_casadi(q), ca.mtimes(J, qdot), t)
        return ca.mtimes(J.T, F)

    # --------------------------------------------------------------- casadi
    def casadi_continuous(self, field=None, t=0.0):
        """casadi.Function ``(x, u) -> xdot``, the continuous dynamics.

        Parameters
        ----------
        field : Field, optional
            Included with its casadi form (``field.casadi``).
        t : float, default=0.0
            Trial time [s] at which a time-varying field is frozen.

        Returns
        -------
        casadi.Function
            Inputs ``x`` (n_x, 1), ``u`` (n_u, 1); output ``xdot`` (n_x, 1).
            Controls are not clipped (smooth model); inside the bounds it equals
            :meth:`dynamics`.
        """
        import casadi as ca

        field = as_field(field)
        t = check_real(t, "t")
        x = ca.SX.sym("x", self.n_x)
        u = ca.SX.sym("u", self.n_u)
        return ca.Function(f"{self._casadi_name}_xdot", [x, u],
                           [self._xdot_casadi(x, u, field, t)], ["x", "u"], ["xdot"])

    def casadi_dynamics(self, dt, field=None, t=0.0):
        """casadi.Function ``(x, u) -> x_next``: the same discrete step as :meth:`step`.

        Parameters
        ----------
        dt : float
            Step length [s], > 0.
        field : Field, optional
            Included with its casadi form, e.g. for an oracle planner that knows the field.
        t : float, default=0.0
            Trial time [s] at the start of the step (only time-varying fields use it).

        Returns
        -------
        casadi.Function
            Inputs ``x`` (n_x, 1), ``u`` (n_u, 1); output ``x_next`` (n_x, 1). Usable
            with ``ilqg_ld.Problem.from_casadi``. Controls are not clipped, so its
            derivatives are those of the smooth model; inside the bounds its values
            equal :meth:`step`'s.

        Raises
        ------
        ValueError
            If ``dt <= 0`` or a CustomField lacks a casadi form.

        Examples
        --------
        >>> import arm_models, numpy as np
        >>> arm = arm_models.KawatoArm()
        >>> f = arm.casadi_dynamics(0.01)
        >>> x1 = np.asarray(f(arm.default_state(), np.full(6, 0.2))).ravel()
        >>> bool(np.allclose(x1, arm.step(arm.default_state(), np.full(6, 0.2), 0.01)))
        True
        """
        import casadi as ca

        field = as_field(field)
        dt = check_real(dt, "dt", low=0.0, low_open=True)
        t = check_real(t, "t")
        x0 = ca.SX.sym("x", self.n_x)
        u = ca.SX.sym("u", self.n_u)
        h = dt / self.substeps
        f = self._xdot_casadi
        x = x0
        for i in range(self.substeps):
            ti = t + i * h
            if self.integrator == "euler":
                x = x + h * f(x, u, field, ti)
            elif self.integrator == "semi_implicit":
                d = f(x, u, field, ti)
                qd_new = x[2:4] + h * d[2:4]
                parts = [x[0:2] + h * qd_new, qd_new]
                if self.n_act:
                    parts.append(x[4:] + h * d[4:])
                x = ca.vertcat(*parts)
            else:
                k1 = f(x, u, field, ti)
                k2 = f(x + 0.5 * h * k1, u, field, ti + 0.5 * h)
                k3 = f(x + 0.5 * h * k2, u, field, ti + 0.5 * h)
                k4 = f(x + h * k3, u, field, ti + h)
                x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return ca.Function(f"{self._casadi_name}_step", [x0, u], [x], ["x", "u"], ["x_next"])

    @property
    def _casadi_name(self) -> str:
        return self.name.replace("-", "_")

    # ------------------------------------------------- discretisation facts
    def position_weight(self, dt) -> float:
        """Weight c of the acceleration in one step's position increment.

        Over one :meth:`step` of ``dt`` with a constant acceleration qddot the
        integrator gives q+ = q + dt qdot + c dt^2 qddot: c = (n - 1) / (2n) for
        ``"euler"`` with n substeps (0 for one), (n + 1) / (2n) for
        ``"semi_implicit"`` and 1/2 for ``"rk4"``. A learned model that predicts
        the step's mean acceleration (qdot+ - qdot) / dt uses c to reproduce the
        step's positions (``ilqg_ld.LearnedDynamics``).

        Parameters
        ----------
        dt : float
            Step length [s], > 0 (the weight depends only on the scheme).

        Returns
        -------
        float
            c, dimensionless.
        """
        check_real(dt, "dt", low=0.0, low_open=True)
        n = self.substeps
        if self.integrator == "euler":
            return (n - 1) / (2 * n)
        if self.integrator == "semi_implicit":
            return (n + 1) / (2 * n)
        return 0.5

    # ---------------------------------------------------------------- misc
    def config(self) -> dict:
        """JSON-serialisable plant description (name, parameters, integrator) for results."""
        from dataclasses import asdict

        return {"plant": self.name, "params": asdict(self.params), "integrator": self.integrator,
                "substeps": self.substeps, "control_bounds": self.control_bounds}

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(preset={self.params.preset!r}, "
                f"integrator={self.integrator!r}, substeps={self.substeps})")

    # hooks --------------------------------------------------------------
    def _xdot(self, X, U, field, t):  # pragma: no cover
        raise NotImplementedError

    def _xdot_casadi(self, x, u, field, t):  # pragma: no cover
        raise NotImplementedError
