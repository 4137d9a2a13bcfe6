"""Model A: the Todorov-Li 2-link, 6-muscle arm with FLV muscles and activation dynamics.

Li & Todorov (2004, ICINCO), Todorov & Li (2005, ACC), W. Li (2006, thesis), with the
sources' muscle order (EF, EE, SF, SE, BF, BE) changed to the package's canonical SF,
SE, EF, EE, BF, BE:

- moment arms d_ij(q_j) = a_ij + b_ij cos(c_ij q_j) [m] (flexors positive);
- normalised length  l_i = l_base_i + mult_i sum_j [a_ij q_j + (b_ij/c_ij) sin(c_ij q_j)]
  and velocity v_i = mult_i sum_j d_ij(q_j) qdot_j [L0, L0/s];
- tension T_i = F_max_i A(a_i, l_i) (F_L(l_i) F_V(l_i, v_i) + F_P(l_i)) [N]
  (Li/Todorov constants of the Brown, Cheng & Loeb surface);
- torque tau_j = sum_i d_ij(q_j) T_i [N m];
- activation adot = (u - a) / t(u, a), t = t_deact + u (t_act - t_deact) if u > a
  else t_deact (or one time constant, ``activation_model="single"``).

State x = (q1, q2, qdot1, qdot2, a1..a6) in R^10 [rad, rad/s, 1]; n_act = 6. The
learned model of iLQG-LD maps (q, qdot, a) -> qddot (:meth:`TodorovLiArm.acceleration`)
and keeps the activation dynamics analytic (:meth:`TodorovLiArm.activation_derivative`,
:meth:`TodorovLiArm.activation_step`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from ilqg_ld.validation import as_float_array, check_choice, check_real

from ._analytic import AnalyticArm
from ._params import AnalyticArmParams
from ._plant import broadcast_leading

_DEG = math.pi / 180.0
# moment-arm coefficients (a, b, c) per muscle (rows) and joint (shoulder, elbow);
# source: Van Wouwe's SOC_Paper dM_Todorov_FIT.m / bioptim leuven_arm_model.py
_MA_A = ((0.040, 0.0), (-0.042, 0.0), (0.0, 0.030), (0.0, -0.019), (0.030, 0.032),
         (-0.039, -0.022))
_MA_B = ((-0.008, 0.0), (0.0, 0.0), (0.0, -0.011), (0.0, 0.0), (-0.011, -0.010),
         (0.0, 0.0))
_MA_C = ((1.9, 0.0), (0.0, 0.0), (0.0, 1.9), (0.0, 0.0), (1.9, 1.9), (0.0, 0.0))
# NumPy under casadi's names, so that one FLV formula (TodorovLiArm._flv) serves both
# forms; maximum/minimum (not fmax/fmin) as before: they propagate NaN
_NUMPY_OPS = SimpleNamespace(exp=np.exp, power=np.power, fabs=np.abs, fmax=np.maximum,
                             fmin=np.minimum)


@dataclass(frozen=True)
class TodorovLiParams(AnalyticArmParams):
    """Parameters of the Todorov-Li arm (SI; muscle order SF, SE, EF, EE, BF, BE).

    Rigid body: Li & Todorov 2004 as used by iLQR-jax, SOC_Paper and bioptim; muscle
    geometry and F_max: Van Wouwe's ``SOC_Paper`` (``dM_Todorov_FIT.m``,
    ``LMT_Todorov_FIT.m``) = bioptim ``leuven_arm_model.py``; FLV constants: Li 2006
    via pyarm ``weiwei_muscle_model.py``; activation time constants: Ueyama's
    ``parameters.m``. ⚠ marks values on which these sources disagree.

    Parameters
    ----------
    preset : str, default="todorov_li"
        Label recorded in results.
    I1, I2 : float, default=0.025, 0.045
        Inertias about shoulder and elbow [kg m^2].
    m1 : float, default=1.4
        Upper-arm mass [kg]; unused by M(q).
    m2 : float, default=1.0
        ⚠ Forearm mass [kg]: 1.0 (iLQR-jax, SOC_Paper, bioptim) or 1.1 (studywolf,
        raklokesh, pyarm "Li 2006 p.23").
    l1, l2 : float, default=0.30, 0.33
        Link lengths [m].
    s1, s2 : float, default=0.11, 0.16
        Joint to centre-of-mass distances [m]; s1 unused.
    B : tuple (2, 2), default=((0.05, 0.025), (0.025, 0.05))
        Joint friction [N m s/rad].
    ma_a, ma_b, ma_c : tuple (6, 2)
        Moment-arm coefficients d = a + b cos(c q) ([m], [m], [1/rad]); a zero ``b``
        means a constant arm (``c`` then unused).
    f_max : tuple (6,), default=31.8 N/cm^2 x PCSA (22, 12, 18, 14, 5, 10) cm^2
        Maximal isometric forces [N].
    l_base, length_mult : tuple (6,)
        Normalised length at q = 0 [L0] and the moment-arm integral's factor [L0/m].
    nf_base, nf_slope : float, default=2.11, 4.16
        ⚠ N_f(l) = nf_base + nf_slope (1/l - 1) (Ueyama's code uses slope 3.31).
    a_scale : float, default=0.56
        A(a, l) = 1 - exp(-(a / (a_scale N_f))^N_f).
    fl_beta, fl_omega, fl_rho : float, default=1.93, 1.03, 1.87
        ``F_L(l) = exp(-|(l^beta - 1)/omega|^rho)``.
    fv_vmax, fv_cv0, fv_cv1 : float, default=-5.72, 1.38, 2.09
        Shortening branch (v <= 0): F_V = (vmax - v)/(vmax + (cv0 + cv1 l) v) [L0/s].
    fv_bv, fv_av0, fv_av1, fv_av2 : float, default=0.62, -3.12, 4.21, -2.67
        Lengthening branch (v > 0): F_V = (bv - (av0 + av1 l + av2 l^2) v)/(bv + v).
    fp_scale, fp_c0, fp_c1 : float, default=-0.02, 13.8, -18.7
        F_P(l) = fp_sign * fp_scale * exp(fp_c0 + fp_c1 l): compressive element at
        short length.
    fp_sign : {1, -1}, default=1
        ⚠ -1 reproduces Van Wouwe's analysis script ("something wrong?").
    activation_model : {"asymmetric", "single"}, default="asymmetric"
        Two time constants (t_act/t_deact) or one (``t_single``).
    t_act, t_deact : float, default=0.050, 0.066
        Activation / deactivation time constants [s].
    t_single : float, default=0.040
        Time constant of the single-time-constant model [s].
    q0 : tuple (2,), default=(45 deg, 70 deg)
        Default posture [rad].
    q_min, q_max : tuple (2,), default=(0, 0), (pi, pi)
        Range over which the length map is defined [rad]; metadata only.
    motor_noise : float, default=0.0
        sigma_u of control-multiplicative noise u (1 + sigma_u eps), dimensionless
        (relative to u; Todorov & Li 2005, magnitude unknown).
    """

    preset: str = "todorov_li"
    I1: float = 0.025
    I2: float = 0.045
    m1: float = 1.4
    m2: float = 1.0
    l1: float = 0.30
    l2: float = 0.33
    s1: float = 0.11
    s2: float = 0.16
    B: tuple = ((0.05, 0.025), (0.025, 0.05))
    ma_a: tuple = _MA_A
    ma_b: tuple = _MA_B
    ma_c: tuple = _MA_C
    f_max: tuple = (699.6, 381.6, 572.4, 445.2, 159.0, 318.0)
    l_base: tuple = (1.2, 0.7, 1.1, 0.8, 1.1, 0.85)
    length_mult: tuple = (-3.9381, -3.0315, -5.2063, -7.5389, -2.5228, -1.8264)
    nf_base: float = 2.11
    nf_slope: float = 4.16
    a_scale: float = 0.56
    fl_beta: float = 1.93
    fl_omega: float = 1.03
    fl_rho: float = 1.87
    fv_vmax: float = -5.72
    fv_cv0: float = 1.38
    fv_cv1: float = 2.09
    fv_bv: float = 0.62
    fv_av0: float = -3.12
    fv_av1: float = 4.21
    fv_av2: float = -2.67
    fp_scale: float = -0.02
    fp_c0: float = 13.8
    fp_c1: float = -18.7
    fp_sign: int = 1
    activation_model: str = "asymmetric"
    t_act: float = 0.050
    t_deact: float = 0.066
    t_single: float = 0.040
    q0: tuple = (45.0 * _DEG, 70.0 * _DEG)
    q_min: tuple = (0.0, 0.0)
    q_max: tuple = (math.pi, math.pi)
    motor_noise: float = 0.0

    _PRESETS = {"todorov_li": {}, "li_thesis": dict(preset="li_thesis", m2=1.1)}

    def __post_init__(self):
        self._coerce_reals(("I1", "I2", "m1", "m2", "l1", "l2", "s1", "s2", "a_scale",
                            "fl_omega", "fv_bv", "t_act", "t_deact", "t_single"),
                           low=0.0, low_open=True)
        self._coerce_reals(("nf_base", "nf_slope", "fl_beta", "fl_rho", "fv_vmax", "fv_cv0",
                            "fv_cv1", "fv_av0", "fv_av1", "fv_av2", "fp_scale", "fp_c0", "fp_c1"))
        if self.fv_vmax >= 0:
            raise ValueError(f"TodorovLiParams.fv_vmax must be < 0, got {self.fv_vmax}")
        if self.fp_sign not in (1, -1):
            raise ValueError(f"TodorovLiParams.fp_sign must be +1 or -1, got {self.fp_sign!r}")
        check_choice(self.activation_model, "TodorovLiParams.activation_model",
                     ("asymmetric", "single"))
        self._coerce_array("B", (2, 2))
        for name in ("ma_a", "ma_b", "ma_c"):
            self._coerce_array(name, (6, 2))
        c, b = np.asarray(self.ma_c), np.asarray(self.ma_b)
        if np.any((b != 0) & (c == 0)):
            raise ValueError("TodorovLiParams.ma_c must be non-zero where ma_b is non-zero")
        for name in ("f_max", "l_base", "length_mult"):
            self._coerce_array(name, (6,))
        if min(self.f_max) < 0 or min(self.l_base) <= 0:
            raise ValueError("TodorovLiParams.f_max must be >= 0 and l_base > 0")
        for name in ("q0", "q_min", "q_max"):
            self._coerce_array(name, (2,))
        self._coerce_reals(("motor_noise",), low=0.0)
        self._check_mass_matrix()

    @classmethod
    def todorov_li(cls, **overrides) -> "TodorovLiParams":
        """The default preset (m2 = 1.0 kg)."""
        return cls.from_preset("todorov_li", **overrides)

    @classmethod
    def li_thesis(cls, **overrides) -> "TodorovLiParams":
        """Variant with m2 = 1.1 kg (studywolf, raklokesh, pyarm: "Li 2006 p.23")."""
        return cls.from_preset("li_thesis", **overrides)


class TodorovLiArm(AnalyticArm):
    """Todorov-Li arm (model A): FLV muscles, angle-dependent moment arms, activations.

    Parameters
    ----------
    params : TodorovLiParams or str, optional
        Parameters or a preset name (``"todorov_li"`` default, ``"li_thesis"``).
    integrator : {"euler", "semi_implicit", "rk4"}, default="euler"
        Fixed-step scheme of :meth:`step` and :meth:`casadi_dynamics`; explicit Euler
        is the planning discretisation (dt = 0.01 s in the studies; it is stable here
        because dt < t_act).
    substeps : int, default=1
        Equal sub-steps per ``step`` (controls held).
    control_bounds : {"clip", "raise"}, default="clip"
        Commands outside [0, 1] are clipped or rejected; NaN/inf always rejected.

    Notes
    -----
    State x = (q, qdot, a) in R^10; n_act = 6. Activations are not clipped, but with
    u in [0, 1] and dt < min(t_act, t_deact) Euler keeps them in [0, 1]. Inside the
    FLV surface a is floored at 1e-12 so that A(a, l) and its casadi derivatives stay
    finite at a = 0.

    Examples
    --------
    >>> import arm_models, numpy as np
    >>> arm = arm_models.TodorovLiArm()
    >>> q = np.radians([45.0, 90.0])
    >>> np.round(arm.muscle_forces(q, [0.0, 0.0], np.ones(6)), 1)  # a = 1
    array([431.5,  51.1, 132.8, 242.2,  59.2, 142.7])
    """

    name = "todorov-li"
    n_act = 6

    _params_type = TodorovLiParams

    def __init__(self, params=None, *, integrator="euler", substeps=1, control_bounds="clip"):
        super().__init__(params, integrator=integrator, substeps=substeps,
                         control_bounds=control_bounds)
        p = self.params
        self._ma, self._mb = np.asarray(p.ma_a), np.asarray(p.ma_b)
        c = np.asarray(p.ma_c)
        self._mc = np.where(self._mb != 0, c, 1.0)  # c unused where b == 0
        self._bc = np.where(self._mb != 0, self._mb / self._mc, 0.0)
        self._fmax = np.asarray(p.f_max)
        self._lbase = np.asarray(p.l_base)
        self._mult = np.asarray(p.length_mult)

    # ------------------------------------------------------ muscle geometry
    def _moment_arms(self, q):
        # (..., 6, 2): d_ij = a_ij + b_ij cos(c_ij q_j)
        return self._ma + self._mb * np.cos(self._mc * q[..., None, :])

    def _lengths(self, q):
        qj = q[..., None, :]
        return self._lbase + self._mult * np.sum(self._ma * qj + self._bc * np.sin(self._mc * qj),
                                                 axis=-1)

    def _flv(self, a, l, v, ops=_NUMPY_OPS):
        """(A(a, l), F_L(l), F_V(l, v), F_P(l)), the Li/Todorov factors.

        ``ops`` supplies exp, power, fabs, fmax, fmin: NumPy's by default, or the
        ``casadi`` module for the symbolic form, so both forms share one formula.
        """
        p = self.params
        nf = p.nf_base + p.nf_slope * (1.0 / l - 1.0)
        act = 1.0 - ops.exp(-ops.power(ops.fmax(a, 1e-12) / (p.a_scale * nf), nf))
        fl = ops.exp(-ops.power(ops.fabs((ops.power(l, p.fl_beta) - 1.0) / p.fl_omega), p.fl_rho))
        vn, vp = ops.fmin(v, 0.0), ops.fmax(v, 0.0)
        # both branches equal 1 at v = 0, so their sum minus 1 is the piecewise curve
        # (and neither branch is evaluated where its denominator could vanish)
        fv = ((p.fv_vmax - vn) / (p.fv_vmax + (p.fv_cv0 + p.fv_cv1 * l) * vn)
              + (p.fv_bv - (p.fv_av0 + p.fv_av1 * l + p.fv_av2 * l * l) * vp) / (p.fv_bv + vp)
              - 1.0)
        fp = p.fp_sign * p.fp_scale * ops.exp(p.fp_c0 + p.fp_c1 * l)
        return act, fl, fv, fp

    def _tension_norm(self, a, l, v):
        act, fl, fv, fp = self._flv(a, l, v)
        return act * (fl * fv + fp)

    def _muscle(self, q, qdot, a):
        d = self._moment_arms(q)
        l = self._lengths(q)
        if np.any(l <= 0.0):
            # the linear length map leaves its domain far outside [0, pi]^2
            raise ValueError(
                "joint angles q outside the Todorov-Li muscle model's domain: a normalised "
                f"muscle length is <= 0 (q range {np.min(q):.3g}..{np.max(q):.3g} rad; the "
                f"length map is fitted on {self.params.q_min}..{self.params.q_max})")
        v = self._mult * (d[..., 0] * qdot[..., None, 0] + d[..., 1] * qdot[..., None, 1])
        F = self._fmax * self._tension_norm(a, l, v)
        return d, l, v, F

    def _check_qqa(self, q, qdot, a, aname="a"):
        q, qdot = self._check_joint(q, "q"), self._check_joint(qdot, "qdot")
        a = self._check_activations(a, aname)
        broadcast_leading([("q", q), ("qdot", qdot), (aname, a)], (1, 1, 1))
        return q, qdot, a

    def moment_arms(self, q) -> np.ndarray:
        """Moment arms d_ij(q_j) = a_ij + b_ij cos(c_ij q_j).

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].

        Returns
        -------
        ndarray, shape (..., 6, 2)
            Rows muscles, columns (shoulder, elbow) [m]; flexors positive.
        """
        return self._moment_arms(self._check_joint(q, "q"))

    def muscle_lengths(self, q) -> np.ndarray:
        """Normalised muscle lengths l(q).

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].

        Returns
        -------
        ndarray, shape (..., 6)
            Lengths in units of the optimal length L0.
        """
        return self._lengths(self._check_joint(q, "q"))

    def muscle_velocities(self, q, qdot) -> np.ndarray:
        """Normalised muscle velocities v = dl/dt.

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].
        qdot : array_like, shape (..., 2)
            Joint velocities [rad/s].

        Returns
        -------
        ndarray, shape (..., 6)
            Velocities [L0/s]; negative = shortening.
        """
        q, qdot = self._check_joint(q, "q"), self._check_joint(qdot, "qdot")
        return self._mult * np.einsum("...ij,...j->...i", self._moment_arms(q), qdot)

    def tension_curves(self, a, l, v) -> dict:
        """The FLV factors A(a, l), F_L(l), F_V(l, v), F_P(l) (broadcast arrays, [1]).

        Parameters
        ----------
        a : array_like, any shape
            Activation [0, 1] (dimensionless).
        l : array_like, broadcastable with ``a``
            Normalised length [L0], > 0.
        v : array_like, broadcastable with ``a``
            Normalised velocity [L0/s].

        Returns
        -------
        dict of ndarray
            Keys ``"A"``, ``"F_L"``, ``"F_V"``, ``"F_P"``, ``"T"`` (normalised tension),
            each of the broadcast shape of ``a``, ``l``, ``v``.
        """
        a, l, v = (as_float_array(x, n) for x, n in ((a, "a"), (l, "l"), (v, "v")))
        if np.any(l <= 0):
            raise ValueError("l must be > 0 (normalised muscle length)")
        act, fl, fv, fp = self._flv(a, l, v)
        T = act * (fl * fv + fp)
        return {"A": act, "F_L": fl, "F_V": fv, "F_P": fp, "T": T}

    def muscle_forces(self, q, qdot, a) -> np.ndarray:
        """Muscle forces F_max T~(a, l(q), v(q, qdot)).

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad], velocities [rad/s].
        a : array_like, shape (..., 6)
            Activations [0, 1].

        Returns
        -------
        ndarray, shape (..., 6)
            Forces [N], pulling positive.
        """
        return self._muscle(*self._check_qqa(q, qdot, a))[3]

    def joint_torques(self, q, qdot, a) -> np.ndarray:
        """Muscle joint torques tau_j = sum_i d_ij F_i.

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad], velocities [rad/s].
        a : array_like, shape (..., 6)
            Muscle *activations* in [0, 1] (this plant's torque depends on the state's
            a, not directly on the command u).

        Returns
        -------
        ndarray, shape (..., 2)
            (shoulder, elbow) torques [N m], flexion positive.
        """
        d, _, _, F = self._muscle(*self._check_qqa(q, qdot, a))
        return np.einsum("...ij,...i->...j", d, F)

    def acceleration(self, q, qdot, a, field=None, t=0.0) -> np.ndarray:
        """Joint accelerations qddot (..., 2) [rad/s^2] from (q, qdot, a): the learned map.

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad], velocities [rad/s].
        a : array_like, shape (..., 6)
            Activations [0, 1].
        field : Field, optional
            Hand force field.
        t : float or array_like, default=0.0
            Time within the trial [s].

        Returns
        -------
        ndarray, shape (..., 2)
            qddot [rad/s^2], equal to ``dynamics(x, u, field, t)[..., 2:4]`` for any u.
        """
        from ._fields import as_field

        q, qdot, a = self._check_qqa(q, qdot, a)
        return self._qdd(q, qdot, a, as_field(field), as_float_array(t, "t"))

    def _qdd(self, q, qdot, a, field, t):
        d, _, _, F = self._muscle(q, qdot, a)
        # tau_j = sum_i d_ij F_i (explicit sum: einsum is slow on tiny arrays)
        tau = np.sum(d * F[..., None], axis=-2) + self._field_torque(q, qdot, field, t)
        return self.rigid_body.forward_dynamics(q, qdot, tau)

    # --------------------------------------------------- activation dynamics
    def _adot(self, a, u):
        p = self.params
        if p.activation_model == "single":
            return (u - a) / p.t_single
        tau = np.where(u > a, p.t_deact + u * (p.t_act - p.t_deact), p.t_deact)
        return (u - a) / tau

    def activation_derivative(self, a, u) -> np.ndarray:
        """Activation dynamics adot = (u - a) / t(u, a).

        Parameters
        ----------
        a : array_like, shape (..., 6)
            Activations [0, 1].
        u : array_like, shape (..., 6)
            Commands in [0, 1] (clipped or rejected per ``control_bounds``).

        Returns
        -------
        ndarray, shape (..., 6)
            adot [1/s].
        """
        a = self._check_activations(a)
        return self._adot(a, self._check_controls(u, "u"))

    def activation_step(self, a, u, dt) -> np.ndarray:
        """Activations after one plant step of ``dt`` [s]: the a-block of :meth:`step`.

        The activation ODE does not depend on (q, qdot), so integrating it alone with
        the plant's integrator and substeps gives exactly the a-part of ``step``.

        Parameters
        ----------
        a : array_like, shape (..., 6)
            Activations [0, 1] at the start of the step.
        u : array_like, shape (..., 6)
            Commands in [0, 1], held over the step.
        dt : float
            Step length [s], > 0.

        Returns
        -------
        ndarray, shape (..., 6)
            Activations at the end of the step.
        """
        return self._check_finite_result(self._activation_walk(a, u, dt)[0], "activation_step")

    def _activation_walk(self, a, u, dt):
        """(activations after the step, integrator-weighted mean of the activations at which
        the substeps evaluate forces), both (..., 6); checks a, u and dt first."""
        a = self._check_activations(a)
        u = self._check_controls(u, "u")
        dt = check_real(dt, "dt", low=0.0, low_open=True)
        h = dt / self.substeps
        total = np.zeros(np.broadcast_shapes(a.shape, u.shape))
        for _ in range(self.substeps):
            if self.integrator == "rk4":
                k1 = self._adot(a, u)
                a2 = a + 0.5 * h * k1
                k2 = self._adot(a2, u)
                a3 = a + 0.5 * h * k2
                k3 = self._adot(a3, u)
                a4 = a + h * k3
                k4 = self._adot(a4, u)
                total = total + (a + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
                a = a + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            else:
                total = total + a
                a = a + h * self._adot(a, u)
        return a, total / self.substeps

    def force_activation(self, a, u, dt) -> np.ndarray:
        """Mean activation at which one :meth:`step` of ``dt`` evaluates muscle forces.

        The average, with the integrator's weights, of the activations at the
        force evaluations of the step's substeps (Euler and semi-implicit: each
        substep's start; RK4: its four stages, weights 1, 2, 2, 1 over 6). With
        one Euler substep (the default) it is ``a`` itself. A learned model fed
        this instead of ``a`` sees what drives the step's mean acceleration
        when the activation moves within the step (``ilqg_ld.LearnedDynamics``).

        Parameters
        ----------
        a : array_like, shape (..., 6)
            Activations [0, 1] at the start of the step.
        u : array_like, shape (..., 6)
            Commands in [0, 1], held over the step.
        dt : float
            Step length [s], > 0.

        Returns
        -------
        ndarray, shape (..., 6)
            The mean activation, in [0, 1] up to the integrator's overshoot.
        """
        return self._check_finite_result(self._activation_walk(a, u, dt)[1], "force_activation")

    def mechanical_energy(self, X) -> np.ndarray:
        """Kinetic energy 0.5 qdot^T M qdot (...,) [J].

        The muscles store no elastic energy: every muscle force, the passive F_P
        included, is scaled by A(a, l), which is ~0 at a = 0. So with a = 0 and u = 0
        the arm is passive and dE/dt = -qdot^T B qdot <= 0.

        Parameters
        ----------
        X : array_like, shape (..., 10)
            States (q, qdot, a).

        Returns
        -------
        ndarray, shape (...,)
            Energy [J].
        """
        X = self._check_state(X)
        return self.rigid_body.kinetic_energy(X[..., :2], X[..., 2:4])

    # ------------------------------------------------------------ dynamics
    def _xdot(self, X, U, field, t):
        q, qdot, a = X[..., :2], X[..., 2:4], X[..., 4:]
        qdd = self._qdd(q, qdot, a, field, t)
        adot = self._adot(a, U)
        lead = np.broadcast_shapes(qdd.shape[:-1], adot.shape[:-1])
        return np.concatenate([np.broadcast_to(qdot, lead + (2,)), np.broadcast_to(qdd, lead + (2,)),
                               np.broadcast_to(adot, lead + (6,))], axis=-1)

    def _xdot_casadi(self, x, u, field, t):
        import casadi as ca

        p = self.params
        q, qdot, a = x[0:2], x[2:4], x[4:10]
        d_rows, l_rows = [], []
        for i in range(6):
            di, li = [], self._lbase[i]
            for j in range(2):
                aij, bij, cij, bcij = self._ma[i, j], self._mb[i, j], self._mc[i, j], self._bc[i, j]
                if bij != 0.0:
                    di.append(aij + bij * ca.cos(cij * q[j]))
                    li = li + self._mult[i] * (aij * q[j] + bcij * ca.sin(cij * q[j]))
                else:
                    di.append(ca.SX(aij))
                    li = li + self._mult[i] * aij * q[j]
            d_rows.append(ca.horzcat(*di))
            l_rows.append(li)
        d = ca.vertcat(*d_rows)  # (6, 2)
        l = ca.vertcat(*l_rows)
        v = ca.DM(self._mult) * ca.mtimes(d, qdot)
        act, fl, fv, fp = self._flv(a, l, v, ca)
        F = ca.DM(self._fmax) * act * (fl * fv + fp)
        tau = ca.mtimes(d.T, F) + self._field_torque_casadi(q, qdot, field, t)
        qdd = self.rigid_body.forward_dynamics_casadi(q, qdot, tau)
        if p.activation_model == "single":
            adot = (u - a) / p.t_single
        else:
            tau_a = ca.if_else(u > a, p.t_deact + u * (p.t_act - p.t_deact),
                               p.t_deact * ca.DM.ones(6))
            adot = (u - a) / tau_a
        return ca.vertcat(qdot, qdd, adot)
