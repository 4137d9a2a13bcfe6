"""A minimal learner for protocol tests: predicts 0, offers no optional hooks."""
from __future__ import annotations

import numpy as np


class ZeroLearner:
    """The four ``ilqg_ld.Learner`` methods and nothing else (n_out = 2, predictions 0)."""

    n_out = 2
    num_rfs = [0, 0]

    def __init__(self, n_in: int):
        self.n_in = n_in

    def update(self, x, y):
        return np.zeros(self.n_out)

    def partial_fit(self, X, Y):
        return self

    def predict(self, X):
        return np.zeros((len(X), self.n_out))

    def predict_jacobian(self, X):
        return np.zeros((len(X), self.n_out)), np.zeros((len(X), self.n_out, self.n_in))
