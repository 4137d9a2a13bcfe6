"""Motor babbling: seeded, in the joint box, consistent with the plant's own step."""
from __future__ import annotations

import numpy as np
import pytest

import arm_models
from scenarios._babble import babble

LO = np.radians([20.0, 20.0])
HI = np.radians([100.0, 100.0])


@pytest.fixture(scope="module")
def arm():
    return arm_models.KawatoArm()


def test_babble_is_seeded_and_in_range(arm):
    a = babble(arm, 1500, dt=0.01, seed=3, q_low=LO, q_high=HI)
    b = babble(arm, 1500, dt=0.01, seed=3, q_low=LO, q_high=HI)
    c = babble(arm, 1500, dt=0.01, seed=4, q_low=LO, q_high=HI)
    assert a.n_samples == 1500
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.U, b.U)
    assert not np.array_equal(a.X, c.X)
    # every recorded transition stays inside the box, commands inside the bounds
    for arr in (a.X, a.X_next):
        assert np.all(arr[:, :2] >= LO) and np.all(arr[:, :2] <= HI)
    assert np.all(a.U >= 0.0) and np.all(a.U <= 1.0)
    # the data excite the arm: real movement, not only rest
    assert np.percentile(np.abs(a.X[:, 2:4]), 90) > 1.0


def test_babble_transitions_are_plant_steps_and_piecewise_constant(arm):
    d = babble(arm, 800, dt=0.01, seed=0, q_low=LO, q_high=HI, hold_s=(0.05, 0.1))
    np.testing.assert_allclose(d.X_next, arm.step(d.X, d.U, 0.01), rtol=0, atol=1e-12)
    same_ep = d.episode[1:] == d.episode[:-1]
    # within an episode, consecutive transitions chain
    np.testing.assert_array_equal(d.X[1:][same_ep], d.X_next[:-1][same_ep])
    # commands are held for 5..10 steps: at most one switch per 5 steps
    switches = np.any(d.U[1:] != d.U[:-1], axis=1) & same_ep
    assert switches.sum() <= same_ep.sum() / 5 + d.episode.max() + 1
    # episodes start at rest
    starts = np.r_[True, ~same_ep]
    np.testing.assert_array_equal(d.X[starts, 2:4], 0.0)


def test_u_exponent_skews_commands_low(arm):
    d1 = babble(arm, 2000, dt=0.01, seed=1, q_low=LO, q_high=HI)
    d3 = babble(arm, 2000, dt=0.01, seed=1, q_low=LO, q_high=HI, u_exponent=3.0)
    assert d3.U.mean() < 0.6 * d1.U.mean()


def _holds(d):
    """Commands at the start of every hold: episode starts and command changes."""
    new = np.r_[True, (d.episode[1:] != d.episode[:-1]) | np.any(d.U[1:] != d.U[:-1], axis=1)]
    return d.U[new]


def test_p_silent_fraction_is_binomial(arm):
    # each muscle of each drawn command is silent with probability p_silent; a hold is
    # counted once however long it lasts (a drawn, non-silent u is never exactly u_min)
    p = 0.3
    d = babble(arm, 6000, dt=0.01, seed=2, q_low=LO, q_high=HI, p_silent=p)
    holds = _holds(d)
    n = holds.size
    assert holds.shape[0] > 300
    frac = np.mean(holds == 0.0)
    assert abs(frac - p) < 4.0 * np.sqrt(p * (1 - p) / n)
    # independent per muscle: every muscle silent about equally often
    per_muscle = np.mean(holds == 0.0, axis=0)
    assert np.all(np.abs(per_muscle - p) < 4.5 * np.sqrt(p * (1 - p) / holds.shape[0]))
    # without p_silent, no command component sits at u_min
    assert not np.any(_holds(babble(arm, 2000, dt=0.01, seed=2, q_low=LO, q_high=HI)) == 0.0)


def test_p_silent_is_seeded(arm):
    a = babble(arm, 800, dt=0.01, seed=9, q_low=LO, q_high=HI, p_silent=0.5)
    b = babble(arm, 800, dt=0.01, seed=9, q_low=LO, q_high=HI, p_silent=0.5)
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.U, b.U)


@pytest.mark.parametrize("p_silent", [0.0, 0.6])
def test_random_stream_replays(arm, p_silent):
    # the first episode's draws, replayed from the seed: start posture, command (plus the
    # silence mask only when p_silent > 0), hold time. p_silent=0 draws nothing extra, so
    # its data are those of the code before p_silent existed.
    d = babble(arm, 300, dt=0.01, seed=4, q_low=LO, q_high=HI, u_exponent=2.0,
               p_silent=p_silent)
    rng = np.random.default_rng(4)
    q = rng.uniform(LO, HI)
    u = rng.random(arm.n_u) ** 2.0
    if p_silent > 0:
        u = np.where(rng.random(arm.n_u) < p_silent, 0.0, u)
    hold = max(1, int(round(rng.uniform(0.05, 0.2) / 0.01)))
    np.testing.assert_array_equal(d.X[0, :2], q)
    np.testing.assert_array_equal(d.U[0], u)
    first = d.episode == 0
    assert first.sum() > hold  # the episode outlives the first hold
    np.testing.assert_array_equal(d.U[:hold], np.broadcast_to(u, (hold, arm.n_u)))
    assert np.any(d.U[hold] != u)
    if p_silent == 0.0:
        e = babble(arm, 300, dt=0.01, seed=4, q_low=LO, q_high=HI, u_exponent=2.0)
        np.testing.assert_array_equal(d.U, e.U)


@pytest.mark.parametrize("kwargs, match", [
    ({"p_silent": 1.0}, "p_silent must be < 1"),
    ({"p_silent": -0.1}, "p_silent must be >= 0"),
    ({"p_silent": float("nan")}, "p_silent must be finite"),
    ({"n_samples": 0}, "n_samples"),
    ({"q_low": HI, "q_high": LO}, "q_high"),
    ({"hold_s": (0.2, 0.1)}, "hold_s"),
    ({"dt": -0.01}, "dt"),
    ({"n_parallel": 0}, "n_parallel must be >= 1"),
])
def test_babble_rejects_bad_input(arm, kwargs, match):
    args = dict(n_samples=10, dt=0.01, seed=0, q_low=LO, q_high=HI)
    args.update(kwargs)
    n = args.pop("n_samples")
    with pytest.raises(ValueError, match=match):
        babble(arm, n, **args)


def test_p_silent_type_checked(arm):
    with pytest.raises(TypeError, match="p_silent must be a real number"):
        babble(arm, 10, dt=0.01, seed=0, q_low=LO, q_high=HI, p_silent="0.5")


def test_babble_gives_up_on_a_box_too_small(arm):
    tiny_lo = np.radians([45.0, 70.0])
    with pytest.raises(ValueError, match="max_resets"):
        babble(arm, 500, dt=0.01, seed=0, q_low=tiny_lo, q_high=tiny_lo + 1e-4, max_resets=50)


# ------------------------------------------------------------------ parallel arms
def _chain_checks(d, arm, hold_steps):
    """Per-episode checks of interleaved data: chaining, rest starts, holds, length."""
    np.testing.assert_allclose(d.X_next, arm.step(d.X, d.U, 0.01), rtol=0, atol=1e-12)
    for e in np.unique(d.episode):
        idx = np.flatnonzero(d.episode == e)
        X, U, Xn = d.X[idx], d.U[idx], d.X_next[idx]
        np.testing.assert_array_equal(X[1:], Xn[:-1])  # one arm's consecutive steps chain
        np.testing.assert_array_equal(X[0, 2:4], 0.0)  # every episode starts at rest
        assert len(idx) <= 100  # episode_s = 1 s at dt = 0.01
        runs = np.flatnonzero(np.r_[True, np.any(U[1:] != U[:-1], axis=1), True])
        lengths = np.diff(runs)[:-1]  # every hold but the last (cut by the episode end)
        assert np.all(lengths >= hold_steps[0]) and np.all(lengths <= hold_steps[1])


def test_parallel_babbling_interleaves_valid_episodes(arm):
    d = babble(arm, 3000, dt=0.01, seed=2, q_low=LO, q_high=HI, episode_s=1.0,
               hold_s=(0.05, 0.1), p_silent=0.5, n_parallel=20)
    assert d.n_samples == 3000
    for arr in (d.X, d.X_next):
        assert np.all(arr[:, :2] >= LO) and np.all(arr[:, :2] <= HI)
    _chain_checks(d, arm, (5, 10))
    # interleaved: consecutive samples mostly come from different arms
    assert np.mean(d.episode[1:] != d.episode[:-1]) > 0.9
    # episodes numbered 0.. in order of first appearance
    first = np.unique(d.episode, return_index=True)[1]
    assert np.all(np.diff(first) > 0) and d.episode.min() == 0
    # same statistics of commands as one arm: silent share near p_silent
    assert abs(np.mean(_holds(d) == 0.0) - 0.5) < 0.05


def test_parallel_babbling_is_seeded(arm):
    kw = dict(dt=0.01, q_low=LO, q_high=HI, n_parallel=10)
    a = babble(arm, 500, seed=5, **kw)
    b = babble(arm, 500, seed=5, **kw)
    c = babble(arm, 500, seed=6, **kw)
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.U, b.U)
    assert not np.array_equal(a.X, c.X)
