"""Execution (motor) noise on muscle commands, with common random numbers.

The executed command of control step k is

    u_exec,k = clip(u_k * (1 + s_k sigma_sd eta_k) + s_k sigma_0 nu_k, u_min, u_max)

with eta_k, nu_k standard normal per muscle: a signal-dependent part whose
standard deviation is proportional to the command (Harris & Wolpert 1998,
Nature 394:780; the control-multiplicative noise of Todorov & Jordan 2002 and
Todorov 2005, Neural Computation 17:1084, eq. 1) plus a small
command-independent part (van Beers, Haggard & Wolpert 2004, J Neurophysiol
91:1050, needed both to explain reach variability). ``s_k = sqrt(reference_dt /
dt)`` keeps the noise's effect on a movement independent of the control step
(white noise integrated over a step). With ``correlation_s > 0`` both parts are
Ornstein-Uhlenbeck processes with that time constant instead of white,
x_{k+1} = rho x_k + sqrt(1 - rho^2) eps_k, rho = exp(-dt / correlation_s),
stationary unit variance (an imitation of the force smoothing of twitch and
activation dynamics, which the Kawato model lacks).

The draws of a trial come from their own seeded stream, keyed by (seed, stream,
trial): every planner executed in that trial (the learned planner and the
analytic references) can be executed with the *same* draws (common random
numbers), so that differences between them are the plans', not the noise's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilqg_ld.validation import as_float_array, check_int, check_real

__all__ = ["MotorNoise", "NoiseDraws"]


@dataclass(frozen=True)
class NoiseDraws:
    """The unit-variance noise of one execution.

    Attributes
    ----------
    eta : ndarray, shape (T, n_u)
        Signal-dependent part (multiplies the command).
    nu : ndarray, shape (T, n_u)
        Command-independent part.
    """

    eta: np.ndarray
    nu: np.ndarray


@dataclass(frozen=True)
class MotorNoise:
    """Signal-dependent plus command-independent noise on muscle commands.

    Parameters
    ----------
    signal_dependent : float, default=0.0
        sigma_sd, the coefficient of variation of a command per ``reference_dt``
        step (dimensionless, >= 0).
    constant : float, default=0.0
        sigma_0, the standard deviation of the command-independent part per
        ``reference_dt`` step, in command units (>= 0).
    correlation_s : float, default=0.0
        Time constant [s] of Ornstein-Uhlenbeck noise (>= 0); 0 gives white noise.
    reference_dt : float, default=0.01
        Control step [s] at which the levels apply (> 0); at another step dt the
        per-step levels scale by sqrt(reference_dt / dt) (white noise only).

    Raises
    ------
    ValueError
        If a level is negative or not finite.
    """

    signal_dependent: float = 0.0
    constant: float = 0.0
    correlation_s: float = 0.0
    reference_dt: float = 0.01

    def __post_init__(self):
        for name in ("signal_dependent", "constant", "correlation_s"):
            object.__setattr__(self, name, check_real(getattr(self, name), name, low=0.0))
        object.__setattr__(self, "reference_dt",
                           check_real(self.reference_dt, "reference_dt", low=0.0, low_open=True))

    @property
    def active(self) -> bool:
        """Whether any noise is applied."""
        return self.signal_dependent > 0.0 or self.constant > 0.0

    def draws(self, seed: int, key: tuple[int, ...], n_steps: int, n_u: int,
              dt: float) -> NoiseDraws:
        """The draws of one execution, from the stream ``(seed, *key)``.

        Parameters
        ----------
        seed : int
            The study's seed (>= 0).
        key : tuple of int
            Identifies the execution (e.g. (stream, trial)); the same key gives the
            same draws, independent of how many numbers other streams consumed.
        n_steps, n_u : int
            T control steps, n_u muscles (>= 1).
        dt : float
            Control step [s] (> 0).

        Returns
        -------
        NoiseDraws
        """
        seed = check_int(seed, "seed", low=0)
        n_steps = check_int(n_steps, "n_steps", low=1)
        n_u = check_int(n_u, "n_u", low=1)
        dt = check_real(dt, "dt", low=0.0, low_open=True)
        key = tuple(check_int(k, "key entry", low=0) for k in key)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
        eps = rng.standard_normal((2, n_steps, n_u))
        if self.correlation_s > 0.0:
            rho = float(np.exp(-dt / self.correlation_s))
            c = np.sqrt(1.0 - rho * rho)
            for k in range(1, n_steps):
                eps[:, k] = rho * eps[:, k - 1] + c * eps[:, k]
            scale = 1.0
        else:
            scale = float(np.sqrt(self.reference_dt / dt))
        return NoiseDraws(eta=scale * eps[0], nu=scale * eps[1])

    def apply(self, u, draws: NoiseDraws | None, k: int, u_min, u_max) -> np.ndarray:
        """The executed command of step ``k``: ``u`` with the step's noise, clipped.

        Parameters
        ----------
        u : array_like, shape (n_u,)
            Commanded muscle commands (within [u_min, u_max]).
        draws : NoiseDraws or None
            The execution's draws; None (or an inactive noise) returns ``u``.
        k : int
            Control step, 0 <= k < T.
        u_min, u_max : array_like, shape (n_u,)
            Command bounds.

        Returns
        -------
        ndarray, shape (n_u,)
        """
        u = np.asarray(u, dtype=np.float64)
        if draws is None or not self.active:
            return u
        noisy = (u * (1.0 + self.signal_dependent * draws.eta[k])
                 + self.constant * draws.nu[k])
        return np.clip(noisy, u_min, u_max)

    def to_dict(self) -> dict:
        """JSON-able form (the constructor's keywords)."""
        return {"signal_dependent": self.signal_dependent, "constant": self.constant,
                "correlation_s": self.correlation_s, "reference_dt": self.reference_dt}
