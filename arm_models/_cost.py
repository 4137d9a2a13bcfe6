"""Task costs of reaching movements, as iLQG needs them."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilqg_ld.validation import as_float_array, check_int, check_real


@dataclass(frozen=True)
class ReachCost:
    """The iLQG-LD reaching cost in joint space, NumPy and casadi forms.

    ``J = w_p |q_N - q*|^2 + w_v |qdot_N|^2 + w_e sum_k |u_k|^2 dt``: final joint-angle
    error, final velocity and summed squared commands (Mitrovic, Klanke & Vijayakumar
    2010, supporting information). The running cost includes the dt factor and is summed
    over the T applied controls.

    Parameters
    ----------
    q_target : array_like, shape (2,)
        Target joint angles q* [rad].
    w_p : float
        Final joint-angle error weight [1/rad^2].
    w_v : float
        Final joint-velocity weight [s^2/rad^2].
    w_e : float
        Effort weight [1/s] on ``sum |u|^2 dt``.
    dt : float
        Control interval [s].
    n_x, n_u : int
        State and control dimensions (activation states carry no cost).
    """

    q_target: np.ndarray
    w_p: float
    w_v: float
    w_e: float
    dt: float
    n_x: int
    n_u: int

    @classmethod
    def from_weights(cls, weights, q_target, dt, n_x, n_u) -> "ReachCost":
        """Build from an object with ``w_p``, ``w_v``, ``w_e`` (e.g. ``scenarios.CostWeights``).

        Parameters
        ----------
        weights : object
            Has ``w_p`` [1/rad^2], ``w_v`` [s^2/rad^2] and ``w_e`` [1/s], each >= 0.
        q_target : array_like, shape (2,)
            Target joint angles [rad].
        dt : float
            Control interval [s], > 0.
        n_x, n_u : int
            State (>= 4) and control (>= 1) dimensions.

        Returns
        -------
        ReachCost
        """
        qt = as_float_array(q_target, "q_target", shape=(2,)).copy()
        qt.setflags(write=False)
        return cls(qt, check_real(weights.w_p, "weights.w_p", low=0.0),
                   check_real(weights.w_v, "weights.w_v", low=0.0),
                   check_real(weights.w_e, "weights.w_e", low=0.0),
                   check_real(dt, "dt", low=0.0, low_open=True),
                   check_int(n_x, "n_x", low=4), check_int(n_u, "n_u", low=1))

    # -- NumPy, vectorised over leading axes (the Problem contract)
    def running(self, X, U, t=None):
        """Running cost ``w_e dt |u|^2`` (includes the dt factor), shape (...)."""
        return self.w_e * self.dt * np.sum(np.asarray(U) ** 2, axis=-1)

    def final(self, X):
        """Final cost ``w_p |q - q*|^2 + w_v |qdot|^2``, shape (...)."""
        X = np.asarray(X)
        return (self.w_p * np.sum((X[..., 0:2] - self.q_target) ** 2, axis=-1)
                + self.w_v * np.sum(X[..., 2:4] ** 2, axis=-1))

    def total(self, X, U) -> float:
        """Cost of a trajectory X (T+1, n_x), U (T, n_u)."""
        return float(np.sum(self.running(X[:-1], U)) + self.final(X[-1]))

    def quadratize(self, X, U):
        """Exact cost derivatives along a trajectory (the ``Problem.quadratize`` hook).

        Parameters
        ----------
        X : ndarray, shape (T+1, n_x)
        U : ndarray, shape (T, n_u)

        Returns
        -------
        lx (T, n_x), lu (T, n_u), lxx (T, n_x, n_x), lux (T, n_u, n_x), luu (T, n_u, n_u),
        lfx (n_x,), lfxx (n_x, n_x)
        """
        U = np.asarray(U, dtype=np.float64)
        X = np.asarray(X, dtype=np.float64)
        T, n_x, n_u = U.shape[0], self.n_x, self.n_u
        c = 2.0 * self.w_e * self.dt
        lu = c * U
        luu = np.broadcast_to(c * np.eye(n_u), (T, n_u, n_u)).copy()
        lfx = np.zeros(n_x)
        lfx[0:2] = 2.0 * self.w_p * (X[-1, 0:2] - self.q_target)
        lfx[2:4] = 2.0 * self.w_v * X[-1, 2:4]
        lfxx = np.zeros((n_x, n_x))
        lfxx[[0, 1], [0, 1]] = 2.0 * self.w_p
        lfxx[[2, 3], [2, 3]] = 2.0 * self.w_v
        return (np.zeros((T, n_x)), lu, np.zeros((T, n_x, n_x)), np.zeros((T, n_u, n_x)), luu,
                lfx, lfxx)

    # -- casadi
    def casadi_functions(self):
        """casadi.Function ``(x, u) -> l`` and ``(x) -> lf`` of the same cost."""
        import casadi as ca

        x = ca.SX.sym("x", self.n_x)
        u = ca.SX.sym("u", self.n_u)
        qt = ca.DM(self.q_target.reshape(2, 1))
        l = self.w_e * self.dt * ca.sumsqr(u)
        lf = self.w_p * ca.sumsqr(x[0:2] - qt) + self.w_v * ca.sumsqr(x[2:4])
        return (ca.Function("running_cost", [x, u], [l], ["x", "u"], ["l"]),
                ca.Function("final_cost", [x], [lf], ["x"], ["lf"]))

    def config(self) -> dict:
        """JSON-able description: target [rad], weights and dt [s]."""
        return {"q_target_rad": [float(v) for v in self.q_target], "w_p": self.w_p,
                "w_v": self.w_v, "w_e": self.w_e, "dt": self.dt}
