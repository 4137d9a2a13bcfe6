"""Shared pytest setup: headless plotting, the LWPR cross reference data, a babbled Kawato model."""
from __future__ import annotations

import matplotlib
import pytest

matplotlib.use("Agg")


@pytest.fixture(scope="session")
def cross_data():
    """LWPR cross reference data (X_train, Y_train, X_test, Y_test) from tests/data,
    checksum-verified."""
    from _cross_data import load

    return load()


@pytest.fixture(scope="module")
def kawato_model():
    """(arm, model, data): a LearnedDynamics of the Kawato arm from 3000 babbling samples
    (dt = 0.01 s, seed 0, joints in [20, 100] deg); built once per test module."""
    import numpy as np

    import arm_models
    import ilqg_ld
    from scenarios._babble import babble

    arm = arm_models.KawatoArm()
    lo, hi = np.radians([20.0, 20.0]), np.radians([100.0, 100.0])
    data = babble(arm, 3000, dt=0.01, seed=0, q_low=lo, q_high=hi)
    model = ilqg_ld.LearnedDynamics(arm, 0.01)
    model.learn(data.X, data.U, data.X_next)
    return arm, model, data
