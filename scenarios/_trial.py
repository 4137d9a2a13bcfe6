"""iLQG-LD loop primitives: plan on a model, execute closed loop on the plant, learn.

One trial of iLQG-LD (Mitrovic, Klanke & Vijayakumar 2008, 2010):

1. **plan** with iLQG on the current learned model, warm-started from the
   previous trial's controls (:func:`plan`);
2. **execute** the plan on the true plant, with the trial's force field, in
   closed loop u_k = clip(ubar_k + K_k (x_k - xbar_k)) (:func:`execute`);
3. **learn** from every executed sample, after the trial (default) or online
   during execution with the plan fixed (:func:`run_trial`).

The same primitives run the analytic-model reference planners (the
field-ignoring one and the oracle that knows the field), so that all
planners are executed and measured identically.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field as dc_field
from typing import Any

import numpy as np

from ilqg_ld.validation import as_float_array, check_choice, check_int, check_real

UPDATE_MODES = ("after_trial", "online")


# -------------------------------------------------------------------- problems
@dataclass(frozen=True)
class ProximalCost:
    """A reaching cost plus a trust-region term towards reference controls.

    l_k = w_e dt |u_k|^2 + rho dt |u_k - U_ref_k|^2, same final cost. The
    extra term keeps a replan on the learned model close to the controls that
    were just executed, i.e. where the model has just been trained: a plan
    far from the data exploits the model's errors (the learned map is only
    accurate near the paths it has seen). At a fixed point of the trial loop
    (plan = previous plan) the term vanishes, so it does not bias what the loop
    converges to. ``rho = 0`` is plain iLQG-LD. This proximal term is the
    package's own choice, not from the iLQG-LD papers.

    Parameters
    ----------
    base : arm_models.ReachCost
    U_ref : ndarray, shape (T, n_u)
        Reference controls (the previous trial's plan).
    rho : float
        Trust weight [1/s] (>= 0).
    """

    base: Any
    U_ref: np.ndarray
    rho: float

    def running(self, X, U, t=None):
        U = np.asarray(U)
        if t is None:
            ref = self.U_ref
        else:
            ref = self.U_ref[np.clip(np.asarray(t, dtype=np.int64), 0, self.U_ref.shape[0] - 1)]
        return self.base.running(X, U) + self.rho * self.base.dt * np.sum((U - ref) ** 2, axis=-1)

    def final(self, X):
        return self.base.final(X)

    def quadratize(self, X, U):
        lx, lu, lxx, lux, luu, lfx, lfxx = self.base.quadratize(X, U)
        c = 2.0 * self.rho * self.base.dt
        lu = lu + c * (np.asarray(U) - self.U_ref)
        luu = luu + c * np.eye(self.base.n_u)
        return lx, lu, lxx, lux, luu, lfx, lfxx


def learned_problem(model, cost, horizon: int, *, U_ref=None, trust_weight=0.0,
                    linearize=None):
    """iLQG problem whose dynamics and linearisation come from a learned model.

    Parameters
    ----------
    model : LearnedDynamics
        The internal model (explicit Euler on learned qddot).
    cost : arm_models.ReachCost
        The reaching cost.
    horizon : int
        Number of control steps T.
    U_ref : array_like, shape (T, n_u), optional
        Controls of the trust-region term (see :class:`ProximalCost`).
    trust_weight : float, default=0.0
        rho [1/s]; 0 (or no ``U_ref``) plans on the plain cost.
    linearize : callable, optional
        ``linearize(X, U) -> (A, B)`` replacing ``model.linearize`` (X (T+1, n_x),
        U (T, n_u); A (T, n_x, n_x), B (T, n_x, n_u)); for ablations that plan
        on the model's values with other derivatives. Default: the model's.

    Returns
    -------
    ilqg_ld.Problem
    """
    from ilqg_ld import Problem

    rho = check_real(trust_weight, "trust_weight", low=0.0)
    c = cost
    if rho > 0 and U_ref is not None:
        c = ProximalCost(cost, as_float_array(U_ref, "U_ref", shape=(horizon, model.n_u)), rho)
    if linearize is None:
        linearize = model.linearize
    elif not callable(linearize):
        raise TypeError(f"linearize must be callable (X, U) -> (A, B), got {type(linearize).__name__}")
    return Problem(model.step, c.running, c.final, model.n_x, model.n_u, horizon,
                   u_min=model.u_min, u_max=model.u_max, linearize=linearize,
                   quadratize=c.quadratize, dt=model.dt, integrator="euler",
                   rollout=model.rollout_closed_loop, name="learned")


def plan(problem, x0, U0, options=None):
    """Run iLQG and time it.

    Parameters
    ----------
    problem : ilqg_ld.Problem
    x0 : array_like, shape (n_x,)
        Start state.
    U0 : array_like, shape (T, n_u)
        Initial (warm-start) controls.
    options : ilqg_ld.SolverOptions, optional

    Returns
    -------
    result : ilqg_ld.Result
    seconds : float
        Wall time of the solve [s].
    """
    from ilqg_ld import solve

    t0 = time.perf_counter()
    result = solve(problem, x0, U0, options=options)
    return result, time.perf_counter() - t0


# -------------------------------------------------------------------- execution
def execute(plant, result, x0, dt, field=None, *, noise_rng=None, command_offsets=None,
            motor_noise=None, noise_draws=None, return_commanded=False):
    """Execute a plan closed loop on the plant.

    u_k = clip(ubar_k + K_k (x_k - xbar_k) + o_k, u_min, u_max), then the
    executed command u_exec,k = ``motor_noise.apply(u_k, noise_draws, k)`` (u_k
    without motor noise) and x_{k+1} = plant.step(x_k, u_exec,k, dt, field, t_k)
    with t_k = k dt, for the plan's T steps. With ``noise_rng`` the plant's own
    ``apply_motor_noise`` (if any) is applied to each command.

    Parameters
    ----------
    plant : arm_models.Plant
        The true plant.
    result : ilqg_ld.Result
        The plan (X, U, K).
    x0 : array_like, shape (n_x,)
        Start state.
    dt : float
        Control interval [s].
    field : arm_models.Field, optional
        The force field acting during execution.
    noise_rng : numpy.random.Generator, optional
        Generator for motor noise (``plant.apply_motor_noise``).
    command_offsets : array_like, shape (T, n_u), optional
        o_k added to every command before clipping (exploration); zero if None.
    motor_noise : arm_models.MotorNoise, optional
        Execution noise on the commands; None for none.
    noise_draws : arm_models.NoiseDraws, optional
        The draws of this execution (``motor_noise.draws``); the same draws give
        the same noise to every plan executed with them (common random numbers).
    return_commanded : bool, default=False
        Also return the commands before the motor noise.

    Returns
    -------
    X : ndarray, shape (T+1, n_x)
        Executed states.
    U : ndarray, shape (T, n_u)
        Executed commands (after clipping and noise).
    U_commanded : ndarray, shape (T, n_u)
        Only with ``return_commanded``: the commands before the motor noise.
    """
    Xbar = np.asarray(result.X)
    Ubar = np.asarray(result.U)
    K = np.asarray(result.K)
    u_min = np.asarray(plant.u_min, dtype=np.float64)
    u_max = np.asarray(plant.u_max, dtype=np.float64)
    T = Ubar.shape[0]
    X = np.empty((T + 1, Xbar.shape[1]))
    U = np.empty_like(Ubar)
    U_cmd = np.empty_like(Ubar)
    noisy = motor_noise is not None and noise_draws is not None and motor_noise.active
    x = as_float_array(x0, "x0", shape=(Xbar.shape[1],))
    offsets = None
    if command_offsets is not None:
        offsets = as_float_array(command_offsets, "command_offsets", shape=Ubar.shape)
    X[0] = x
    for k in range(T):
        u = Ubar[k] + K[k] @ (x - Xbar[k])
        if offsets is not None:
            u = u + offsets[k]
        u = np.clip(u, u_min, u_max)
        if noise_rng is not None:
            u = plant.apply_motor_noise(u, noise_rng)
        U_cmd[k] = u
        if noisy:
            u = motor_noise.apply(u, noise_draws, k, u_min, u_max)
        U[k] = u
        x = plant.step(x, u, dt, field, k * dt)
        X[k + 1] = x
    if return_commanded:
        return X, U, U_cmd
    return X, U


def execute_probes(plant, result, x0, dt, field, motor_noise, draws):
    """Execute a plan closed loop once per noise draw, all draws at once.

    The same law as :func:`execute` (no exploration offsets), batched over the
    draws: row m is what ``execute(plant, result, x0, dt, field,
    motor_noise=motor_noise, noise_draws=draws[m])`` returns, up to the rounding of
    the batched feedback product.

    Parameters
    ----------
    plant : arm_models.Plant
        The true plant (its ``step`` broadcast over leading axes).
    result : ilqg_ld.Result
        The plan (X, U, K).
    x0 : array_like, shape (n_x,)
        Start state.
    dt : float
        Control interval [s].
    field : arm_models field or None
        The force field acting during execution.
    motor_noise : arm_models.MotorNoise
        The execution noise (active).
    draws : sequence of arm_models.NoiseDraws, length M >= 1
        One execution's draws per row.

    Returns
    -------
    X : ndarray, shape (M, T+1, n_x)
    U : ndarray, shape (M, T, n_u)
        Executed states and commands (after clipping and noise).

    Raises
    ------
    ValueError
        If ``draws`` is empty or its arrays do not match the plan's shape.
    """
    Xbar, Ubar, K = np.asarray(result.X), np.asarray(result.U), np.asarray(result.K)
    T, n_u = Ubar.shape
    if len(draws) == 0:
        raise ValueError("draws must hold at least one NoiseDraws")
    eta = np.stack([np.asarray(d.eta, dtype=np.float64) for d in draws])
    nu = np.stack([np.asarray(d.nu, dtype=np.float64) for d in draws])
    if eta.shape[1:] != (T, n_u) or nu.shape != eta.shape:
        raise ValueError(f"draws must have eta and nu of shape ({T}, {n_u}) (the plan's), "
                         f"got {eta.shape[1:]} and {nu.shape[1:]}")
    u_min = np.asarray(plant.u_min, dtype=np.float64)
    u_max = np.asarray(plant.u_max, dtype=np.float64)
    M = eta.shape[0]
    x = np.repeat(as_float_array(x0, "x0", shape=(Xbar.shape[1],))[None], M, axis=0)
    X = np.empty((M, T + 1, Xbar.shape[1]))
    U = np.empty((M, T, n_u))
    X[:, 0] = x
    sd, c = motor_noise.signal_dependent, motor_noise.constant
    for k in range(T):
        u = np.clip(Ubar[k] + (x - Xbar[k]) @ K[k].T, u_min, u_max)
        u = np.clip(u * (1.0 + sd * eta[:, k]) + c * nu[:, k], u_min, u_max)
        U[:, k] = u
        x = plant.step(x, u, dt, field, k * dt)
        X[:, k + 1] = x
    return X, U


# ------------------------------------------------------------------------ trial
@dataclass(frozen=True)
class TrialOutcome:
    """Everything one iLQG-LD trial produced.

    Attributes
    ----------
    result : ilqg_ld.Result
        The plan (on the learned model).
    X : ndarray, shape (T+1, n_x)
        Executed states.
    U : ndarray, shape (T, n_u)
        Applied commands.
    model_error : float
        RMS error of the model's qddot [rad/s^2] on the executed samples,
        before learning from them.
    n_learned : int
        Samples fed to the learner (0 if learning was off).
    solve_time_s, execute_time_s, learn_time_s : float
        Wall times [s].
    """

    result: Any
    X: np.ndarray
    U: np.ndarray
    model_error: float
    n_learned: int
    solve_time_s: float
    execute_time_s: float
    learn_time_s: float
    extras: dict = dc_field(default_factory=dict)


def run_trial(model, plant, problem, x0, U0, *, field=None, options=None,
              update_mode: str = "after_trial", learn: bool = True, passes: int = 1,
              noise_rng=None, command_offsets=None, motor_noise=None, noise_draws=None,
              learner_sees: str = "executed") -> TrialOutcome:
    """One iLQG-LD trial: plan on ``model``, execute on ``plant``, learn.

    Parameters
    ----------
    model : LearnedDynamics
        The internal model; updated in place when ``learn`` is True.
    plant : arm_models.Plant
        The true plant.
    problem : ilqg_ld.Problem
        The planning problem on ``model`` (see :func:`learned_problem`).
    x0 : array_like, shape (n_x,)
        Start state.
    U0 : array_like, shape (T, n_u)
        Warm start (the previous trial's controls; trial 1: the initial guess).
    field : arm_models.Field, optional
        The force field during execution (unknown to the planner).
    options : ilqg_ld.SolverOptions, optional
    update_mode : {"after_trial", "online"}, default="after_trial"
        Learn from the trial's samples after it, in time order, or from each
        sample right after it is executed (the plan stays fixed within the
        trial, so both modes see the same data).
    learn : bool, default=True
        False for catch trials (measure without learning).
    passes : int, default=1
        How many times the trial's samples are streamed into the learner (in
        time order each time). LWPR's receptive fields hold thousands of
        babbling samples; repeating a trial's 50 samples a few times makes the
        model follow the plant along the path within a few trials instead of
        dozens. Online mode learns each sample ``passes`` times in a row.
    noise_rng : numpy.random.Generator, optional
        Motor-noise generator (only if the plant has motor noise).
    command_offsets : array_like, shape (T, n_u), optional
        Added to the commands before clipping (exploratory reaches, see
        :func:`execute`); the learner sees the commands actually applied.
    motor_noise, noise_draws : optional
        Execution noise and this trial's draws (see :func:`execute`).
    learner_sees : {"executed", "command"}, default="executed"
        Which commands the learner is given with the executed states: those
        before the motor noise (the efference copy) or the executed ones. The
        outcome's ``U`` is always the executed commands.

    Returns
    -------
    TrialOutcome
    """
    check_choice(update_mode, "update_mode", UPDATE_MODES)
    check_choice(learner_sees, "learner_sees", ("command", "executed"))
    passes = check_int(passes, "passes", low=1)
    dt = model.dt
    result, t_solve = plan(problem, x0, U0, options)
    t0 = time.perf_counter()
    X, U_exec, U_cmd = execute(plant, result, x0, dt, field, noise_rng=noise_rng,
                               command_offsets=command_offsets, motor_noise=motor_noise,
                               noise_draws=noise_draws, return_commanded=True)
    U = U_cmd if learner_sees == "command" else U_exec
    t_exec = time.perf_counter() - t0
    qdd = (model.exact_qddot(X[:-1], U, field, np.arange(U.shape[0]) * dt)
           if model.target == "exact" else None)
    t0 = time.perf_counter()
    n_learned = 0
    if update_mode == "online" and learn:
        # predict each sample just before it is learned: the same pre-learning error
        # the after-trial mode reports, measured against the model as it evolves
        sq = 0.0
        for k in range(U.shape[0]):
            qk = None if qdd is None else qdd[k:k + 1]
            err = model.prediction_error(X[k:k + 1], U[k:k + 1], X[k + 1:k + 2], qk)
            sq += err**2
            for _ in range(passes):
                n_learned += model.learn(X[k:k + 1], U[k:k + 1], X[k + 1:k + 2], qk)
        model_error = float(np.sqrt(sq / U.shape[0]))
    else:
        model_error = model.prediction_error(X[:-1], U, X[1:], qdd)
        if learn:
            for _ in range(passes):
                n_learned += model.learn(X[:-1], U, X[1:], qdd)
    t_learn = time.perf_counter() - t0
    return TrialOutcome(result=result, X=X, U=U_exec, model_error=model_error,
                        n_learned=n_learned, solve_time_s=t_solve, execute_time_s=t_exec,
                        learn_time_s=t_learn, extras={"U_learned": U})
