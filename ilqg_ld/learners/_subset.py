"""A learner that sees only some of its inputs.

:class:`InputSubset` feeds a learner a subset of the inputs, e.g. only the joint
angles for the residual of a constant hand force field (tau = J(q)^T F depends
on q alone); its Jacobian has zero columns for the unused inputs, so the
learner cannot attribute the residual to commands or velocities that merely
co-vary with the angles along the repeated reaching path.
"""
from __future__ import annotations

import numpy as np

from .._deprecation import renamed_method
from ..validation import as_float_array, check_int, check_trailing_dim


class InputSubset:
    """A learner that sees only some of the inputs.

    Parameters
    ----------
    learner : Learner
        Learner with ``n_in == len(indices)``.
    indices : sequence of int
        Which of the ``n_in`` full inputs it sees, in order (distinct, in range).
    n_in : int
        Full input dimension.

    Attributes
    ----------
    learner : Learner
        The wrapped learner.
    indices : tuple of int
    n_in, n_out : int
    """

    def __init__(self, learner, indices, n_in):
        self.n_in = check_int(n_in, "n_in", low=1)
        idx = tuple(check_int(i, f"indices[{k}]", low=0, high=self.n_in - 1)
                    for k, i in enumerate(indices))
        if not idx or len(set(idx)) != len(idx):
            raise ValueError(f"indices must be distinct input indices, got {list(indices)!r}")
        inner = getattr(learner, "n_in", None)
        if inner is not None and int(inner) != len(idx):
            raise ValueError(f"learner must have n_in = len(indices) = {len(idx)}, got {inner}")
        self.learner = learner
        self.indices = idx
        self.n_out = int(getattr(learner, "n_out", 2))

    def __repr__(self):
        return f"InputSubset({self.learner!r}, indices={list(self.indices)}, n_in={self.n_in})"

    def _sub(self, X):
        X = np.atleast_2d(as_float_array(X, "X"))
        check_trailing_dim(X, self.n_in, "X")
        return X[:, list(self.indices)]

    @property
    def num_rfs(self):
        """The wrapped learner's size measure."""
        n = self.learner.num_rfs
        return n() if callable(n) else n

    def update(self, x, y):
        """Learn one sample x (n_in,) -> y (n_out,) from the selected inputs."""
        return self.learner.update(self._sub(x)[0], y)

    def partial_fit(self, X, Y):
        """Learn a batch X (n, n_in) -> Y (n, n_out); returns self."""
        self.learner.partial_fit(self._sub(X), Y)
        return self

    def predict(self, X):
        """Predictions (n, n_out) for X (n, n_in)."""
        return self.learner.predict(self._sub(X))

    def predict_conf(self, X, *args, **kwargs):
        """The wrapped learner's ``predict_conf`` on the selected inputs."""
        return self.learner.predict_conf(self._sub(X), *args, **kwargs)

    def predict_jacobian(self, X):
        """Predictions and their derivative with respect to all inputs.

        Parameters
        ----------
        X : array_like, shape (n, n_in)
            Full inputs, raw units.

        Returns
        -------
        Y : ndarray, shape (n, n_out)
        J : ndarray, shape (n, n_out, n_in)
            dY/dX; the columns of the unused inputs are zero.
        """
        Y, Js = self.learner.predict_jacobian(self._sub(X))
        Js = np.asarray(Js, dtype=np.float64).reshape(-1, self.n_out, len(self.indices))
        J = np.zeros(Js.shape[:2] + (self.n_in,))
        J[:, :, list(self.indices)] = Js
        return Y, J

    def rf_centers(self, output=0):
        """The wrapped learner's RF centers (n_rf, n_in); unused inputs are NaN."""
        c = np.asarray(self.learner.rf_centers(output), dtype=np.float64)
        out = np.full((c.shape[0], self.n_in), np.nan)
        out[:, list(self.indices)] = c
        return out

    rf_centres = renamed_method("rf_centers", "rf_centres")

    def kernel_view(self):
        """The wrapped learner's kernel view on the selected inputs (the Learner hook).

        Returns
        -------
        ilqg_ld._kernel_view.SubsetView or None
            The wrapped learner's view with :attr:`indices` and :attr:`n_in`;
            None if it has none.
        """
        from .._kernel_view import SubsetView, kernel_view_of

        view = kernel_view_of(self.learner)
        return None if view is None else SubsetView(view, self.indices, self.n_in)

    def config(self):
        """JSON-able description: the selected inputs and the wrapped learner's ``config()``.

        Returns
        -------
        dict
            ``{"kind": "input_subset", "indices": [...], "n_in": int, "learner": ...}``
            (``{"kind": <class name>}`` for a learner without ``config``).
        """
        hook = getattr(self.learner, "config", None)
        inner = hook() if callable(hook) else {"kind": type(self.learner).__name__}
        return {"kind": "input_subset", "indices": list(self.indices), "n_in": self.n_in,
                "learner": inner}
