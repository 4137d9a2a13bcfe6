"""MuJoCo plant: the planar 2-link, 6-muscle arm simulated by the ``mujoco`` package.

The "real" plant of iLQG-LD studies (a project choice, not from the papers: a plant
whose muscle model the learner is never told about): the analytic arms' rigid
body (same M(q)) and Kawato's constant moment arms (fixed tendons), but MuJoCo's own
``<muscle>`` actuators (piecewise-quadratic force-length, quadratic force-velocity,
Millard activation dynamics), so its dynamics differ from every analytic model in ways
a learned model must discover. The MJCF and its parameters are in ``_mujoco_model.py``
(template ``assets/mujoco_arm.xml``); modelling choices are listed in
:class:`MujocoArm` and :class:`MujocoParams`.

State x = (q1, q2, qdot1, qdot2, a1..a6) in R^10 [rad, rad/s, 1], a = ``data.act``.
A learned model sees (q, qdot, a) -> qddot; qddot does not depend on u directly, and
the activation update is known analytically (:meth:`MujocoArm.activation_step`).
Input checks, kinematics, the field torque J^T F, joint limits and motor noise are
those of every plant (:class:`arm_models._plant.PlantBase`).
"""
from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

from ilqg_ld.validation import (
    as_float_array,
    check_choice,
    check_real,
    check_trailing_dim,
)

from ._fields import as_field
from ._kawato import KawatoParams
from ._mujoco_model import (
    MujocoParams,
    build_mjcf,
    calibrated_peak_forces,
    load_model,
    mujoco_inertials,
    passive_muscle_energy,
)
from ._mjcf_arm import MjcfArmMixin
from ._plant import CONTROL_BOUNDS, PlantBase, broadcast_leading, check_activation_range

__all__ = ["MujocoArm", "MjcfArm", "MujocoParams", "mujoco_inertials", "calibrated_peak_forces"]


class MujocoArm(PlantBase):
    """The planar 2-link, 6-muscle arm simulated by MuJoCo (see module docstring).

    Parameters
    ----------
    params : MujocoParams, KawatoParams or str, optional
        Model parameters; a KawatoParams or a Kawato preset name (``"kawato_howard"``,
        ``"kawato_pyarm"``) is wrapped as ``MujocoParams(kawato=...)``.
    xml : str or os.PathLike, optional
        A user's MJCF instead of the package's own model: ``MujocoArm(xml=...,
        hand_site=..., joints=..., gravity=...)`` returns an ``MjcfArm`` (a subclass;
        see its documentation for the keywords), the plant of any planar two-joint
        muscle arm.
    **options
        With ``xml``: the keywords of :class:`MjcfArm` (``hand_site``, ``joints``,
        ``gravity``, ``q0``, ``motor_noise``, ``control_bounds``, ``n_threads``,
        ``jacobian``, ``initial_controls``).
    control_bounds : {"clip", "raise"}, default="clip"
        Commands outside [0, 1]: clipped (as MuJoCo's ``ctrlrange`` does) or rejected
        with ValueError. NaN/inf is always rejected.

    Attributes
    ----------
    model : mujoco.MjModel
        The compiled model (owned; do not modify). ``xml`` holds its MJCF text.
    rigid_body : RigidBody2Link
        Analytic kinematics/inertia with the same l1, l2 and a1..a3.

    Notes
    -----
    **State** x = (q1, q2, qdot1, qdot2, a1..a6), n_x = 10 [rad, rad/s, 1], with
    a = MuJoCo's ``data.act`` in [0, 1] (entries outside are clipped on input).
    :meth:`full_state` lifts a 4-D (q, qdot) state. **What a learned model must see:**
    (q, qdot, a) -> qddot (:meth:`acceleration`), with the activation dynamics kept
    analytic (:meth:`activation_step`, exact MuJoCo update).

    **Integrator.** ``step(X, U, dt)`` runs n = ceil(dt / params.timestep) MuJoCo
    ``mj_step`` substeps of h = dt / n (2 x 5 ms for dt = 10 ms) with u held; MuJoCo's
    Euler integrates activations explicitly (then clamps them to [0, 1]), velocities
    semi-implicitly with implicit joint damping, positions with the new velocities.
    Each call starts from the given state with zero solver warm-start, so ``step`` is a
    deterministic function of (x, u, dt).

    **Fields** act as ``qfrc_applied = J(q)^T F(p, pdot, t)`` with the analytic hand
    Jacobian (equal to ``mj_jacSite`` at the hand site), re-evaluated at every substep
    (time t + k h) - the same tau_ext = J^T F as the analytic plants.

    **Derivatives.** There is no symbolic form (:meth:`casadi_dynamics` raises);
    :meth:`linearize` gives discrete (A, B) by ``mujoco.mjd_transitionFD``.

    **Threads and copies.** One ``MjData`` scratch buffer per object: not
    thread-safe; use one plant per thread. Pickling (and ``copy.deepcopy``) stores
    the parameters and rebuilds the model.

    Examples
    --------
    >>> import arm_models, numpy as np
    >>> arm = arm_models.MujocoArm()
    >>> x = arm.default_state()                          # (q0, 0, a = 0), shape (10,)
    >>> x1 = arm.step(x, np.full(6, 0.3), 0.01)
    >>> x1.shape, bool(np.allclose(x1[4:], arm.activation_step(x[4:], np.full(6, 0.3), 0.01)))
    ((10,), True)
    """

    name = "mujoco"
    n_q = 2
    n_u = 6
    n_act = 6
    n_x = 10
    _unstable_hint = "the step is unstable (reduce dt or params.timestep)"

    def __new__(cls, params=None, **options):
        # MujocoArm(xml=...) is a user's MJCF: the MjcfArm subclass (arm_models._mjcf_arm)
        if cls is MujocoArm and options.get("xml") is not None:
            return super().__new__(MjcfArm)
        return super().__new__(cls)

    def __init__(self, params=None, *, control_bounds: str = "clip", xml=None):
        if xml is not None:  # only reached if __new__ was bypassed
            raise TypeError("MujocoArm(xml=...) builds an arm_models.MjcfArm")
        if params is None:
            params = MujocoParams()
        elif isinstance(params, str):
            params = MujocoParams(kawato=KawatoParams.from_preset(params))
        elif isinstance(params, KawatoParams):
            params = MujocoParams(kawato=params)
        elif not isinstance(params, MujocoParams):
            raise TypeError(f"params must be MujocoParams, KawatoParams or a preset name, "
                            f"got {type(params).__name__}")
        self.params = params
        self.control_bounds = check_choice(control_bounds, "control_bounds", CONTROL_BOUNDS)
        self._build()

    def _build(self):
        import mujoco

        self._mj = mujoco
        p = self.params
        kp = p.kawato
        self.rigid_body = p.rigid_body()
        self.xml = build_mjcf(p)
        self.model = load_model(self.xml)
        self._data = mujoco.MjData(self.model)
        self._hand_site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "hand")
        self._init_control_bounds()
        self._A = np.asarray(kp.moment_arms)
        self._tau_act, self._tau_deact = p.timeconst
        self._rigid_model = None  # built on first use of rigid_body_acceleration
        self._warn_names = ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS")
        self._warn_idx = np.array([int(getattr(mujoco.mjtWarning, w)) for w in self._warn_names])

    def __getstate__(self):
        return {"params": self.params, "control_bounds": self.control_bounds}

    def __setstate__(self, state):
        self.params = state["params"]
        self.control_bounds = state["control_bounds"]
        self._build()

    def __repr__(self) -> str:
        p = self.params
        return (f"MujocoArm(preset={p.preset!r}, integrator={p.integrator!r}, "
                f"timestep={p.timestep})")

    # ------------------------------------------------------------ validation
    def _check_state(self, X, name="X") -> np.ndarray:
        X = as_float_array(X, name)
        if X.ndim == 0 or X.shape[-1] != self.n_x:
            hint = (" (a 4-D (q, qdot) state? use MujocoArm.full_state)"
                    if X.ndim and X.shape[-1] == 4 else "")
            raise ValueError(f"trailing dimension of {name} must be {self.n_x} "
                             f"(q, qdot, activations), got shape {X.shape}{hint}")
        check_activation_range(X[..., 4:], f"{name}[..., 4:] (activations)")
        if np.any(X[..., 4:] < 0.0) or np.any(X[..., 4:] > 1.0):  # within the slack
            X = X.copy()
            np.clip(X[..., 4:], 0.0, 1.0, out=X[..., 4:])
        return X

    @staticmethod
    def _broadcast(named, tails):
        """Broadcast leading axes of (name, array) pairs; arrays flattened to (N, *tail)."""
        lead = broadcast_leading(named, tails)
        flat = [np.broadcast_to(a, lead + a.shape[a.ndim - t:]).reshape((-1,) + a.shape[a.ndim - t:])
                for (_, a), t in zip(named, tails)]
        return lead, flat

    # ------------------------------------------------------------ MuJoCo core
    def _load(self, x, u):
        d = self._data
        d.time = 0.0
        d.qpos[:] = x[0:2]
        d.qvel[:] = x[2:4]
        d.act[:] = x[4:10]
        d.ctrl[:] = u
        d.qacc_warmstart[:] = 0.0
        d.qfrc_applied[:] = 0.0

    def _apply_field(self, field, t):
        d = self._data
        d.qfrc_applied[:] = self._field_torque(np.array(d.qpos), np.array(d.qvel), field, t)

    def _n_sub(self, dt):
        # ceil with a tolerance so that dt = 2 * timestep gives exactly 2 substeps
        n = max(1, int(math.ceil(dt / self.params.timestep - 1e-9)))
        return n, dt / n

    def _mark_warnings(self):
        """Remember MuJoCo's divergence-warning counters (compared by _check_warnings)."""
        self._warn0 = np.array(self._data.warning.number)[self._warn_idx]

    def _check_warnings(self, what):
        grown = np.array(self._data.warning.number)[self._warn_idx] > self._warn0
        if np.any(grown):
            code = self._warn_names[int(np.argmax(grown))]
            raise FloatingPointError(
                f"{what}: MuJoCo reported {code} (the simulation diverged); "
                "reduce dt or params.timestep, or check the state for extreme velocities")

    def _step_one(self, x, u, n, h, field, t):
        """Advance the scratch data from (x, u) by n substeps; returns nothing."""
        mj, m, d = self._mj, self.model, self._data
        self._load(x, u)
        for k in range(n):
            if not field.is_null:
                self._apply_field(field, t + k * h)
            mj.mj_step(m, d)

    def _read_state(self, out):
        d = self._data
        out[0:2] = d.qpos
        out[2:4] = d.qvel
        out[4:10] = d.act

    # ------------------------------------------------------------- protocol
    def dynamics(self, X, U, field=None, t=0.0) -> np.ndarray:
        """Continuous-time state derivative from ``mj_forward``.

        Parameters
        ----------
        X : array_like, shape (..., 10)
            States (q [rad], qdot [rad/s], a [0, 1]).
        U : array_like, shape (..., 6)
            Muscle commands in [0, 1] (clipped or rejected, see ``control_bounds``).
        field : Field, optional
            Hand force field; None means no field.
        t : float or array_like, default=0.0
            Time within the trial [s], passed to the field.

        Returns
        -------
        ndarray, shape (..., 10)
            xdot = (qdot [rad/s], qddot [rad/s^2], adot [1/s]); qddot includes the
            joint-limit constraint forces.

        Raises
        ------
        ValueError
            On non-finite input, wrong trailing dimensions, non-broadcasting leading
            dimensions, or out-of-bound controls with ``control_bounds='raise'``.
        TypeError
            If ``field`` is not a Field.
        """
        X = self._check_state(X)
        U = self._check_controls(U)
        t = as_float_array(t, "t")
        field = as_field(field)
        lead, (Xf, Uf, tf) = self._broadcast([("X", X), ("U", U), ("t", t)], (1, 1, 0))
        mj, m, d = self._mj, self.model, self._data
        out = np.empty((Xf.shape[0], self.n_x))
        self._mark_warnings()
        for i in range(Xf.shape[0]):
            self._load(Xf[i], Uf[i])
            if not field.is_null:
                self._apply_field(field, tf[i])
            mj.mj_forward(m, d)
            out[i, 0:2] = d.qvel
            out[i, 2:4] = d.qacc
            out[i, 4:10] = d.act_dot
        self._check_warnings("dynamics")
        return self._check_finite_result(out.reshape(lead + (self.n_x,)), "dynamics")

    def acceleration(self, q, qdot, a, field=None, t=0.0) -> np.ndarray:
        """Joint accelerations qddot (..., 2) [rad/s^2] from (q, qdot, a): the learned map.

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad], velocities [rad/s].
        a : array_like, shape (..., 6)
            Activations [0, 1]. The command does not enter: MuJoCo's muscle force uses
            the current activation (``actearly`` off).
        field : Field, optional
            Hand force field.
        t : float or array_like, default=0.0
            Time within the trial [s].
        """
        lead, (qf, qdf, af) = self._check_qqa(q, qdot, a)
        X = np.concatenate([qf, qdf, af], axis=-1)
        t = np.broadcast_to(as_float_array(t, "t"), lead).reshape(-1)
        qdd = self.dynamics(X, np.zeros((X.shape[0], self.n_u)), field, t)[:, 2:4]
        return qdd.reshape(lead + (2,))

    def step(self, X, U, dt, field=None, t=0.0, *, _check: bool = True) -> np.ndarray:
        """One control step of length ``dt`` with MuJoCo's integrator (u held).

        Parameters
        ----------
        X : array_like, shape (..., 10)
            States at time ``t``.
        U : array_like, shape (..., 6)
            Commands, held constant over the step.
        dt : float
            Step length [s], > 0; split into ceil(dt / params.timestep) substeps.
        field : Field, optional
            Hand force field, re-evaluated at every substep; None means no field.
        t : float or array_like, default=0.0
            Time within the trial at the start of the step [s].

        Returns
        -------
        ndarray, shape (..., 10)
            States at ``t + dt``.

        Raises
        ------
        ValueError, TypeError
            As for :meth:`dynamics`; also for ``dt <= 0``.
        FloatingPointError
            If MuJoCo diverges (never returned silently as NaN or a reset state).
        """
        if _check:
            X = self._check_state(X)
            U = self._check_controls(U)
            dt = check_real(dt, "dt", low=0.0, low_open=True)
        t = as_float_array(t, "t")
        field = as_field(field)
        n, h = self._n_sub(dt)
        self.model.opt.timestep = h
        if X.ndim == 1 and U.ndim == 1 and t.ndim == 0:  # fast path: one sample
            out = np.empty(self.n_x)
            self._mark_warnings()
            self._step_one(X, U, n, h, field, float(t))
            self._read_state(out)
            self._check_warnings("step")
            return self._check_finite_result(out, "step")
        lead, (Xf, Uf, tf) = self._broadcast([("X", X), ("U", U), ("t", t)], (1, 1, 0))
        out = np.empty((Xf.shape[0], self.n_x))
        self._mark_warnings()
        for i in range(Xf.shape[0]):
            self._step_one(Xf[i], Uf[i], n, h, field, tf[i])
            self._read_state(out[i])
        self._check_warnings("step")
        return self._check_finite_result(out.reshape(lead + (self.n_x,)), "step")

    def rollout(self, x0, U, dt, field=None, t0=0.0) -> np.ndarray:
        """Open-loop rollout, equal to repeated :meth:`step`.

        Parameters
        ----------
        x0 : array_like, shape (..., 10)
            Initial state(s).
        U : array_like, shape (..., T, 6)
            Command sequence (leading axes broadcast with ``x0``'s).
        dt : float
            Step length [s].
        field : Field, optional
            Hand force field; None means no field.
        t0 : float, default=0.0
            Time of ``x0`` within the trial [s].

        Returns
        -------
        ndarray, shape (..., T+1, 10)
            States, ``X[..., 0, :] = x0``.
        """
        x0, U, dt, t0 = self._check_rollout_args(x0, U, dt, t0)
        field = as_field(field)
        lead, (Xf, Uf) = self._broadcast([("x0", x0), ("U", U)], (1, 2))
        T = U.shape[-2]
        n, h = self._n_sub(dt)
        self.model.opt.timestep = h
        out = np.empty((Xf.shape[0], T + 1, self.n_x))
        out[:, 0] = Xf
        self._mark_warnings()
        for i in range(Xf.shape[0]):
            for k in range(T):
                self._step_one(out[i, k], Uf[i, k], n, h, field, t0 + k * dt)
                self._read_state(out[i, k + 1])
        self._check_warnings("rollout")
        return self._check_finite_result(out.reshape(lead + (T + 1, self.n_x)), "rollout")

    def linearize(self, X, U, dt, field=None, t=0.0, *, eps: float = 1e-6,
                  centered: bool = True):
        """Discrete Jacobians of :meth:`step` along a trajectory, by finite differences.

        Without a field each substep is differentiated by ``mujoco.mjd_transitionFD``
        and the substep Jacobians are chained (A = A_n ... A_1,
        B = sum_j A_n ... A_{j+1} B_j), since u is held over the step. With a field
        (whose force MuJoCo's finite differences would hold fixed) :meth:`step` itself
        is differenced, one-sided at the bounds of u and a.

        Parameters
        ----------
        X : array_like, shape (T+1, 10) or (T, 10)
            Nominal states; the last row of a (T+1)-row array is not used.
        U : array_like, shape (T, 6)
            Nominal commands.
        dt : float
            Step length [s], as in :meth:`step`.
        field : Field, optional
            Hand force field included in the derivatives (planners normally do not
            know it; leave None for the non-learned baseline).
        t : float or array_like, shape (T,), default=0.0
            Trial time [s] of ``X[0]`` (then knot k is at t + k dt), or of every knot;
            only time-varying fields use it.
        eps : float, default=1e-6
            Finite-difference step (state and control units).
        centered : bool, default=True
            Central (True) or forward differences.

        Returns
        -------
        A : ndarray, shape (T, 10, 10)
            d x_{k+1} / d x_k (tangent space of q equals q for hinges).
        B : ndarray, shape (T, 10, 6)
            d x_{k+1} / d u_k.

        Raises
        ------
        ValueError
            On bad shapes/values, as for :meth:`step`.
        """
        U = self._check_controls(U)
        if U.ndim != 2:
            raise ValueError(f"U must have shape (T, {self.n_u}), got {U.shape}")
        T = U.shape[0]
        X = self._check_state(X)
        if X.ndim != 2 or X.shape[0] not in (T, T + 1):
            raise ValueError(f"X must have shape (T+1, {self.n_x}) or (T, {self.n_x}) with "
                             f"T = {T} from U, got {X.shape}")
        dt = check_real(dt, "dt", low=0.0, low_open=True)
        t = as_float_array(t, "t")
        if t.ndim == 0:
            t = float(t) + dt * np.arange(T)
        elif t.shape != (T,):
            raise ValueError(f"t must be a float or have shape ({T},), got {t.shape}")
        eps = check_real(eps, "eps", low=0.0, low_open=True)
        field = as_field(field)
        if not field.is_null:
            return self._linearize_by_steps(X[:T], U, dt, field, t, eps, centered)
        mj, m, d = self._mj, self.model, self._data
        n, h = self._n_sub(dt)
        m.opt.timestep = h
        nx = self.n_x
        A = np.empty((T, nx, nx))
        B = np.empty((T, nx, self.n_u))
        Aj = np.empty((nx, nx))
        Bj = np.empty((nx, self.n_u))
        self._mark_warnings()
        for k in range(T):
            self._load(X[k], U[k])
            Ak, Bk = np.eye(nx), np.zeros((nx, self.n_u))
            for j in range(n):
                mj.mjd_transitionFD(m, d, eps, bool(centered), Aj, Bj, None, None)
                Ak = Aj @ Ak
                Bk = Aj @ Bk + Bj
                if j < n - 1:
                    mj.mj_step(m, d)
            A[k], B[k] = Ak, Bk
        self._check_warnings("linearize")
        return self._check_finite_result(A, "linearize"), self._check_finite_result(B, "linearize")

    def _linearize_by_steps(self, X, U, dt, field, t, eps, centered):
        """Differences of :meth:`step` itself (t the (T,) knot times), column by column."""
        T, nx = X.shape[0], self.n_x
        J = np.empty((T, nx, nx + self.n_u))
        tk = t
        Z = np.concatenate([X, U], axis=1)
        for i in range(nx + self.n_u):
            up = np.full(T, eps)
            dn = np.full(T, eps if centered else 0.0)
            if i >= 4:  # activations and commands live in [0, 1]
                up, dn = _one_sided(Z[:, i], up, dn, eps, 0.0, 1.0)
            Zp, Zm = Z.copy(), Z.copy()
            Zp[:, i] += up
            Zm[:, i] -= dn
            fp = self.step(Zp[:, :nx], Zp[:, nx:], dt, field, tk, _check=False)
            fm = self.step(Zm[:, :nx], Zm[:, nx:], dt, field, tk, _check=False)
            J[:, :, i] = (fp - fm) / (up + dn)[:, None]
        return J[:, :, :nx], J[:, :, nx:]

    # ---------------------------------------------------- activation dynamics
    def activation_derivative(self, a, u) -> np.ndarray:
        """MuJoCo's muscle activation dynamics adot(a, u) (Millard et al. 2013).

        adot = (u - a) / tau with tau = tau_act (0.5 + 1.5 a) if u > a, else
        tau_deact / (0.5 + 1.5 a) (``params.timeconst``, default (0.01, 0.04) s); u and
        the a inside tau are clamped to [0, 1], exactly as ``mju_muscleDynamics``.

        Parameters
        ----------
        a : array_like, shape (..., 6)
            Activations [0, 1].
        u : array_like, shape (..., 6)
            Commands [0, 1].

        Returns
        -------
        ndarray, shape (..., 6)
            adot [1/s].
        """
        a = self._check_activations(a)
        u = self._check_controls(u, "u")
        return self._adot(a, u)

    def _adot(self, a, u):
        ac = np.clip(a, 0.0, 1.0)
        du = np.clip(u, 0.0, 1.0) - a
        tau = np.where(du > 0, self._tau_act * (0.5 + 1.5 * ac),
                       self._tau_deact / (0.5 + 1.5 * ac))
        return du / tau

    def activation_step(self, a, u, dt) -> np.ndarray:
        """The activation update of :meth:`step`, in closed form.

        The same ceil(dt / params.timestep) substeps of h as :meth:`step`, each
        a <- clip(a + h adot(a, u), 0, 1) (MuJoCo's explicit activation update with
        ``actlimited``). A planner on a learned (q, qdot, a) -> qddot model uses this
        for the activation part of the state; do not Euler-integrate
        :meth:`activation_derivative` over dt = 10 ms (tau_act is 5 ms at a = 0).

        Parameters
        ----------
        a : array_like, shape (..., 6)
            Activations at the start of the step [0, 1].
        u : array_like, shape (..., 6)
            Commands held over the step [0, 1].
        dt : float
            Step length [s].

        Returns
        -------
        ndarray, shape (..., 6)
            Activations after the step.
        """
        return self._activation_walk(a, u, dt)[0]

    def _activation_walk(self, a, u, dt):
        """(activations after the step, mean of the substeps' start activations), (..., 6);
        checks a, u and dt first."""
        a = self._check_activations(a)
        u = self._check_controls(u, "u")
        n, h = self._n_sub(check_real(dt, "dt", low=0.0, low_open=True))
        a = np.clip(a, 0.0, 1.0)
        total = np.zeros(np.broadcast_shapes(a.shape, u.shape))
        for _ in range(n):
            total = total + a
            a = np.clip(a + h * self._adot(a, u), 0.0, 1.0)
        return a, total / n

    def force_activation(self, a, u, dt) -> np.ndarray:
        """Mean activation at which one :meth:`step` of ``dt`` evaluates muscle forces.

        MuJoCo computes each substep's actuator force from the activation at the
        substep's start and then updates it (``actearly`` off), so over the
        ceil(dt / params.timestep) substeps of :meth:`step` the force sees the
        mean of those activations. At dt = 10 ms (2 substeps) a command moves
        the activation within the step (tau_act is 5 ms at a = 0), so the step's
        mean acceleration depends on u as well as on the start activation: the
        learned model is fed this mean instead of ``a``
        (``ilqg_ld.LearnedDynamics``; MuJoCo's muscle force is linear in the
        activation, so the mean is what the force sees).

        Parameters
        ----------
        a : array_like, shape (..., 6)
            Activations at the start of the step [0, 1].
        u : array_like, shape (..., 6)
            Commands held over the step [0, 1].
        dt : float
            Step length [s].

        Returns
        -------
        ndarray, shape (..., 6)
            The mean activation [0, 1].
        """
        return self._activation_walk(a, u, dt)[1]

    def position_weight(self, dt) -> float:
        """Weight c of the acceleration in one step's position increment.

        MuJoCo's integrators update the positions with the new velocities, so
        n substeps with a constant acceleration qddot give
        q+ = q + dt qdot + c dt^2 qddot with c = (n + 1) / (2n) (0.75 at
        dt = 10 ms). A learned model that predicts the step's mean acceleration
        (qdot+ - qdot) / dt uses c to reproduce the step's positions
        (``ilqg_ld.LearnedDynamics``).

        Parameters
        ----------
        dt : float
            Step length [s], > 0.

        Returns
        -------
        float
            c, dimensionless.
        """
        n, _ = self._n_sub(check_real(dt, "dt", low=0.0, low_open=True))
        return (n + 1) / (2 * n)

    # -------------------------------------------------------------- muscles
    def _check_qqa(self, q, qdot, a):
        q, qdot = self._check_joint(q, "q"), self._check_joint(qdot, "qdot")
        a = self._check_activations(a)
        a = np.clip(a, 0.0, 1.0)
        return self._broadcast([("q", q), ("qdot", qdot), ("a", a)], (1, 1, 1))

    def _actuation(self, q, qdot, a):
        lead, (qf, qdf, af) = self._check_qqa(q, qdot, a)
        mj, m, d = self._mj, self.model, self._data
        tau = np.empty((qf.shape[0], 2))
        force = np.empty((qf.shape[0], self.n_u))
        for i in range(qf.shape[0]):
            self._load(np.concatenate([qf[i], qdf[i], af[i]]), np.zeros(self.n_u))
            mj.mj_forward(m, d)
            tau[i] = d.qfrc_actuator
            force[i] = -d.actuator_force
        return tau.reshape(lead + (2,)), force.reshape(lead + (self.n_u,))

    def joint_torques(self, q, qdot, a) -> np.ndarray:
        """Muscle joint torques from MuJoCo (``qfrc_actuator``).

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad], velocities [rad/s].
        a : array_like, shape (..., 6)
            Muscle **activations** [0, 1] (MuJoCo's force depends on the activation
            state, not on the command; in steady state a = u).

        Returns
        -------
        ndarray, shape (..., 2)
            (shoulder, elbow) torques [N m], flexion positive; includes the passive
            muscle forces beyond optimal length.
        """
        return self._actuation(q, qdot, a)[0]

    def muscle_forces(self, q, qdot, a) -> np.ndarray:
        """Muscle forces (pulling positive) (..., 6) [N]; arguments as :meth:`joint_torques`."""
        return self._actuation(q, qdot, a)[1]

    def mechanical_energy(self, X) -> np.ndarray:
        """Kinetic plus passive-muscle elastic energy (...,) [J].

        E = 0.5 qdot^T M(q) qdot + sum_i V_i(l_i(q)) with V_i the potential of MuJoCo's
        passive muscle force (:func:`passive_muscle_energy`). With a = 0, u = 0 and no
        field only joint damping does work, so E is non-increasing while the arm stays
        inside its joint limits (the soft limit constraints are not included).

        Parameters
        ----------
        X : array_like, shape (..., 10)
            States.
        """
        X = self._check_state(X)
        q, qdot = X[..., :2], X[..., 2:4]
        lengths = -q @ self._A.T
        V = passive_muscle_energy(lengths, self.model.actuator_lengthrange,
                                  self.model.actuator_gainprm[:, 2], self.params.muscle_range)
        return self.rigid_body.kinetic_energy(q, qdot) + V.sum(axis=-1)

    # ------------------------------------------------------------- rigid body
    def rigid_body_acceleration(self, q, qdot, tau) -> np.ndarray:
        """Forward dynamics of the MJCF rigid body alone, driven by joint torques.

        Muscles (actuation), joint damping and joint limits are switched off in a
        private copy of the model; ``tau`` enters as ``qfrc_applied``. This is the
        "muscles replaced by direct joint torques" check of the MJCF inertials
        against the analytic M(q)^-1 (tau - C).

        Parameters
        ----------
        q, qdot : array_like, shape (..., 2)
            Joint angles [rad], velocities [rad/s].
        tau : array_like, shape (..., 2)
            Joint torques [N m].

        Returns
        -------
        ndarray, shape (..., 2)
            qddot [rad/s^2].
        """
        mj = self._mj
        q, qdot = self._check_joint(q, "q"), self._check_joint(qdot, "qdot")
        tau = self._check_joint(tau, "tau")
        lead, (qf, qdf, tf) = self._broadcast([("q", q), ("qdot", qdot), ("tau", tau)],
                                              (1, 1, 1))
        if self._rigid_model is None:
            m = load_model(self.xml)
            flags = mj.mjtDisableBit
            off = int(flags.mjDSBL_ACTUATION) | int(flags.mjDSBL_CONSTRAINT)
            for name in ("mjDSBL_DAMPER", "mjDSBL_SPRING", "mjDSBL_PASSIVE"):
                if hasattr(flags, name):  # MuJoCo 3.x names vary
                    off |= int(getattr(flags, name))
            m.opt.disableflags |= off
            self._rigid_model = (m, mj.MjData(m))
        m, d = self._rigid_model
        out = np.empty((qf.shape[0], 2))
        for i in range(qf.shape[0]):
            d.qpos[:], d.qvel[:], d.qfrc_applied[:] = qf[i], qdf[i], tf[i]
            mj.mj_forward(m, d)
            out[i] = d.qacc
        return out.reshape(lead + (2,))

    # ---------------------------------------------------------- states, misc
    def full_state(self, x, a=0.0) -> np.ndarray:
        """Lift (q, qdot) states (..., 4) to (..., 10) with activations ``a`` [0, 1]."""
        x = as_float_array(x, "x")
        check_trailing_dim(x, 4, "x")
        a = np.clip(as_float_array(a, "a"), 0.0, 1.0)
        a = np.broadcast_to(a, x.shape[:-1] + (self.n_act,))
        return np.concatenate([x, a], axis=-1)

    def casadi_dynamics(self, dt, field=None, t=0.0):
        """Not available: MuJoCo has no symbolic form.

        Parameters
        ----------
        dt : float
            Time step [s] (accepted for the :class:`Plant` signature; unused).
        field : Field or None, default=None
            External hand force field (unused).
        t : float, default=0.0
            Time within the trial [s] (unused).

        Raises
        ------
        NotImplementedError
            Always. Use :meth:`linearize` (``mujoco.mjd_transitionFD``) for derivatives,
            e.g. ``ilqg_ld.Problem(..., linearize=...)``, or plan on an analytic or
            learned model.
        """
        raise NotImplementedError(
            "MujocoArm has no casadi (symbolic) form: MuJoCo is a numerical simulator. Use "
            "MujocoArm.linearize(X, U, dt) for finite-difference Jacobians "
            "(mujoco.mjd_transitionFD) with ilqg_ld.Problem(linearize=...), or plan on an "
            "analytic (KawatoArm, TodorovLiArm) or learned model.")

    def config(self) -> dict:
        """JSON-serialisable plant description (parameters and derived model values)."""
        import mujoco

        m = self.model
        inert = mujoco_inertials(self.rigid_body, self.params.forearm_com,
                                 self.params.upper_arm_com, self.params.kawato.m1)
        return {"plant": self.name, "mujoco_version": mujoco.__version__,
                "params": asdict(self.params), "control_bounds": self.control_bounds,
                "peak_force": m.actuator_gainprm[:, 2].tolist(),
                "lengthrange": m.actuator_lengthrange.tolist(),
                "body_mass": inert["mass"].tolist(), "body_com": inert["com"].tolist(),
                "body_izz": inert["izz"].tolist()}

def _one_sided(z, up, dn, eps, lo, hi):
    """Difference steps (up, dn) >= 0 that keep z + up <= hi and z - dn >= lo.

    Step and MuJoCo clip u and a to [0, 1], so a difference across a bound would
    see half the slope; next to a bound the difference is taken one-sided inward.
    """
    up, dn = up.copy(), dn.copy()
    high = z + up > hi
    up[high], dn[high] = 0.0, eps
    low = z - dn < lo
    up[low], dn[low] = eps, 0.0
    return up, dn


class MjcfArm(MjcfArmMixin, MujocoArm):
    __doc__ = MjcfArmMixin.__doc__
