"""The plant's own model as a fixed learner.

:class:`PlantPrior` is a fixed :class:`ilqg_ld.Learner`: the unperturbed
plant's own joint accelerations at the learner inputs z. As the slow part of a
:class:`ilqg_ld.TwoRateLearner` (``learn_slow=False``) it leaves the fast model
only the perturbation (a force field) to learn: the "known arm" case of
iLQG-LD, in which the planner's base model has exact derivatives and only the
field is learned from the reaches.
"""
from __future__ import annotations

import numpy as np

from ilqg_ld.validation import as_float_array, check_int, check_trailing_dim


class PlantPrior:
    """The plant's unperturbed accelerations as a fixed (non-learning) Learner.

    ``predict(z)`` is the continuous-time qddot of ``plant.dynamics`` without a
    field at the learner input z = (q, qdot, u) (plants without activation state)
    or z = (q, qdot, a) (activation plants, whose qddot does not depend on u
    directly); ``predict_jacobian`` differentiates it by central differences.
    For a plant stepped by one explicit-Euler step (the Kawato arm's default)
    this is exactly the map :class:`ilqg_ld.LearnedDynamics` learns; for other
    integrators it is the continuous-time approximation of it.

    Parameters
    ----------
    plant : arm_models.Plant
        The plant (its ``dynamics``, ``n_u``, ``n_act``, ``n_x`` are used).
    fd_step : float, default=1e-6
        Central-difference step of the Jacobian, in input units.

    Attributes
    ----------
    n_in, n_out : int
        4 + (n_u or n_act), and 2.
    num_rfs : list of int
        ``[0, 0]`` (no receptive fields).

    Notes
    -----
    It does not learn: ``update`` and ``partial_fit`` raise TypeError. Use it as
    the consolidated slow model, ``TwoRateLearner(PlantPrior(plant), fast,
    learn_slow=False)``.
    """

    def __init__(self, plant, *, fd_step: float = 1e-6):
        for attr in ("dynamics", "n_u", "n_act", "n_x"):
            if not hasattr(plant, attr):
                raise TypeError(f"plant must be an arm_models plant with {attr}; got "
                                f"{type(plant).__name__}")
        self.plant = plant
        self.n_act = int(plant.n_act)
        self.n_u = int(plant.n_u)
        self.n_in = 4 + (self.n_act if self.n_act else self.n_u)
        self.n_out = 2
        self.fd_step = float(fd_step)
        if not (self.fd_step > 0 and np.isfinite(self.fd_step)):
            raise ValueError(f"fd_step must be a positive finite number, got {fd_step!r}")
        self.num_rfs = [0, 0]

    def __repr__(self):
        return f"PlantPrior({getattr(self.plant, 'name', type(self.plant).__name__)!r})"

    def _query(self, X):
        X = as_float_array(X, "X")
        X = np.atleast_2d(X)
        if X.ndim != 2:
            raise ValueError(f"X must have shape (n, {self.n_in}), got {X.shape}")
        check_trailing_dim(X, self.n_in, "X")
        return X

    def _qdd(self, Z):
        if self.n_act:
            X, U = Z, np.zeros(Z.shape[:-1] + (self.n_u,))
        else:
            X, U = Z[..., :4], Z[..., 4:]
        return np.asarray(self.plant.dynamics(X, U), dtype=np.float64)[..., 2:4]

    def predict(self, X):
        """Unperturbed qddot [rad/s^2] at inputs X (n, n_in), shape (n, 2)."""
        return self._qdd(self._query(X))

    def predict_jacobian(self, X):
        """Unperturbed qddot and its derivative, by central differences.

        One batched plant call serves all 2 n_in perturbations; commands and
        activations at their bounds are differenced one-sided (the plant clips
        them, so a central difference there would halve the derivative).

        Parameters
        ----------
        X : array_like, shape (n, n_in)
            Learner inputs z: q [rad], qdot [rad/s], then u or a.

        Returns
        -------
        Y : ndarray, shape (n, 2)
            qddot [rad/s^2].
        J : ndarray, shape (n, 2, n_in)
            d qddot / d z, raw units.
        """
        Z = self._query(X)
        n, m = Z.shape
        h = self.fd_step * np.maximum(1.0, np.abs(Z))
        h = (Z + h) - Z  # exactly representable steps
        E = np.zeros((m, n, m))
        E[np.arange(m), :, np.arange(m)] = h.T
        Zp = (Z[None] + E).reshape(-1, m)
        Zm = (Z[None] - E).reshape(-1, m)
        # keep commands (activations) inside [u_min, u_max]: the plant clips or rejects them
        n_c = m - 4
        lo = np.r_[np.full(4, -np.inf), np.broadcast_to(self.plant.u_min, (n_c,))]
        hi = np.r_[np.full(4, np.inf), np.broadcast_to(self.plant.u_max, (n_c,))]
        Zp, Zm = np.minimum(Zp, hi), np.maximum(Zm, lo)
        Yp = self._qdd(Zp).reshape(m, n, 2)
        Ym = self._qdd(Zm).reshape(m, n, 2)
        width = (Zp - Zm).reshape(m, n, m)[np.arange(m), :, np.arange(m)]  # (m, n)
        J = ((Yp - Ym) / width[:, :, None]).transpose(1, 2, 0)
        return self._qdd(Z), J

    def predict_conf(self, X, *, return_w_max=False):
        """Predictions with zero uncertainty (the prior is known everywhere).

        Parameters
        ----------
        X : array_like, shape (n, n_in)
            Learner inputs z.
        return_w_max : bool, default=False
            Also return w_max = 1 (full coverage), as LWPR reports it.

        Returns
        -------
        Y : ndarray, shape (n, 2)
            qddot [rad/s^2].
        conf : ndarray, shape (n, 2)
            Zeros [rad/s^2].
        w_max : ndarray, shape (n, 2)
            Ones; only if ``return_w_max``.
        """
        Y = self.predict(X)
        out = (Y, np.zeros_like(Y))
        return out + (np.ones_like(Y),) if return_w_max else out

    def rf_centers(self, output=0):
        """No receptive fields: an empty (0, n_in) array."""
        check_int(output, "output", low=0, high=1)
        return np.empty((0, self.n_in))

    def rf_centres(self, output=0):
        """Deprecated alias of :meth:`rf_centers` (emits a DeprecationWarning)."""
        import warnings

        warnings.warn("PlantPrior.rf_centres is deprecated; use rf_centers", DeprecationWarning,
                      stacklevel=2)
        return self.rf_centers(output)

    def config(self):
        """JSON-able description: ``{"kind": "prior", "plant": name, "fd_step": float}``.

        Returns
        -------
        dict
        """
        name = getattr(self.plant, "name", type(self.plant).__name__)
        return {"kind": "prior", "plant": str(name), "fd_step": self.fd_step}

    def update(self, x, y):
        """Not supported: a PlantPrior is fixed (raises TypeError)."""
        raise TypeError("PlantPrior does not learn; use it as the consolidated slow model of "
                        "TwoRateLearner(PlantPrior(plant), fast, learn_slow=False)")

    def partial_fit(self, X, Y):
        """Not supported: a PlantPrior is fixed (raises TypeError)."""
        self.update(X, Y)
