"""Model B: the Katayama-Kawato 2-link, 6-muscle arm (the iLQG-LD papers' plant).

Katayama & Kawato (1993, Biol. Cybern. 69:353-362). Each muscle is a spring-damper
with constant moment arm whose stiffness, viscosity and rest length depend on the
command u in [0, 1]^6 (no activation dynamics), so joint torque is quadratic in u.
Written in the package's signed convention (extensor moment arms negative; pyarm's
unsigned form with tau = -A^T T is the same model):

    T   = (k0 + k u) * (Delta - A q + r u) - (b0 + b u) * (A qdot)      [N]
    tau = A^T T                                                         [N m]

with A (6, 2) signed moment arms (extensors negative), Delta = l_m0 - l_r0 the
rest-length offsets and r the rest-length shortening at u = 1.

State x = (q1, q2, qdot1, qdot2) [rad, rad/s], n_x = 4; muscle order SF, SE, EF,
EE, BF, BE.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ilqg_ld.validation import as_float_array

from ._analytic import AnalyticArm
from ._params import AnalyticArmParams
from ._plant import broadcast_leading

_DEG = math.pi / 180.0
_Q0 = (45.0 * _DEG, 70.0 * _DEG)
_A_CODES = ((0.040, 0.0), (-0.040, 0.0), (0.0, 0.025), (0.0, -0.025),
            (0.028, 0.035), (-0.028, -0.035))
#: Katayama & Kawato's table of l_m0 - l_r0 [m], converted to the signed convention
#: (pyarm stores (9.076, -2.793, 5.672, 0.436, 14.294, -1.343) cm in its own convention).
KATAYAMA_REST_OFFSETS = (0.09076, 0.02793, 0.05672, -0.00436, 0.14294, 0.01343)


def _vec6(value, name):
    arr = as_float_array(value, name)
    if arr.shape == ():
        arr = np.full(6, float(arr))
    if arr.shape != (6,):
        raise ValueError(f"{name} must be a scalar or have shape (6,), got {arr.shape}")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class KawatoParams(AnalyticArmParams):
    """Parameters of the Katayama-Kawato arm (all SI; muscle order SF, SE, EF, EE, BF, BE).

    Defaults are the ``kawato_howard`` preset: M. Howard's SLMC MATLAB toolbox
    (``FrankieWOO/smt: kawato_arm/model_kawato_arm.m``, citing Katayama & Kawato 1993).
    The ``kawato_pyarm`` preset (``jeremiedecock/pyarm``, citing Mitrovic et al. 2008
    and Katayama & Kawato 1993 pp. 356-357) differs in ``l2``, ``rest_offsets`` and the
    joint limits. ⚠ marks values on which these two sources disagree; which values
    Mitrovic et al. used is not known.

    Parameters
    ----------
    preset : str, default="kawato_howard"
        Label recorded in results.
    I1 : float, default=0.0477
        Upper-arm inertia about the shoulder [kg m^2] (both sources).
    I2 : float, default=0.0588
        Forearm inertia about the elbow [kg m^2] (both sources).
    m1 : float, default=1.59
        Upper-arm mass [kg]; unused by M(q).
    m2 : float, default=1.44
        Forearm mass [kg].
    l1 : float, default=0.30
        Upper-arm length [m].
    l2 : float, default=0.30
        ⚠ Forearm length to the hand [m]: 0.30 Howard, 0.35 pyarm; kinematics only.
    s1 : float, default=0.18
        Shoulder to upper-arm centre of mass [m]; unused.
    s2 : float, default=0.21
        Elbow to forearm centre of mass [m].
    B : tuple, shape (2, 2), default=zeros
        Joint viscosity [N m s/rad]; 0 in both sources (all damping is muscular).
    moment_arms : tuple, shape (6, 2)
        Signed moment arms [m], columns (shoulder, elbow); flexors positive. SF/SE
        +-0.040, EF/EE +-0.025, BF/BE +-(0.028, 0.035) (both codes; pyarm's docs table
        gives other biarticular values, not used).
    k0, k : float or tuple (6,), default=810.8, 1621.6
        Elasticity k(u) = k0 + k u [N/m].
    b0, b : float or tuple (6,), default=54.1, 108.1
        Viscosity b(u) = b0 + b u [N s/m].
    r : tuple (6,), default=(0.03491, 0.03491, 0.02182, 0.02182, 0.05498, 0.05498)
        Rest-length shortening at u = 1 [m].
    rest_offsets : tuple (6,) or None, default=None
        ⚠ Delta = l_m0 - l_r0 [m], signed convention. None = zero pretension,
        Delta = A q0 (Howard's minimum-norm equilibrium; no muscle tension at rest).
        ``KATAYAMA_REST_OFFSETS`` is Katayama's table (pyarm): same equilibrium, but
        resting tensions of 21-63 N and about twice the single-muscle torques.
    q0 : tuple (2,), default=(45 deg, 70 deg)
        Katayama & Kawato's standard posture [rad].
    q_min, q_max : tuple (2,), default=(-90 deg, -90 deg), (90 deg, 90 deg)
        ⚠ Joint limits [rad] (Howard, marked TODO in the source; pyarm shoulder
        -30..140 deg, elbow 0..160 deg). Metadata only: not enforced by the dynamics.
    clip_tension : bool, default=False
        If True, muscles can only pull (T = max(T, 0)); neither source clips.
    motor_noise : float, default=0.0
        sigma_u of control-multiplicative noise u (1 + sigma_u eps) (``apply_motor_noise``),
        dimensionless (relative to u); >= 0.
    """

    preset: str = "kawato_howard"
    I1: float = 0.0477
    I2: float = 0.0588
    m1: float = 1.59
    m2: float = 1.44
    l1: float = 0.30
    l2: float = 0.30
    s1: float = 0.18
    s2: float = 0.21
    B: tuple = ((0.0, 0.0), (0.0, 0.0))
    moment_arms: tuple = _A_CODES
    k0: tuple = (810.8,) * 6
    k: tuple = (1621.6,) * 6
    b0: tuple = (54.1,) * 6
    b: tuple = (108.1,) * 6
    r: tuple = (0.03491, 0.03491, 0.02182, 0.02182, 0.05498, 0.05498)
    rest_offsets: tuple | None = None
    q0: tuple = _Q0
    q_min: tuple = (-90.0 * _DEG, -90.0 * _DEG)
    q_max: tuple = (90.0 * _DEG, 90.0 * _DEG)
    clip_tension: bool = False
    motor_noise: float = 0.0

    _PRESETS = {
        "kawato_howard": {},
        "kawato_pyarm": dict(preset="kawato_pyarm", l2=0.35, rest_offsets=KATAYAMA_REST_OFFSETS,
                             q_min=(-30.0 * _DEG, 0.0), q_max=(140.0 * _DEG, 160.0 * _DEG)),
    }

    def __post_init__(self):
        self._coerce_reals(("I1", "I2", "m1", "m2", "l1", "l2", "s1", "s2"), low=0.0,
                           low_open=True)
        self._coerce_reals(("motor_noise",), low=0.0)
        self._coerce_array("B", (2, 2))
        self._coerce_array("moment_arms", (6, 2))
        for name in ("k0", "k", "b0", "b", "r"):
            vals = _vec6(getattr(self, name), f"KawatoParams.{name}")
            if min(vals) < 0:
                raise ValueError(f"KawatoParams.{name} must be >= 0, got {vals}")
            self._set(name, vals)
        if min(self.k0) <= 0:
            raise ValueError(f"KawatoParams.k0 must be > 0, got {self.k0}")
        if self.rest_offsets is not None:
            self._set("rest_offsets", _vec6(self.rest_offsets, "KawatoParams.rest_offsets"))
        self._coerce_array("q0", (2,))
        self._coerce_joint_limits()
        if not isinstance(self.clip_tension, bool):
            raise TypeError(f"KawatoParams.clip_tension must be bool, got {self.clip_tension!r}")
        self._check_mass_matrix()

    @classmethod
    def kawato_howard(cls, **overrides) -> "KawatoParams":
        """The default preset (Howard's toolbox): l2 = 0.30 m, zero pretension."""
        return cls.from_preset("kawato_howard", **overrides)

    @classmethod
    def kawato_pyarm(cls, **overrides) -> "KawatoParams":
        """pyarm's preset: l2 = 0.35 m, Katayama's rest offsets, pyarm joint limits."""
        return cls.from_preset("kawato_pyarm", **overrides)

    @property
    def delta(self) -> np.ndarray:
        """Rest-length offsets Delta (6,) [m] actually used (resolves ``None``)."""
        if self.rest_offsets is None:
            return np.asarray(self.moment_arms) @ np.asarray(self.q0)
        return np.asarray(self.rest_offsets)

    @property
    def rest_offset_mode(self) -> str:
        """``"zero_pretension"`` or ``"explicit"`` (e.g. Katayama's table)."""
        return "zero_pretension" if self.rest_offsets is None else "explicit"


class KawatoArm(AnalyticArm):
    """Katayama-Kawato arm (model B), the package default plant.

    Parameters
    ----------
    params : KawatoParams or str, optional
        Parameters, or a preset name (``"kawato_howard"`` default, ``"kawato_pyarm"``).
    integrator : {"euler", "semi_implicit", "rk4"}, default="euler"
        Fixed-step scheme of :meth:`step` and :meth:`casadi_dynamics`. Explicit Euler
        is the iLQG-LD papers' discretisation and what the studies use (dt = 0.01 s).
    substeps : int, default=1
        Equal sub-steps per ``step`` (controls held).
    control_bounds : {"clip", "raise"}, default="clip"
        Commands outside [0, 1]: clipped (as in both source codes) or rejected with
        ValueError. NaN/inf is always rejected. casadi forms never clip.

    Notes
    -----
    State x = (q, qdot) in R^4 [rad, rad/s]; controls u in [0, 1]^6, no activation
    dynamics (``n_act = 0``), so the learned map is (q, qdot, u) -> qddot. Fields
    enter as tau_ext = J(q)^T F(p, pdot, t).

    Examples
    --------
    >>> import arm_models, numpy as np
    >>> arm = arm_models.KawatoArm()
    >>> u = np.zeros(6); u[0] = 1.0                     # shoulder flexor only
    >>> np.round(arm.joint_torques(arm.params.q0, [0, 0], u), 4)
    array([3.3966, 0.    ])
    """

    name = "kawato"
    n_act = 0

    _params_type = KawatoParams

    def __init__(self, params=None, *, integrator="euler", substeps=1, control_bounds="clip"):
        super().__init__(params, integrator=integrator, substeps=substeps,
                         control_bounds=control_bounds)
        p = self.params
        self._A = np.asarray(p.moment_arms)
        self._k0, self._k = np.asarray(p.k0), np.asarray(p.k)
        self._b0, self._b = np.asarray(p.b0), np.asarray(p.b)
        self._r = np.asarray(p.r)
        self._delta = p.delta

    # ------------------------------------------------------------- muscles
    def _tension(self, q, qdot, u):
        A = self._A
        T = (self._k0 + self._k * u) * (self._delta - q @ A.T + self._r * u) \
            - (self._b0 + self._b * u) * (qdot @ A.T)
        return np.maximum(T, 0.0) if self.params.clip_tension else T

    def _check_qqu(self, q, qdot, u):
        q, qdot = self._check_joint(q, "q"), self._check_joint(qdot, "qdot")
        u = self._check_controls(u, "u")
        broadcast_leading([("q", q), ("qdot", qdot), ("u", u)], (1, 1, 1))
        return q, qdot, u

    def muscle_tensions(self, q, qdot, u) -> np.ndarray:
        """Muscle tensions T (pulling positive).

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad], velocities [rad/s].
        u : array_like, shape (..., 6)
            Commands in [0, 1].

        Returns
        -------
        ndarray, shape (..., 6)
            Tensions [N]; negative (pushing) unless ``params.clip_tension``.
        """
        return self._tension(*self._check_qqu(q, qdot, u))

    def joint_torques(self, q, qdot, u) -> np.ndarray:
        """Muscle joint torques tau = A^T T.

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad], velocities [rad/s].
        u : array_like, shape (..., 6)
            Commands in [0, 1].

        Returns
        -------
        ndarray, shape (..., 2)
            (shoulder, elbow) torques [N m], flexion positive.
        """
        return self._tension(*self._check_qqu(q, qdot, u)) @ self._A

    def joint_stiffness(self, u) -> np.ndarray:
        """Joint stiffness K(u) = A^T diag(k0 + k u) A = -d tau / d q.

        Parameters
        ----------
        u : array_like, shape (..., 6)
            Commands in [0, 1].

        Returns
        -------
        ndarray, shape (..., 2, 2)
            Stiffness [N m/rad].
        """
        u = self._check_controls(u, "u")
        return np.einsum("mi,...m,mj->...ij", self._A, self._k0 + self._k * u, self._A)

    def joint_damping(self, u) -> np.ndarray:
        """Joint damping D(u) = A^T diag(b0 + b u) A = -d tau / d qdot.

        Parameters
        ----------
        u : array_like, shape (..., 6)
            Commands in [0, 1].

        Returns
        -------
        ndarray, shape (..., 2, 2)
            Damping [N m s/rad].
        """
        u = self._check_controls(u, "u")
        return np.einsum("mi,...m,mj->...ij", self._A, self._b0 + self._b * u, self._A)

    def acceleration(self, q, qdot, u, field=None, t=0.0) -> np.ndarray:
        """Joint accelerations qddot (..., 2) [rad/s^2] (the map iLQG-LD learns).

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad], velocities [rad/s].
        u : array_like, shape (..., 6)
            Commands in [0, 1].
        field : Field, optional
            Hand force field.
        t : float or array_like, default=0.0
            Time within the trial [s].

        Returns
        -------
        ndarray, shape (..., 2)
            qddot [rad/s^2], equal to ``dynamics(x, u, field, t)[..., 2:4]``.
        """
        from ._fields import as_field

        q, qdot, u = self._check_qqu(q, qdot, u)
        tau = self._tension(q, qdot, u) @ self._A + self._field_torque(
            q, qdot, as_field(field), as_float_array(t, "t"))
        return self.rigid_body.forward_dynamics(q, qdot, tau)

    def mechanical_energy(self, X) -> np.ndarray:
        """Kinetic plus passive (u = 0) muscle elastic energy (...,) [J].

        E = 0.5 qdot^T M qdot + sum_i 0.5 k0_i (Delta_i - A_i q)^2 (stretch clipped at
        zero when ``clip_tension``). This is the Lyapunov function of the u = 0,
        field-free arm: dE/dt = -qdot^T A^T diag(b0) A qdot <= 0.

        Parameters
        ----------
        X : array_like, shape (..., 4)
            States (q [rad], qdot [rad/s]).

        Returns
        -------
        ndarray, shape (...,)
            Energy [J].
        """
        X = self._check_state(X)
        q, qdot = X[..., :2], X[..., 2:4]
        s = self._delta - q @ self._A.T
        if self.params.clip_tension:
            s = np.maximum(s, 0.0)
        return self.rigid_body.kinetic_energy(q, qdot) + 0.5 * np.sum(self._k0 * s * s, axis=-1)

    # ------------------------------------------------------------ dynamics
    def _xdot(self, X, U, field, t):
        q, qdot = X[..., :2], X[..., 2:4]
        tau = self._tension(q, qdot, U) @ self._A + self._field_torque(q, qdot, field, t)
        qdd = self.rigid_body.forward_dynamics(q, qdot, tau)
        qdot_b = np.broadcast_to(qdot, qdd.shape)
        return np.concatenate([qdot_b, qdd], axis=-1)

    def _xdot_casadi(self, x, u, field, t):
        import casadi as ca

        q, qdot = x[0:2], x[2:4]
        A = ca.DM(self._A)
        T = (ca.DM(self._k0) + ca.DM(self._k) * u) * (
            ca.DM(self._delta) - ca.mtimes(A, q) + ca.DM(self._r) * u) \
            - (ca.DM(self._b0) + ca.DM(self._b) * u) * ca.mtimes(A, qdot)
        if self.params.clip_tension:
            T = ca.fmax(T, 0.0)
        tau = ca.mtimes(A.T, T) + self._field_torque_casadi(q, qdot, field, t)
        return ca.vertcat(qdot, self.rigid_body.forward_dynamics_casadi(q, qdot, tau))
