"""Plants refuse states and arguments no muscle can have (issue 15: nothing silent).

Activations are a fraction of the maximal muscle force: outside [0, 1] (beyond the
documented slack ``arm_models._plant.ACTIVATION_SLACK``) a muscle would push or be more
than fully active. Every public entry point that takes activations refuses them with a
ValueError that names the argument, and the plant is left unchanged.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

import arm_models
from arm_models._plant import ACTIVATION_SLACK

ACTIVATION_PLANTS = ["todorov-li", "mujoco"]
U = np.full(6, 0.2)
DT = 0.01


@pytest.fixture(scope="module", params=ACTIVATION_PLANTS)
def plant(request):
    return arm_models.make_plant(request.param)


def _state(plant, a):
    x = plant.default_state()
    x[4:] = a
    return x


def _calls(plant, a):
    x = _state(plant, a)
    q, qd = x[:2], x[2:4]
    yield "X[..., 4:] (activations)", lambda: plant.step(x, U, DT)
    yield "X[..., 4:] (activations)", lambda: plant.dynamics(x, U)
    yield "x0[..., 4:] (activations)", lambda: plant.rollout(x, np.tile(U, (3, 1)), DT)
    yield "a", lambda: plant.muscle_forces(q, qd, x[4:])
    yield "a", lambda: plant.joint_torques(q, qd, x[4:])
    yield "a", lambda: plant.activation_step(x[4:], U, DT)
    if hasattr(plant, "linearize"):
        yield "X[..., 4:] (activations)", lambda: plant.linearize(x[None], U[None], DT)


@pytest.mark.parametrize("a", [-1.0, 5.0, -1e-3, 1.001])
def test_activations_outside_0_1_are_refused(plant, a):
    for name, call in _calls(plant, np.r_[a, np.full(5, 0.3)]):
        with pytest.raises(ValueError, match="^" + re.escape(name) + r" must lie in \[0, 1\].*got range"):
            call()


@pytest.mark.parametrize("a", [0.0, 1.0, -0.5 * ACTIVATION_SLACK, 1.0 + 0.5 * ACTIVATION_SLACK])
def test_activations_in_range_or_within_the_slack_are_accepted(plant, a):
    for _, call in _calls(plant, np.r_[a, np.full(5, 0.3)]):
        out = call()
        assert np.all(np.isfinite(out[0] if isinstance(out, tuple) else out))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_activations_are_refused(plant, bad):
    for _, call in _calls(plant, np.r_[bad, np.full(5, 0.3)]):
        with pytest.raises(ValueError, match="non-finite"):
            call()


def test_an_overshooting_euler_step_is_refused_at_the_next_step():
    # Euler with dt above the activation time constant leaves [0, 1]; the next step says so
    arm = arm_models.make_plant("todorov-li")
    x = arm.default_state()
    dt = 0.2
    x1 = arm.step(x, np.ones(6), dt)
    assert x1[4:].max() > 1.0 + ACTIVATION_SLACK  # the premise: one step overshoots
    with pytest.raises(ValueError, match=r"X\[\.\.\., 4:\] \(activations\).*reduce dt"):
        arm.step(x1, np.ones(6), dt)
