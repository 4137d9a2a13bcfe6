"""Motor babbling: seeded random smooth commands on the unperturbed plant.

The initial internal model of iLQG-LD is learned from the arm's own random
movements (Mitrovic, Klanke & Vijayakumar 2010; the sampling scheme below is a
project choice, not from the papers): episodes start at random postures inside a
joint box with zero velocity, and the *unperturbed* plant is driven with
piecewise-constant commands held for a random 50-200 ms each. An episode ends
after ``episode_s`` seconds or as soon as the arm leaves the joint box; the
offending transition is discarded and a new episode starts. Samples are
recorded at the control interval dt in time order, as a learner would see them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilqg_ld.validation import as_float_array, check_int, check_real


@dataclass(frozen=True)
class BabbleData:
    """Transitions recorded while babbling.

    Attributes
    ----------
    X : ndarray, shape (n, n_x)
        States x_k at the start of each transition (q [rad], qdot [rad/s], then
        activations for plants that have them).
    U : ndarray, shape (n, n_u)
        Commands u_k applied during [t_k, t_k + dt], in [u_min, u_max].
    X_next : ndarray, shape (n, n_x)
        States x_{k+1} = plant.step(x_k, u_k, dt).
    episode : ndarray of int, shape (n,)
        Episode index of each transition (0-based).
    dt : float
        Control interval [s].
    n_resets : int
        Episodes cut short because the arm left the joint box.
    """

    X: np.ndarray
    U: np.ndarray
    X_next: np.ndarray
    episode: np.ndarray
    dt: float
    n_resets: int

    @property
    def n_samples(self) -> int:
        """Number of transitions."""
        return int(self.X.shape[0])

    def config(self) -> dict:
        """JSON-able summary (sample and episode counts)."""
        return {"n_samples": self.n_samples, "n_episodes": int(self.episode.max(initial=-1) + 1),
                "n_resets": int(self.n_resets), "dt": float(self.dt)}


def babble(plant, n_samples: int, *, dt: float, seed: int, q_low, q_high,
           hold_s=(0.05, 0.2), episode_s: float = 2.0, u_exponent: float = 1.0,
           p_silent: float = 0.0, start_low=None, start_high=None, max_resets: int | None = None,
           n_parallel: int = 1) -> BabbleData:
    """Drive the unperturbed plant with random piecewise-constant commands.

    Parameters
    ----------
    plant : arm_models.Plant
        The true plant (no field is applied).
    n_samples : int
        Number of transitions to record (>= 1).
    dt : float
        Control interval [s] (> 0); the same as the planner's.
    seed : int
        Seed of ``numpy.random.default_rng``; same seed, same data.
    q_low, q_high : array_like, shape (2,)
        Joint box [rad] for start postures and for keeping the arm in range;
        usually the task region with a margin, clipped to the plant's limits.
    hold_s : (float, float), default=(0.05, 0.2)
        Range [s] of the uniform random hold time of each command.
    episode_s : float, default=2.0
        Episode length [s] before a new random start posture.
    u_exponent : float, default=1.0
        Commands are u = u_min + (u_max - u_min) * r**u_exponent with r ~ U[0, 1];
        values > 1 favour the low activations that effort-optimal reaches use.
    p_silent : float, default=0.0
        Probability in [0, 1) that a muscle is silent (u = u_min) in a newly
        drawn command, independently per muscle; otherwise it is drawn as
        above. Effort-optimal reaches use sparse commands (most muscles at
        u_min) that uniform babbling almost never produces. With 0.0 no extra
        random numbers are drawn, so the data equal those of earlier versions.
    start_low, start_high : array_like, shape (2,), optional
        Box [rad] of the random start postures, inside the joint box; default
        the joint box. A box around the task's start posture concentrates the
        data where reaches from it go.
    max_resets : int, optional
        Give up (ValueError) after this many box exits; default 20 * n_samples,
        which only trips when the box is far too small for the arm.
    n_parallel : int, default=1
        Number of babbling arms run side by side (>= 1). With 1, episodes follow
        one another. With more, every time step records one transition of each
        running arm, so the samples stream into the learner in time order but
        interleaved across episodes, as if several arms babbled at once. An
        online learner with forgetting (LWPR, lambda < 1) otherwise sees each
        region in bursts of one episode and fits every burst's narrow local
        data; interleaving spreads each receptive field's data over the whole
        session (measured: clearly better Jacobians along reaching paths).
        A finished arm restarts at once from a new random posture.

    Returns
    -------
    BabbleData
        The recorded transitions in time order (interleaved across the
        ``n_parallel`` arms).

    Raises
    ------
    ValueError
        On invalid arguments, or if the arm cannot be kept inside the box.
    """
    n_samples = check_int(n_samples, "n_samples", low=1)
    dt = check_real(dt, "dt", low=0.0, low_open=True)
    seed = check_int(seed, "seed", low=0)
    lo = as_float_array(q_low, "q_low", shape=(2,))
    hi = as_float_array(q_high, "q_high", shape=(2,))
    if np.any(hi <= lo):
        raise ValueError(f"q_high must exceed q_low element-wise, got q_low={lo}, q_high={hi}")
    s_lo = lo if start_low is None else as_float_array(start_low, "start_low", shape=(2,))
    s_hi = hi if start_high is None else as_float_array(start_high, "start_high", shape=(2,))
    if np.any(s_lo < lo) or np.any(s_hi > hi) or np.any(s_hi < s_lo):
        raise ValueError(f"start_low..start_high must be a box inside q_low..q_high, got "
                         f"[{s_lo}, {s_hi}] in [{lo}, {hi}]")
    hold = as_float_array(hold_s, "hold_s", shape=(2,))
    if not (0 < hold[0] <= hold[1]):
        raise ValueError(f"hold_s must be (min, max) with 0 < min <= max [s], got {tuple(hold)}")
    episode_s = check_real(episode_s, "episode_s", low=dt)
    u_exponent = check_real(u_exponent, "u_exponent", low=0.0, low_open=True)
    p_silent = check_real(p_silent, "p_silent", low=0.0, high=1.0, high_open=True)
    if max_resets is None:
        max_resets = 20 * n_samples
    max_resets = check_int(max_resets, "max_resets", low=0)
    n_parallel = check_int(n_parallel, "n_parallel", low=1)
    if n_parallel > 1:
        return _babble_parallel(plant, n_samples, dt, np.random.default_rng(seed), lo, hi, s_lo,
                                s_hi, hold, episode_s, u_exponent, p_silent, max_resets,
                                n_parallel)

    rng = np.random.default_rng(seed)
    n_x, n_u = int(plant.n_x), int(plant.n_u)
    u_min = np.asarray(plant.u_min, dtype=np.float64)
    u_max = np.asarray(plant.u_max, dtype=np.float64)
    ep_steps = max(1, int(round(episode_s / dt)))

    X = np.empty((n_samples, n_x))
    U = np.empty((n_samples, n_u))
    X_next = np.empty((n_samples, n_x))
    episode = np.empty(n_samples, dtype=np.int64)
    n = 0
    n_ep = 0
    resets = 0
    while n < n_samples:
        x = np.zeros(n_x)
        x[:2] = rng.uniform(s_lo, s_hi)  # velocities and activations start at rest
        u = u_min
        hold_left = 0
        for _ in range(ep_steps):
            if hold_left <= 0:
                draw, steps = _draw_commands(rng, 1, n_u, u_min, u_max, u_exponent, p_silent,
                                             hold, dt)
                u, hold_left = draw[0], int(steps[0])
            x_next = np.asarray(plant.step(x, u, dt), dtype=np.float64)
            if not np.all(np.isfinite(x_next)):
                raise ValueError("plant.step returned non-finite state while babbling")
            if np.any(x_next[:2] < lo) or np.any(x_next[:2] > hi):
                resets += 1
                if resets > max_resets:
                    raise ValueError(
                        f"babbling left the joint box [{lo}, {hi}] rad more than "
                        f"max_resets={max_resets} times; widen q_low/q_high"
                    )
                break
            X[n], U[n], X_next[n], episode[n] = x, u, x_next, n_ep
            n += 1
            if n == n_samples:
                break
            x = x_next
            hold_left -= 1
        n_ep += 1
    return BabbleData(X=X, U=U, X_next=X_next, episode=episode, dt=dt, n_resets=resets)


def _draw_commands(rng, k, n_u, u_min, u_max, u_exponent, p_silent, hold, dt):
    """``k`` new commands (k, n_u) and their hold lengths in steps (k,), each >= 1."""
    u = u_min + (u_max - u_min) * rng.random((k, n_u)) ** u_exponent
    if p_silent > 0.0:  # only then: p_silent=0 keeps the random stream unchanged
        u = np.where(rng.random((k, n_u)) < p_silent, u_min, u)
    steps = np.rint(rng.uniform(hold[0], hold[1], k) / dt).astype(np.int64)
    return u, np.maximum(1, steps)


def _babble_parallel(plant, n_samples, dt, rng, lo, hi, s_lo, s_hi, hold, episode_s, u_exponent,
                     p_silent, max_resets, n_par) -> BabbleData:
    """``babble`` with ``n_par`` arms stepped together (arguments already checked)."""
    n_x, n_u = int(plant.n_x), int(plant.n_u)
    u_min = np.asarray(plant.u_min, dtype=np.float64)
    u_max = np.asarray(plant.u_max, dtype=np.float64)
    ep_steps = max(1, int(round(episode_s / dt)))
    x = np.zeros((n_par, n_x))
    x[:, :2] = rng.uniform(s_lo, s_hi, (n_par, 2))  # velocities and activations start at rest
    u = np.broadcast_to(u_min, (n_par, n_u)).copy()
    hold_left = np.zeros(n_par, dtype=np.int64)
    age = np.zeros(n_par, dtype=np.int64)
    ep_id = np.arange(n_par, dtype=np.int64)
    next_ep = n_par
    chunks = []
    n = 0
    resets = 0
    while n < n_samples:
        new = hold_left <= 0
        k = int(new.sum())
        if k:
            u[new], hold_left[new] = _draw_commands(rng, k, n_u, u_min, u_max, u_exponent,
                                                    p_silent, hold, dt)
        x_next = np.asarray(plant.step(x, u, dt), dtype=np.float64)
        if not np.all(np.isfinite(x_next)):
            raise ValueError("plant.step returned non-finite state while babbling")
        left = np.any(x_next[:, :2] < lo, axis=1) | np.any(x_next[:, :2] > hi, axis=1)
        resets += int(left.sum())
        if resets > max_resets:
            raise ValueError(f"babbling left the joint box [{lo}, {hi}] rad more than "
                             f"max_resets={max_resets} times; widen q_low/q_high")
        keep = ~left
        chunks.append((x[keep].copy(), u[keep].copy(), x_next[keep].copy(), ep_id[keep].copy()))
        n += int(keep.sum())
        age += 1
        hold_left -= 1
        x = x_next
        done = left | (age >= ep_steps)
        m = int(done.sum())
        if m:  # a finished arm restarts from a new random posture at rest
            x[done] = 0.0
            x[done, :2] = rng.uniform(s_lo, s_hi, (m, 2))
            age[done] = 0
            hold_left[done] = 0
            ep_id[done] = np.arange(next_ep, next_ep + m)
            next_ep += m
    X, U, X_next, episode = (np.concatenate(c)[:n_samples] for c in zip(*chunks))
    # renumber episodes 0, 1, ... in order of first appearance in the kept samples
    _, first, inverse = np.unique(episode, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))
    return BabbleData(X=X, U=U, X_next=X_next, episode=order[inverse].astype(np.int64), dt=dt,
                      n_resets=resets)
