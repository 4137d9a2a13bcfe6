"""Time-indexed local linear regression of a learned model's error across recent trials.

Repeated reaches along one path teach a learner the values of the dynamics along
it, but not their derivatives across it: locally the samples lie on a curve, so
any mix of the inputs fits the residual, and the planner exploits the slopes the
data never tested. What varies *across* trials at the same time step -- the
reach's own motor variability, and the changes of the plan from trial to trial --
does test them. As in the time-varying linear-Gaussian dynamics fits of guided
policy search (Levine & Abbeel 2014, NIPS, sec. 3.1, with the global model as
prior), this module regresses, per time step k, the current model's prediction
error on the deviations of the inputs from their across-trial mean,

    e_ik = y_ik - f(z_ik),   e_ik - mean_i e_ik ~= C_k (z_ik - mean_i z_ik),

pooled over the steps k - w .. k + w, with ridge shrinkage towards C_k = 0 (the
model's own slopes) in standardised units; C_k (n_out, n_in) is the correction
of the model's Jacobian df/dz at step k. Directions that the trials did not
excite keep the model's slopes.

A trial whose error before learning is far above that of the remembered trials
(the dynamics changed: a field was switched on or off) clears the memory first,
so that trials of different dynamics are never regressed together.
"""
from __future__ import annotations

import numpy as np

from .validation import as_float_array, check_int, check_real

__all__ = ["TrialRegression"]


class TrialRegression:
    """Per-time-step Jacobian corrections from the last few trials.

    Parameters
    ----------
    n_in, n_out : int
        Input and output dimensions of the learned map z -> y (>= 1).
    horizon : int
        Time steps T of a trial (>= 1).
    memory : int, default=5
        Trials remembered (>= 2; fewer than 2 give no correction).
    window : int, default=2
        Steps w on either side of k pooled into the regression of step k (>= 0).
    ridge : float, default=0.1
        Ridge weight alpha in standardised units (each input deviation divided by
        its root mean square over the pooled rows); >= 0. 0 is least squares.
    reset_factor : float, default=3.0
        Clear the memory before adding a trial whose RMS prediction error before
        learning exceeds this multiple of the remembered trials' median (> 1).

    Attributes
    ----------
    n_trials_ : int
        Trials in memory.
    n_resets_ : int
        Times the memory was cleared by ``reset_factor``.
    """

    def __init__(self, n_in, n_out, horizon, *, memory=5, window=2, ridge=0.1,
                 reset_factor=3.0):
        self.n_in = check_int(n_in, "n_in", low=1)
        self.n_out = check_int(n_out, "n_out", low=1)
        self.horizon = check_int(horizon, "horizon", low=1)
        self.memory = check_int(memory, "memory", low=2)
        self.window = check_int(window, "window", low=0)
        self.ridge = check_real(ridge, "ridge", low=0.0)
        self.reset_factor = check_real(reset_factor, "reset_factor", low=1.0, low_open=True)
        self._Z: list[np.ndarray] = []
        self._Y: list[np.ndarray] = []
        self._err: list[float] = []
        self.n_resets_ = 0

    @property
    def n_trials_(self) -> int:
        """Trials in memory (0 .. ``memory``)."""
        return len(self._Z)

    def add_trial(self, Z, Y, error: float) -> None:
        """Remember one trial.

        Parameters
        ----------
        Z : array_like, shape (T, n_in)
            The trial's learner inputs, in time order.
        Y : array_like, shape (T, n_out)
            The observed outputs (targets) at those inputs.
        error : float
            The model's RMS prediction error on the trial before learning it (>= 0).

        Raises
        ------
        ValueError
            On shapes other than the above or non-finite values (memory unchanged).
        """
        Z = as_float_array(Z, "Z", shape=(self.horizon, self.n_in))
        Y = as_float_array(Y, "Y", shape=(self.horizon, self.n_out))
        error = check_real(error, "error", low=0.0)
        if len(self._err) >= 2 and error > self.reset_factor * float(np.median(self._err)):
            self._Z, self._Y, self._err = [], [], []
            self.n_resets_ += 1
        self._Z.append(Z.copy())
        self._Y.append(Y.copy())
        self._err.append(error)
        if len(self._Z) > self.memory:
            del self._Z[0], self._Y[0], self._err[0]

    def clear(self) -> None:
        """Forget every trial."""
        self._Z, self._Y, self._err = [], [], []

    def offsets(self, predict) -> np.ndarray:
        """The Jacobian corrections C_k of the current model.

        Parameters
        ----------
        predict : callable
            ``predict(Z) -> Y`` of the current model, Z (n, n_in), Y (n, n_out).

        Returns
        -------
        ndarray, shape (T, n_out, n_in)
            C_k, in output units per input unit; zero with fewer than 2 trials.
        """
        T, n_in, n_out = self.horizon, self.n_in, self.n_out
        C = np.zeros((T, n_out, n_in))
        if len(self._Z) < 2:
            return C
        Z = np.stack(self._Z)                      # (n_tr, T, n_in)
        Y = np.stack(self._Y)
        n_tr = Z.shape[0]
        E = Y - np.asarray(predict(Z.reshape(-1, n_in)), dtype=np.float64).reshape(n_tr, T, n_out)
        dZ = Z - Z.mean(axis=0)                    # deviations across trials, per step
        dE = E - E.mean(axis=0)
        w = self.window
        for k in range(T):
            lo, hi = max(0, k - w), min(T, k + w + 1)
            D = dZ[:, lo:hi].reshape(-1, n_in)
            R = dE[:, lo:hi].reshape(-1, n_out)
            s = np.sqrt(np.mean(D * D, axis=0))
            excited = s > 1e-12
            if not excited.any():
                continue
            Ds = D[:, excited] / s[excited]
            n = Ds.shape[0]
            G = Ds.T @ Ds / n + self.ridge * np.eye(Ds.shape[1])
            beta = np.linalg.solve(G, Ds.T @ R / n)   # (n_exc, n_out), standardised
            C[k][:, excited] = (beta / s[excited, None]).T
        return C
