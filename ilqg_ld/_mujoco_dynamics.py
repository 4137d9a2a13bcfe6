"""Discrete dynamics of any MuJoCo model with hinge and slide joints, for iLQG.

State x = (qpos, qvel, act), n_x = nq + nv + na, controls u = ``ctrl`` (n_u = nu).
One control step of length dt runs n equal MuJoCo substeps of h = dt / n with u
held, each control step starting from zero solver warm-start and no applied
forces, so the step is a deterministic function of (x, u). Controls bounded by
``ctrlrange`` become the solver's box bounds. Derivatives are MuJoCo's finite
differences ``mjd_transitionFD`` at every substep, chained over the step
(A = A_n ... A_1, B = sum_j A_n ... A_{j+1} B_j, since u is held): the discrete
linearisation that iLQG needs (Li & Todorov 2004, eq. 3; Tassa, Erez & Todorov
2012, sec. II).

Free and ball joints are refused: their qpos holds quaternions (nq != nv), so the
state would not be a vector space and the Jacobians would live in the tangent space.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ._problem import Problem
from .validation import as_float_array, check_int, check_real

__all__ = ["MujocoDynamics", "HoldControls", "mujoco_problem", "load_mjcf"]

_JOINT_TYPES = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}
#: actuator dynamics whose steady state under a held control is act = ctrl (mjtDyn:
#: none 0 has no state; filter 2, filterexact 3 and muscle 4 relax to ctrl)
_STEADY_DYN = {0: "none", 2: "filter", 3: "filterexact", 4: "muscle"}
_DYN_NAMES = {0: "none", 1: "integrator", 2: "filter", 3: "filterexact", 4: "muscle", 5: "user"}


class HoldControls(NamedTuple):
    """Static-equilibrium controls of a posture (:meth:`MujocoDynamics.hold_controls`).

    Attributes
    ----------
    u : ndarray, shape (n_u,)
        Controls within ``ctrlrange``: the minimum-norm ones among those whose steady-state
        actuator forces come closest (least squares) to cancelling gravity and the passive
        forces at the posture.
    act : ndarray, shape (na,)
        The steady-state actuator activations under ``u`` (act = u for the actuators with
        a state).
    residual : ndarray, shape (nv,)
        Generalized force the actuators cannot supply [N or N m]: (needed) - (supplied).
        Zero (to rounding) when the posture can be held.
    feasible : bool
        Whether ``max |residual|`` is within 1e-6 of the needed force's scale (the
        posture can be held within ``ctrlrange``).
    """

    u: np.ndarray
    act: np.ndarray
    residual: np.ndarray
    feasible: bool


def load_mjcf(source):
    """Compile an MJCF model from a file path or XML text.

    Parameters
    ----------
    source : str, os.PathLike or mujoco.MjModel
        Path of an ``.xml`` file (its ``<include>`` and mesh paths are resolved
        relative to it), MJCF text (a string starting with ``<``), or an already
        compiled model (returned as is).

    Returns
    -------
    mujoco.MjModel

    Raises
    ------
    FileNotFoundError
        If a path is given that does not exist.
    ValueError
        If MuJoCo cannot compile the model (its message is included).
    TypeError
        On another type.
    """
    import mujoco

    if isinstance(source, mujoco.MjModel):
        return source
    if not isinstance(source, (str, os.PathLike)):
        raise TypeError(f"xml must be a path, MJCF text or a mujoco.MjModel, "
                        f"got {type(source).__name__}")
    text = os.fspath(source)
    try:
        if text.lstrip().startswith("<"):
            return mujoco.MjModel.from_xml_string(text)
        path = Path(text).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"xml: no such MJCF file {text!r}")
        return mujoco.MjModel.from_xml_path(os.fspath(path))
    except ValueError as exc:  # MuJoCo's compile errors
        raise ValueError(f"xml: MuJoCo could not compile the model: {exc}") from None


def _no_contacts_possible(model) -> bool:
    """True if no geom pair can ever collide (no explicit pairs, no contype/conaffinity match)."""
    if model.npair:
        return False
    ct = np.asarray(model.geom_contype)
    ca = np.asarray(model.geom_conaffinity)
    if ct.size == 0:
        return True
    return not bool(np.any((ct[:, None] & ca[None, :]) != 0))


class MujocoDynamics:
    """The control step of a MuJoCo model as a vectorised discrete map with Jacobians.

    Parameters
    ----------
    model : mujoco.MjModel, str or os.PathLike
        The model, or an MJCF path / XML text (:func:`load_mjcf`). A private copy is
        kept (its ``opt.timestep`` is set to the substep h); the argument is not modified.
    dt : float, optional
        Control step [s], > 0; default the model's ``opt.timestep`` (one substep).
    substeps : int, optional
        Substeps per control step (>= 1); default ceil(dt / opt.timestep), so that
        the substep h = dt / substeps never exceeds the model's own timestep.
    fd_eps : float, default=1e-6
        Finite-difference step of ``mjd_transitionFD`` (state and control units).
    centered : bool, default=True
        Central (True) or forward differences in :meth:`linearize`.
    jacobian : {"chained", "frozen"}, default="chained"
        ``"chained"``: ``mjd_transitionFD`` at every substep of the nominal step, chained
        (the Jacobian of the step, up to finite-difference error). ``"frozen"``: one
        ``mjd_transitionFD`` at the step's start, used for all n substeps
        (A = A_1^n, B = sum_{j<n} A_1^j B_1): n times cheaper, an approximation whose
        error grows with the change of the substep Jacobian over one control step. The
        step itself (and so every cost the solver compares) is exact either way.
    n_threads : int, default=1
        Threads for batched steps (``mujoco.rollout``) and for :meth:`linearize`
        (time steps split over threads, one ``MjData`` each). 1 runs everything in the
        calling thread.
    disable_contacts : {"auto", True, False}, default="auto"
        ``"auto"`` switches MuJoCo's contact detection off when the model has no
        explicit contact pairs and no geom pair whose contype/conaffinity match (no
        contact can ever form, so the dynamics are unchanged); True always, False never.
        MuJoCo's auto-reset on divergence is always switched off in the copy, so that a
        diverged step raises instead of returning a silently reset state.

    Attributes
    ----------
    model : mujoco.MjModel
        The private copy that is stepped (do not modify).
    n_x, n_u : int
        nq + nv + na and nu.
    nq, nv, na : int
    u_min, u_max : ndarray, shape (n_u,)
        ``ctrlrange`` of actuators with limited controls, else -inf / +inf (read-only).
    dt, h : float
        Control step and substep [s].
    n_substeps : int
    joint_names, actuator_names : tuple of str

    Raises
    ------
    ValueError
        If the model has a free or ball joint (named in the message), plugins or
        history state that the state vector would not hold, or bad ``dt``/``substeps``.

    Notes
    -----
    **Step.** ``step(X, U)`` sets qpos, qvel, act, ctrl, time = 0, zero warm-start
    and zero applied forces, then calls ``mj_step`` n times. Batches go through
    ``mujoco.rollout`` (C loop, optional threads) and are bitwise equal to stepping
    each sample alone (:meth:`step_one`). Controls outside ``ctrlrange`` are clamped by
    MuJoCo itself (for ``ctrllimited`` actuators).

    **Derivatives.** :meth:`linearize` chains ``mjd_transitionFD`` over the n substeps
    (the substep Jacobian of MuJoCo's own integrator; its control perturbations are
    one-sided at ``ctrlrange`` bounds). Knots are independent, so they are split over
    ``n_threads`` threads.

    **Threads.** One object must not be used from several threads at once (its
    ``MjData`` buffers are shared); use one per thread.
    """

    def __init__(self, model, dt=None, *, substeps=None, fd_eps: float = 1e-6,
                 centered: bool = True, jacobian: str = "chained", n_threads: int = 1,
                 disable_contacts="auto"):
        import copy

        import mujoco

        self._mj = mujoco
        m = copy.copy(load_mjcf(model))
        bad = [(m.joint(j).name or f"#{j}", _JOINT_TYPES[int(t)])
               for j, t in enumerate(m.jnt_type) if int(t) in (0, 1)]
        if bad:
            desc = ", ".join(f"{n!r} ({t})" for n, t in bad)
            raise ValueError(f"model: free and ball joints are not supported (their qpos holds "
                             f"quaternions, so x = (qpos, qvel, act) is not a vector space); "
                             f"found {desc}. Use hinge or slide joints.")
        self.nq, self.nv, self.na, self.n_u = int(m.nq), int(m.nv), int(m.na), int(m.nu)
        if self.n_u < 1:
            raise ValueError("model: has no actuators (nu = 0), so there is nothing to control")
        self.n_x = self.nq + self.nv + self.na
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._state_spec = int(spec)
        if mujoco.mj_stateSize(m, spec) != 1 + self.n_x:
            raise ValueError("model: has plugin or history state that x = (qpos, qvel, act) "
                             "would not hold; not supported")
        base = float(m.opt.timestep)
        dt = base if dt is None else check_real(dt, "dt", low=0.0, low_open=True)
        if substeps is None:
            n = max(1, int(math.ceil(dt / base - 1e-9)))
        else:
            n = check_int(substeps, "substeps", low=1)
        self.dt, self.n_substeps, self.h = float(dt), n, float(dt) / n
        m.opt.timestep = self.h
        autoreset = getattr(mujoco.mjtDisableBit, "mjDSBL_AUTORESET", None)
        if autoreset is not None:  # a diverged step must show, not be silently reset
            m.opt.disableflags |= int(autoreset)
        if disable_contacts not in ("auto", True, False):
            raise ValueError(f"disable_contacts must be 'auto', True or False, "
                             f"got {disable_contacts!r}")
        if disable_contacts is True or (disable_contacts == "auto" and _no_contacts_possible(m)):
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self.model = m
        self.fd_eps = check_real(fd_eps, "fd_eps", low=0.0, low_open=True)
        self.centered = bool(centered)
        if jacobian not in ("chained", "frozen"):
            raise ValueError(f"jacobian must be 'chained' or 'frozen', got {jacobian!r}")
        self.jacobian = jacobian
        self.n_threads = check_int(n_threads, "n_threads", low=1)
        self._data = mujoco.MjData(m)
        self._datas = [self._data] + [mujoco.MjData(m) for _ in range(self.n_threads - 1)]
        self._pool = ThreadPoolExecutor(self.n_threads) if self.n_threads > 1 else None
        self._rollout = None  # mujoco.rollout.Rollout, built on first batched step
        lim = np.asarray(m.actuator_ctrllimited, dtype=bool)
        rng = np.asarray(m.actuator_ctrlrange, dtype=np.float64)
        self.u_min = np.where(lim, rng[:, 0], -np.inf)
        self.u_max = np.where(lim, rng[:, 1], np.inf)
        self.u_min.setflags(write=False)
        self.u_max.setflags(write=False)
        S = mujoco.mjtState
        self._load_spec = int(S.mjSTATE_TIME | S.mjSTATE_QPOS | S.mjSTATE_QVEL | S.mjSTATE_ACT
                              | S.mjSTATE_WARMSTART | S.mjSTATE_CTRL | S.mjSTATE_QFRC_APPLIED
                              | S.mjSTATE_XFRC_APPLIED)
        self._read_spec = int(S.mjSTATE_QPOS | S.mjSTATE_QVEL | S.mjSTATE_ACT)
        self._load_buf = np.zeros(mujoco.mj_stateSize(m, self._load_spec))
        c0 = 1 + self.n_x + self.nv  # after time, qpos, qvel, act and the warm-start
        self._ctrl_slice = slice(c0, c0 + self.n_u)
        self.joint_names = tuple(m.joint(j).name for j in range(m.njnt))
        self.actuator_names = tuple(m.actuator(i).name for i in range(m.nu))

    def __repr__(self) -> str:
        return (f"MujocoDynamics(n_x={self.n_x}, n_u={self.n_u}, dt={self.dt:g}, "
                f"substeps={self.n_substeps}, jacobian={self.jacobian!r}, "
                f"n_threads={self.n_threads})")

    def __getstate__(self):
        raise TypeError("MujocoDynamics cannot be pickled; rebuild it from the MJCF")

    # ------------------------------------------------------------------ checks
    def _check(self, X, U):
        X = as_float_array(X, "X")
        U = as_float_array(U, "U")
        if X.ndim == 0 or X.shape[-1] != self.n_x:
            raise ValueError(f"trailing dimension of X must be n_x = {self.n_x} "
                             f"(qpos {self.nq}, qvel {self.nv}, act {self.na}), got {X.shape}")
        if U.ndim == 0 or U.shape[-1] != self.n_u:
            raise ValueError(f"trailing dimension of U must be n_u = {self.n_u}, got {U.shape}")
        try:
            lead = np.broadcast_shapes(X.shape[:-1], U.shape[:-1])
        except ValueError:
            raise ValueError(f"leading dimensions of X {X.shape} and U {U.shape} do not "
                             "broadcast") from None
        return lead, X, U

    # ------------------------------------------------------------------ core
    def load(self, d, x, u) -> None:
        """Write a state and control into ``MjData`` (the start of every step).

        Parameters
        ----------
        d : mujoco.MjData
            Data of this object's model.
        x : ndarray, shape (n_x,)
            State (qpos, qvel, act); time is set to 0, warm-start and applied forces to zero.
        u : ndarray, shape (n_u,)
            Control (``ctrl``).
        """
        buf = self._load_buf
        buf[1:1 + self.n_x] = x
        buf[self._ctrl_slice] = u
        self._mj.mj_setState(self.model, d, buf, self._load_spec)

    def read(self, d, out) -> None:
        """Copy the state of ``MjData`` into an array.

        Parameters
        ----------
        d : mujoco.MjData
            Data of this object's model.
        out : ndarray, shape (n_x,)
            C-contiguous float64 array receiving (qpos, qvel, act).
        """
        self._mj.mj_getState(self.model, d, out, self._read_spec)

    def step_one(self, x, u, perturb=None, t0: float = 0.0) -> np.ndarray:
        """One control step of one sample, in the calling thread.

        Parameters
        ----------
        x : ndarray, shape (n_x,)
        u : ndarray, shape (n_u,)
        perturb : callable, optional
            ``perturb(data, t)`` called before each substep after MuJoCo's position and
            velocity stages (``mj_step1``), with t = t0 + j h [s]; it may set
            ``data.xfrc_applied`` or ``data.qfrc_applied`` (e.g. a force field). The
            substep is then completed by ``mj_step2`` (Euler and implicit integrators).
        t0 : float, default=0.0
            Time passed to ``perturb`` at the first substep [s].

        Returns
        -------
        ndarray, shape (n_x,)
        """
        mj, m, d = self._mj, self.model, self._data
        self.load(d, np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64))
        if perturb is None:
            for _ in range(self.n_substeps):
                mj.mj_step(m, d)
        else:
            for j in range(self.n_substeps):
                mj.mj_step1(m, d)
                perturb(d, t0 + j * self.h)
                mj.mj_step2(m, d)
            d.qfrc_applied[:] = 0.0  # the batched path steps this MjData too
            d.xfrc_applied[:] = 0.0
        out = np.empty(self.n_x)
        self.read(d, out)
        return out

    def _batch(self, Xf, Uf) -> np.ndarray:
        """Step N samples (N, n_x), (N, n_u) with ``mujoco.rollout``; returns (N, n_x)."""
        from mujoco import rollout

        if self._rollout is None:
            self._rollout = rollout.Rollout(nthread=self.n_threads if self.n_threads > 1 else 0)
        N = Xf.shape[0]
        state0 = np.zeros((N, 1 + self.n_x))
        state0[:, 1:] = Xf
        ctrl = np.ascontiguousarray(np.broadcast_to(Uf[:, None, :], (N, self.n_substeps, self.n_u)))
        warm = np.zeros((N, self.nv))
        models = [self.model] * N
        st, _ = self._rollout.rollout(models, self._datas, state0, ctrl, nstep=self.n_substeps,
                                      initial_warmstart=warm, skip_checks=False)
        return st[:, -1, 1:].copy()

    def step(self, X, U, t=None) -> np.ndarray:
        """One control step for every (x, u) pair.

        Parameters
        ----------
        X : array_like, shape (..., n_x)
            States (qpos, qvel, act).
        U : array_like, shape (..., n_u)
            Controls, held over the step (leading axes broadcast with X's).
        t : ignored
            Knot index (the :class:`ilqg_ld.Problem` signature); the model is time-invariant.

        Returns
        -------
        ndarray, shape (broadcast leading, n_x)

        Raises
        ------
        ValueError
            On wrong trailing dimensions, non-broadcasting leading ones, or non-finite input.
        FloatingPointError
            If MuJoCo produced a non-finite state from finite input (a diverged step).
        """
        lead, X, U = self._check(X, U)
        Xf = np.broadcast_to(X, lead + (self.n_x,)).reshape(-1, self.n_x)
        Uf = np.broadcast_to(U, lead + (self.n_u,)).reshape(-1, self.n_u)
        if Xf.shape[0] == 1:
            out = self.step_one(Xf[0], Uf[0])[None]
        else:
            out = self._batch(Xf, Uf)
        if not np.all(np.isfinite(out)):
            raise FloatingPointError("step: MuJoCo produced a non-finite state from finite "
                                     "input (the simulation diverged; reduce dt or the timestep)")
        return out.reshape(lead + (self.n_x,))

    __call__ = step

    def rollout(self, x0, U) -> np.ndarray:
        """Open-loop rollout, equal to repeated :meth:`step`.

        Parameters
        ----------
        x0 : array_like, shape (n_x,)
        U : array_like, shape (T, n_u)

        Returns
        -------
        ndarray, shape (T+1, n_x)
        """
        x0 = as_float_array(x0, "x0", shape=(self.n_x,))
        U = as_float_array(U, "U", shape=(None, self.n_u))
        X = np.empty((U.shape[0] + 1, self.n_x))
        X[0] = x0
        for k in range(U.shape[0]):
            X[k + 1] = self.step_one(X[k], U[k])
        if not np.all(np.isfinite(X)):
            raise FloatingPointError("rollout: MuJoCo produced a non-finite state")
        return X

    def closed_loop_rollouts(self, x0, Xbar, Ubar, k, K, alphas):
        """The iLQG line-search rollouts for every step size α (``Problem.rollout`` hook).

        u_t = clip(Ubar_t + α k_t + K_t (x_t - Xbar_t), u_min, u_max) and
        x_{t+1} = step(x_t, u_t) for all α at once (one batched step per knot).

        Parameters
        ----------
        x0 : ndarray, shape (n_x,)
        Xbar : ndarray, shape (T+1, n_x)
        Ubar, k : ndarray, shape (T, n_u)
        K : ndarray, shape (T, n_u, n_x)
        alphas : ndarray, shape (n_alpha,)

        Returns
        -------
        X : ndarray, shape (n_alpha, T+1, n_x)
            Non-finite from the knot where a rollout diverged on.
        U : ndarray, shape (n_alpha, T, n_u)
        """
        alphas = np.asarray(alphas, dtype=np.float64)
        na, T = alphas.shape[0], Ubar.shape[0]
        X = np.empty((na, T + 1, self.n_x))
        U = np.empty((na, T, self.n_u))
        X[:, 0] = x0
        alive = np.ones(na, dtype=bool)
        for t in range(T):
            u = Ubar[t] + alphas[:, None] * k[t] + (X[:, t] - Xbar[t]) @ K[t].T
            U[:, t] = np.clip(u, self.u_min, self.u_max)
            nxt = np.full((na, self.n_x), np.nan)
            idx = np.flatnonzero(alive)
            if idx.size == 1:
                nxt[idx[0]] = self.step_one(X[idx[0], t], U[idx[0], t])
            elif idx.size:
                nxt[idx] = self._batch(X[idx, t], U[idx, t])
            alive &= np.all(np.isfinite(nxt), axis=1)
            X[:, t + 1] = nxt
        return X, U

    # ------------------------------------------------------------ equilibrium
    def hold_controls(self, qpos) -> HoldControls:
        """Minimum-effort controls that hold a posture at rest against gravity.

        At q = ``qpos``, qdot = 0, MuJoCo's inverse dynamics (``mj_inverse`` with
        qacc = 0) give the generalized force f needed to hold the posture (gravity,
        joint springs and limits, passive forces). The actuator force at rest is affine in
        the actuators' input w (the activation of an actuator with a state, else its
        control): tau(w) = b + G w, with b and the columns of G from ``mj_forward``
        (MuJoCo's muscle force is gain(L, 0) act + bias(L)). The controls solve

            min ||u||^2  subject to  G u = G u*,  u in ctrlrange,

        where u* minimises ||G u - (f - b)|| over ``ctrlrange`` (bounded least squares):
        the exact minimum-effort hold when the posture can be held, else the minimum-effort
        controls of the closest achievable generalized force. In steady state the
        activation equals the held control (MuJoCo's filter and muscle dynamics,
        Millard et al. 2013), so (qpos, 0, act = u) with ctrl = u has qacc = 0 when
        ``feasible``.

        Parameters
        ----------
        qpos : array_like, shape (nq,)
            The posture (hinge angles [rad], slide positions [m]).

        Returns
        -------
        HoldControls
            ``u`` (n_u,), ``act`` (na,), ``residual`` (nv,) and ``feasible``.

        Raises
        ------
        ValueError
            On a wrong shape or non-finite ``qpos``; if an actuator has integrator or
            user dynamics (no steady state act = ctrl) or a force range (``forcelimited``:
            the force would not be affine in the input).

        Notes
        -----
        Contacts and equality constraints at the posture enter through ``mj_inverse``
        like the joint limits. The two quadratic programs are solved by SciPy
        (``scipy.optimize.lsq_linear``, then SLSQP from u*).
        """
        from scipy.optimize import lsq_linear, minimize

        mj, m = self._mj, self.model
        q = as_float_array(qpos, "qpos", shape=(self.nq,))
        bad = []
        for i in range(self.n_u):
            dyn = int(m.actuator_dyntype[i])
            name = m.actuator(i).name or f"#{i}"
            if dyn not in _STEADY_DYN:
                bad.append(f"{name!r} has {_DYN_NAMES.get(dyn, dyn)} dynamics")
            elif bool(m.actuator_forcelimited[i]):
                bad.append(f"{name!r} has a forcerange")
        if bad:
            raise ValueError("model: hold_controls needs actuators whose steady-state "
                             "activation is the control and whose force is not clamped: "
                             + "; ".join(bad))
        d = mj.MjData(m)
        d.qpos[:] = q
        d.qvel[:] = 0.0
        adr = np.asarray(m.actuator_actadr, dtype=int)

        def supplied(w):
            d.ctrl[:] = w
            for i in np.flatnonzero(adr >= 0):
                d.act[adr[i]] = w[i]
            mj.mj_forward(m, d)
            return np.array(d.qfrc_actuator, dtype=np.float64)

        w = np.zeros(self.n_u)
        b = supplied(w)
        G = np.empty((self.nv, self.n_u))
        for i in range(self.n_u):
            w[:] = 0.0
            w[i] = 1.0
            G[:, i] = supplied(w) - b
        d.qacc[:] = 0.0
        mj.mj_inverse(m, d)
        need = np.array(d.qfrc_inverse, dtype=np.float64)
        lo, hi = np.array(self.u_min), np.array(self.u_max)
        y = need - b
        if np.any(G != 0.0):
            u_ls = lsq_linear(G, y, bounds=(lo, hi), method="bvls", tol=1e-12).x
        else:
            u_ls = np.clip(np.zeros(self.n_u), lo, hi)
        target = G @ u_ls
        res = minimize(lambda u: 0.5 * float(u @ u), u_ls, jac=lambda u: u, method="SLSQP",
                       bounds=list(zip(np.where(np.isfinite(lo), lo, None),
                                       np.where(np.isfinite(hi), hi, None))),
                       constraints=[{"type": "eq", "fun": lambda u: G @ u - target,
                                     "jac": lambda u: G}],
                       options={"ftol": 1e-15, "maxiter": 500})
        u = np.clip(res.x, lo, hi)
        if not (res.success and np.allclose(G @ u, target, rtol=0.0,
                                             atol=1e-9 * (1.0 + np.abs(y).max()))):
            u = np.clip(u_ls, lo, hi)  # SLSQP failed: keep the least-squares hold
        act = np.zeros(self.na)
        for i in np.flatnonzero(adr >= 0):
            act[adr[i]] = u[i]
        residual = need - supplied(u)
        feasible = bool(np.abs(residual).max() <= 1e-6 * (1.0 + np.abs(need).max()))
        return HoldControls(u=u, act=act, residual=residual, feasible=feasible)

    # ------------------------------------------------------------ derivatives
    def _linearize_range(self, d, X, U, A, B, lo, hi):
        mj, m = self._mj, self.model
        nx, nu = self.n_x, self.n_u
        Aj = np.empty((nx, nx))
        Bj = np.empty((nx, nu))
        chained = self.jacobian == "chained"
        for k in range(lo, hi):
            self.load(d, X[k], U[k])
            Ak, Bk = np.eye(nx), np.zeros((nx, nu))
            for j in range(self.n_substeps):
                if j == 0 or chained:
                    mj.mjd_transitionFD(m, d, self.fd_eps, self.centered, Aj, Bj, None, None)
                Bk = Aj @ Bk + Bj
                Ak = Aj @ Ak
                if chained and j < self.n_substeps - 1:
                    mj.mj_step(m, d)
            A[k], B[k] = Ak, Bk

    def linearize(self, X, U):
        """Jacobians of :meth:`step` along a trajectory (the ``Problem.linearize`` hook).

        Parameters
        ----------
        X : array_like, shape (T+1, n_x) or (T, n_x)
            Nominal states (a last row beyond T is not used).
        U : array_like, shape (T, n_u)
            Nominal controls.

        Returns
        -------
        A : ndarray, shape (T, n_x, n_x)
            d x_{t+1} / d x_t.
        B : ndarray, shape (T, n_x, n_u)
            d x_{t+1} / d u_t.

        Raises
        ------
        ValueError
            On bad shapes or non-finite input.
        FloatingPointError
            If the differences are not finite.
        """
        U = as_float_array(U, "U", shape=(None, self.n_u))
        T = U.shape[0]
        X = as_float_array(X, "X", shape=(None, self.n_x))
        if X.shape[0] not in (T, T + 1):
            raise ValueError(f"X must have shape (T+1, {self.n_x}) or (T, {self.n_x}) with "
                             f"T = {T} from U, got {X.shape}")
        A = np.empty((T, self.n_x, self.n_x))
        B = np.empty((T, self.n_x, self.n_u))
        if self._pool is None or T < 2 * self.n_threads:
            self._linearize_range(self._data, X, U, A, B, 0, T)
        else:
            cuts = np.linspace(0, T, self.n_threads + 1).astype(int)
            futs = [self._pool.submit(self._linearize_range, self._datas[i], X, U, A, B,
                                      int(cuts[i]), int(cuts[i + 1]))
                    for i in range(self.n_threads)]
            for f in futs:
                f.result()
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise FloatingPointError("linearize: non-finite finite differences (the "
                                     "simulation diverged near the nominal trajectory)")
        return A, B


def mujoco_problem(dynamics: MujocoDynamics, cost, horizon, *, name=None) -> Problem:
    """An :class:`ilqg_ld.Problem` of a MuJoCo model and a task cost.

    Parameters
    ----------
    dynamics : MujocoDynamics
        The model's control step; its ``ctrlrange`` bounds are the box bounds.
    cost : object
        ``running(X, U, t)`` (including the dt factor), ``final(X)`` and
        ``quadratize(X, U)`` (the :class:`ilqg_ld.Problem` hooks), e.g.
        :class:`ilqg_ld.SiteReachCost` or :class:`ilqg_ld.JointTargetCost`; a cost
        without ``quadratize`` gets the solver's finite differences.
    horizon : int
        Control steps T (>= 1).
    name : str, optional
        Label of the problem.

    Returns
    -------
    Problem
        Dynamics :meth:`MujocoDynamics.step`, derivatives
        :meth:`MujocoDynamics.linearize`, the line search through
        :meth:`MujocoDynamics.closed_loop_rollouts`.
    """
    if not isinstance(dynamics, MujocoDynamics):
        raise TypeError(f"dynamics must be a MujocoDynamics, got {type(dynamics).__name__}")
    horizon = check_int(horizon, "horizon", low=1)
    for attr in ("running", "final"):
        if not callable(getattr(cost, attr, None)):
            raise TypeError(f"cost must have callable running(X, U, t) and final(X); "
                            f"{type(cost).__name__} has no {attr}")
    quad = getattr(cost, "quadratize", None)
    return Problem(dynamics.step, cost.running, cost.final, dynamics.n_x, dynamics.n_u, horizon,
                   u_min=dynamics.u_min, u_max=dynamics.u_max, linearize=dynamics.linearize,
                   quadratize=quad if callable(quad) else None, dt=dynamics.dt,
                   integrator=f"mujoco x{dynamics.n_substeps}",
                   rollout=dynamics.closed_loop_rollouts, name=name)
