"""Reaching study: analytic vs learned iLQG to several targets on the unperturbed arm."""
from __future__ import annotations

import numpy as np
import pytest

import scenarios
from scenarios._study import Study


@pytest.fixture(scope="module")
def reach():
    base = Study.default("reaching", "kawato").to_dict()
    study = Study.from_dict({**base, "kind": "reaching", "n_baseline": 5,
                             "targets_deg": [[80.0, 40.0], [60.0, 90.0]],
                             "learner": {**base["learner"], "n_babble": 4000}})
    calls = []
    return study, scenarios.run_reaching(study, progress=lambda d, n, r: calls.append(d)), calls


def test_records_and_trajectories(reach):
    study, res, calls = reach
    assert calls == [1, 2, 3, 4]
    assert [(r.target_index, r.planner) for r in res.records] == [
        (0, "analytic"), (0, "learned"), (1, "analytic"), (1, "learned")]
    T = study.n_steps
    for key in ("analytic_hand", "learned_hand"):
        assert res.trajectories[key].shape == (2, T + 1, 2)
    assert res.trajectories["target_hand"].shape == (2, 2)
    assert res.trajectories["learned_U"].min() >= 0 and res.trajectories["learned_U"].max() <= 1
    for r in res.records:
        assert np.isfinite(r.cost) and np.isfinite(r.endpoint_error_m)
    assert "target 2" in res.summary()


def test_analytic_planner_reaches_and_learned_planner_gets_close(reach):
    _, res, _ = reach
    for r in res.records:
        if r.planner == "analytic":
            assert r.endpoint_error_m < 1e-3 and r.cost_ratio == 1.0
        else:
            # after babbling and 5 practice reaches (R1's endpoint criterion is 1 cm)
            assert r.endpoint_error_m < 0.01
            assert r.practice_trials == 5 and r.cost_ratio >= 0.99


def test_rejects_non_study():
    with pytest.raises(TypeError, match="scenarios.Study"):
        scenarios.run_reaching("kawato")


def test_practice_trials_use_the_study_loop_settings():
    base = Study.default("reaching", "kawato")
    study = base.replace(n_baseline=1, learner={"n_babble": 1500}, loop={"passes": 2})
    res = scenarios.run_reaching(study)
    assert res.config["loop"] == study.loop.to_dict() and res.config["loop"]["passes"] == 2
    learned = [r for r in res.records if r.planner == "learned"]
    n_explore = study.loop.explore_trials * study.n_steps
    assert res.config["explore"][0]["n_updates"] == n_explore
    assert learned[0].n_updates == 1500 + n_explore + 2 * study.n_steps
    assert res.config["babble"]["clip_to_limits"] is False  # Kawato PLANT_DEFAULTS
    # the default learner: a GP fitted to the babbling (no receptive fields), the fast
    # hand-force model's RFs (in hand coordinates, not stored as input-space centres) from
    # the exploratory reaches and the practice trial
    assert res.config["model"]["learner"] == "gp-lwpr"
    assert res.config["model"]["gp_fitted_rows"] == 1500
    assert res.config["babble"]["num_rfs_slow"] == [0, 0]
    assert res.config["model"]["fast_map"]["kind"] == "hand_force"
    assert "fast_rf_centers_0" not in res.trajectories
    assert min(learned[-1].num_rfs) > 0


def test_derivative_ablation_reaches_the_practice_trials(monkeypatch):
    # loop.derivatives = "plant": every learned plan of a reaching study (exploration and
    # practice) linearises with the plant's null-field model, built once per target
    from scenarios import _setup as S

    real, built, used = S.planning_linearizer, [], []

    def counting(task, loop, field=None):
        lin = real(task, loop, field)
        built.append(field)

        def linearize(X, U):
            used.append(1)
            return lin(X, U)
        return linearize

    monkeypatch.setattr(S, "planning_linearizer", counting)
    base = Study.default("reaching", "kawato").to_dict()
    study = Study.from_dict({**base, "kind": "reaching", "n_baseline": 2,
                             "targets_deg": [[80.0, 40.0], [60.0, 90.0]],
                             "learner": {**base["learner"], "n_babble": 1500},
                             "loop": {**base["loop"], "derivatives": "plant",
                                      "explore_trials": 1}})
    res = scenarios.run_reaching(study)
    assert built == [None, None] and len(used) >= 2 * 3  # >= one linearisation per plan
    assert res.config["loop"]["derivatives"] == "plant"
