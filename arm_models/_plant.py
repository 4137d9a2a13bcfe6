"""The plant protocol shared by every arm model.

A plant is a continuous-time system xdot = f(x, u) with a documented discrete
``step``. State layouts (SI units, radians):

- ``KawatoArm``: x = (q1, q2, qdot1, qdot2), n_x = 4, no activation state.
- ``TodorovLiArm`` and ``MujocoArm``: x = (q1, q2, qdot1, qdot2, a1..a6), n_x = 10.

q1 is the shoulder angle from the x axis, q2 the elbow angle relative to the
upper arm, positive = flexion (counter-clockwise). Muscle order is canonical:
SF, SE, EF, EE, BF, BE. Controls u are neural commands in [u_min, u_max]
(= [0, 1]^6 for all arms).

Fields are callables ``field(p, v, t) -> F`` with hand position p (..., 2) [m],
hand velocity v (..., 2) [m/s], time t [s] and hand force F (..., 2) [N]; the
plant applies tau_ext = J(q)^T F. Fields are arguments of ``dynamics``/``step``
(never plant state), so they can be switched between trials; ``t`` is the time
within the trial.

Discretisation: ``step`` integrates ``dynamics`` over ``dt`` with controls held
constant. The analytic plants use explicit Euler by default (the iLQG-LD papers'
and the planner's discretisation, used by every study at dt = 0.01 s) and offer
``integrator="semi_implicit"``/``"rk4"`` and ``substeps`` as constructor options;
``casadi_dynamics(dt, field)`` is the same discrete map as a ``casadi.Function``
``(x, u) -> x_next`` (usable with ``ilqg_ld.Problem.from_casadi``; an oracle
planner passes the field). MuJoCo steps with its own integrator.

Activation plants (``n_act > 0``) also expose the activation dynamics separately,
``activation_derivative(a, u)`` and ``activation_step(a, u, dt)`` (the a-block of
``step``), because the learned model maps (q, qdot, a) -> qddot and keeps them
analytic. Commands outside [u_min, u_max] are clipped (default,
``control_bounds="clip"``) or rejected (``"raise"``); NaN/inf input always raises
ValueError, so do activations (in a state ``X[..., 4:]`` or an argument ``a``)
outside [0, 1] (beyond a slack of ``ACTIVATION_SLACK``: a muscle cannot push or be
more than fully active), and a step that would produce a non-finite state raises
FloatingPointError instead of returning it.

:class:`PlantBase` implements the parts of the protocol that every arm does alike
(input checks, control bounds, kinematics, field torque, joint limits, resting state,
motor noise); ``AnalyticArm`` and ``MujocoArm`` derive from it.
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from ilqg_ld.validation import as_float_array, check_real, check_trailing_dim

from ._fields import as_field

MUSCLE_NAMES = ("SF", "SE", "EF", "EE", "BF", "BE")
CONTROL_BOUNDS = ("clip", "raise")
#: Slack of the activation range check [-, dimensionless]: activations may lie this far
#: outside [0, 1] (rounding, and the 1e-6 central differences of the learned model's
#: activation Jacobians); beyond it a state is refused.
ACTIVATION_SLACK = 1e-5


@runtime_checkable
class Plant(Protocol):
    """Protocol of an arm plant (see module docstring for state layouts)."""

    name: str
    n_q: int  # joint count (2)
    n_x: int  # state dimension
    n_u: int  # control dimension (6 muscles)
    n_act: int  # activation states appended after (q, qdot); 0 if none
    u_min: np.ndarray  # (n_u,)
    u_max: np.ndarray  # (n_u,)
    params: Any  # frozen dataclass whose defaults cite their sources

    def dynamics(self, X, U, field=None, t=0.0) -> np.ndarray:
        """Continuous-time xdot: X (..., n_x), U (..., n_u) -> (..., n_x)."""

    def step(self, X, U, dt, field=None, t=0.0) -> np.ndarray:
        """Discrete step of length dt [s]: X (..., n_x), U (..., n_u) -> (..., n_x)."""

    def joint_torques(self, q, qdot, u) -> np.ndarray:
        """Muscle joint torques [N m], (..., 2)."""

    def hand_position(self, q) -> np.ndarray:
        """Hand position [m], q (..., 2) -> (..., 2)."""

    def hand_velocity(self, q, qdot) -> np.ndarray:
        """Hand velocity [m/s], (..., 2)."""

    def hand_jacobian(self, q) -> np.ndarray:
        """Hand Jacobian dp/dq [m/rad], q (..., 2) -> (..., 2, 2)."""

    def casadi_dynamics(self, dt, field=None):
        """casadi.Function (x, u) -> x_next of the same discrete step as ``step``."""

    def default_state(self, q=None) -> np.ndarray:
        """Resting state (n_x,) at posture q (default ``params.q0``), zero velocity/activation."""


def broadcast_leading(named, tails) -> tuple:
    """Broadcast shape of the leading axes of (name, array) pairs.

    ``tails[i]`` trailing axes of array i are excluded. Raises ValueError naming every
    argument and its shape if the leading axes do not broadcast.
    """
    try:
        return np.broadcast_shapes(*[arr.shape[:arr.ndim - k] for (_, arr), k in zip(named, tails)])
    except ValueError:
        desc = [f"{n} {a.shape}" for n, a in named]
        desc = ", ".join(desc[:-1]) + " and " + desc[-1]
        raise ValueError(f"leading dimensions of {desc} do not broadcast") from None


def check_activation_range(a: np.ndarray, name: str) -> None:
    """Refuse muscle activations outside [0, 1] (beyond ``ACTIVATION_SLACK``).

    Parameters
    ----------
    a : ndarray, shape (..., n_act)
        Activations (finite: ``as_float_array`` has checked them).
    name : str
        How the message names them (e.g. ``"a"`` or ``"X[..., 4:] (activations)"``).

    Raises
    ------
    ValueError
        Naming ``name``, the range found and the range expected.
    """
    if a.size == 0:
        return
    lo, hi = float(np.min(a)), float(np.max(a))
    if lo < -ACTIVATION_SLACK or hi > 1.0 + ACTIVATION_SLACK:
        raise ValueError(
            f"{name} must lie in [0, 1] (muscle activations), got range [{lo:.4g}, {hi:.4g}] "
            "(an explicit activation step longer than the activation time constant "
            "overshoots: reduce dt)")


class PlantBase:
    """What every arm plant implements alike, on top of ``self.rigid_body``.

    Input checks, control bounds (``self.control_bounds``, ``self.u_min``/``u_max``
    from :meth:`_init_control_bounds`), kinematics and inertia of the shared 2-link
    rigid body, the hand-field torque J^T F, joint limits, resting state and motor
    noise. A subclass sets ``n_x``, ``n_u``, ``n_act``, ``params`` (with ``q0``,
    ``q_min``, ``q_max``, ``motor_noise``), ``rigid_body`` and ``_unstable_hint``.
    """

    #: diagnosis and advice in the error of a step that produced a non-finite state
    _unstable_hint = "the step is unstable (reduce dt)"

    def _init_control_bounds(self):
        u_min, u_max = np.zeros(self.n_u), np.ones(self.n_u)
        u_min.setflags(write=False)
        u_max.setflags(write=False)
        self.u_min, self.u_max = u_min, u_max

    # ------------------------------------------------------------ validation
    def _check_controls(self, U, name="U") -> np.ndarray:
        U = as_float_array(U, name)
        check_trailing_dim(U, self.n_u, name)
        if self.control_bounds == "clip":
            return np.clip(U, self.u_min, self.u_max)
        if np.any(U < self.u_min) or np.any(U > self.u_max):
            raise ValueError(
                f"{name} must lie in [0, 1] (control_bounds='raise'); got range "
                f"[{U.min():.4g}, {U.max():.4g}]")
        return U

    @staticmethod
    def _check_joint(arr, name) -> np.ndarray:
        arr = as_float_array(arr, name)
        check_trailing_dim(arr, 2, name)
        return arr

    def _check_activations(self, a, name="a") -> np.ndarray:
        a = as_float_array(a, name)
        check_trailing_dim(a, self.n_act, name)
        check_activation_range(a, name)
        return a

    def _check_rollout_args(self, x0, U, dt, t0):
        x0 = self._check_state(x0, "x0")
        U = self._check_controls(U)
        if U.ndim < 2:
            raise ValueError(f"U must have shape (..., T, {self.n_u}), got {U.shape}")
        return x0, U, check_real(dt, "dt", low=0.0, low_open=True), check_real(t0, "t0")

    def _check_finite_result(self, Y, what):
        if not np.all(np.isfinite(Y)):
            raise FloatingPointError(
                f"{what} produced a non-finite state from finite input: {self._unstable_hint}")
        return Y

    # ------------------------------------------------------------- field
    def _field_torque(self, q, qdot, field, t):
        """tau_ext = J(q)^T F(p, pdot, t) (..., 2) [N m]; 0.0 for a null field."""
        if field.is_null:
            return 0.0
        rb = self.rigid_body
        J = rb.hand_jacobian(q)
        v = J[..., 0] * qdot[..., None, 0] + J[..., 1] * qdot[..., None, 1]
        F = field.force(rb.hand_position(q), v, t)
        return J[..., 0, :] * F[..., 0, None] + J[..., 1, :] * F[..., 1, None]  # J^T F

    def field_torque(self, q, qdot, field, t=0.0) -> np.ndarray:
        """Joint torque of a hand force field, tau_ext = J(q)^T F.

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad] and velocities [rad/s].
        field : Field or None
            The field.
        t : float or array_like, default=0.0
            Time within the trial [s].

        Returns
        -------
        ndarray, shape (..., 2)
            tau_ext [N m].
        """
        q = self._check_joint(q, "q")
        qdot = self._check_joint(qdot, "qdot")
        t = as_float_array(t, "t")
        shape = np.broadcast_shapes(q.shape, qdot.shape)
        return np.broadcast_to(self._field_torque(q, qdot, as_field(field), t), shape).copy()

    # ---------------------------------------------------------- kinematics
    def hand_position(self, q) -> np.ndarray:
        """Hand position p(q).

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].

        Returns
        -------
        ndarray, shape (..., 2)
            Hand (x, y) [m], shoulder at the origin.
        """
        return self.rigid_body.hand_position(self._check_joint(q, "q"))

    def hand_velocity(self, q, qdot) -> np.ndarray:
        """Hand velocity pdot = J(q) qdot.

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].
        qdot : array_like, shape (..., 2)
            Joint velocities [rad/s].

        Returns
        -------
        ndarray, shape (..., 2)
            Hand velocity [m/s].
        """
        return self.rigid_body.hand_velocity(self._check_joint(q, "q"),
                                             self._check_joint(qdot, "qdot"))

    def hand_jacobian(self, q) -> np.ndarray:
        """Hand Jacobian J(q) = dp/dq.

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].

        Returns
        -------
        ndarray, shape (..., 2, 2)
            Rows (x, y), columns (q1, q2) [m/rad].
        """
        return self.rigid_body.hand_jacobian(self._check_joint(q, "q"))

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia M(q).

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].

        Returns
        -------
        ndarray, shape (..., 2, 2)
            Symmetric positive definite inertia [kg m^2].
        """
        return self.rigid_body.mass_matrix(self._check_joint(q, "q"))

    # ------------------------------------------------------- states, noise
    def within_joint_limits(self, q) -> np.ndarray:
        """Whether postures lie within ``params.q_min`` .. ``params.q_max``.

        The analytic plants treat the limits as metadata (babbling, resets) and do not
        enforce them; MuJoCo enforces its limits with soft constraints.

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].

        Returns
        -------
        ndarray of bool, shape (...,)
        """
        q = self._check_joint(q, "q")
        return np.all((q >= np.asarray(self.params.q_min)) & (q <= np.asarray(self.params.q_max)),
                      axis=-1)

    def default_state(self, q=None) -> np.ndarray:
        """Resting state at posture ``q`` (default ``params.q0``), zero velocity and activation.

        Parameters
        ----------
        q : array_like, shape (2,), optional
            Joint angles [rad].

        Returns
        -------
        ndarray, shape (n_x,)
        """
        q = np.asarray(self.params.q0, float) if q is None else as_float_array(q, "q", shape=(2,))
        x = np.zeros(self.n_x)
        x[:2] = q
        return x

    def apply_motor_noise(self, U, rng) -> np.ndarray:
        """Control-multiplicative motor noise u (1 + sigma eps), clipped to the bounds.

        Parameters
        ----------
        U : array_like, shape (..., n_u)
            Commands in [0, 1].
        rng : numpy.random.Generator
            Seeded generator (``numpy.random.default_rng(seed)``).

        Returns
        -------
        ndarray, shape (..., n_u)
            Noisy commands; equal to ``U`` if ``params.motor_noise == 0``.
        """
        U = self._check_controls(U)
        sigma = float(self.params.motor_noise)
        if sigma == 0.0:
            return U
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        return np.clip(U * (1.0 + sigma * rng.standard_normal(U.shape)), self.u_min, self.u_max)
