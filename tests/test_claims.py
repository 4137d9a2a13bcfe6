"""scenarios.claim_figures against a direct computation on a synthetic result."""
import dataclasses

import numpy as np
import pytest

from _fake_results import fake_adaptation
from scenarios import CLAIM_CRITERIA, claim_figures


def _direct(res, phase, ref_key):
    idx = [r.trial - 1 for r in res.records if r.phase == phase][-5:]
    tr = res.trajectories
    hand = tr["hand"][idx].mean(axis=0)
    ref = tr[f"trial_{ref_key}_hand"][idx].mean(axis=0) if f"trial_{ref_key}_hand" in tr \
        else tr[f"{ref_key}_hand"]
    return idx, hand, ref


@pytest.mark.parametrize("per_trial_references", [False, True])
def test_block_figures_are_direct_means(per_trial_references):
    res = fake_adaptation(n_baseline=5, n_field=8, n_washout=7)
    if per_trial_references:
        n = len(res.records)
        shift = np.random.default_rng(3).normal(0, 2e-3, (n, 1, 2))
        tr = dict(res.trajectories)
        for key in ("null", "oracle"):
            tr[f"trial_{key}_hand"] = tr[f"{key}_hand"][None] + shift
        res = dataclasses.replace(res, trajectories=tr)
    fig = claim_figures(res)
    idx, hand, ref = _direct(res, "field", "oracle")
    field = [r for r in res.records if r.phase == "field"]
    gap = np.max(np.linalg.norm(hand - ref, axis=1))
    assert fig["r3_last_gap_m"] == pytest.approx(gap, rel=1e-12)
    assert fig["r3_last_gap_over_first"] == pytest.approx(gap / field[0].oracle_gap_m, rel=1e-12)
    target = res.trajectories["target_hand"]
    assert fig["r3_last_endpoint_m"] == pytest.approx(np.linalg.norm(hand[-1] - target))
    block = field[-5:]
    assert fig["r3_last_cost_ratio_of_means"] == pytest.approx(
        np.mean([r.cost for r in block]) / np.mean([r.oracle_cost for r in block]))
    ratios = sorted(r.cost / r.oracle_cost for r in block)
    assert fig["r3_last_cost_over_oracle"] == pytest.approx(ratios[len(ratios) // 2])
    base = [r for r in res.records if r.phase == "baseline"]
    assert fig["r1_cost_ratio_of_means"] == pytest.approx(
        np.mean([r.cost for r in base]) / np.mean([r.oracle_cost for r in base]))
    ratios = sorted(r.cost / r.oracle_cost for r in base[-5:])
    assert fig["r1_cost_ratio"] == pytest.approx(ratios[len(ratios) // 2])
    wash = [r for r in res.records if r.phase == "washout"]
    _, w_hand, w_ref = _direct(res, "washout", "null")
    e = target - res.trajectories["start_hand"]
    e_perp = np.array([-e[1], e[0]]) / np.linalg.norm(e)
    d = (w_hand - w_ref) @ e_perp
    assert fig["r4_last_washout_deviation_m"] == pytest.approx(d[np.argmax(np.abs(d))])
    assert fig["r4_first_washout_deviation_m"] == wash[0].deviation_m
    assert set(fig["holds"]) == set(CLAIM_CRITERIA)
    assert fig["holds"]["r3_last_gap"] == (fig["r3_last_gap_over_first"] <= 0.25)
    assert claim_figures(res, gap_ratio=1e9)["holds"]["r3_last_gap"]


def test_rejects_a_result_without_the_three_phases_or_trajectories():
    res = fake_adaptation()
    cut = dataclasses.replace(res, records=tuple(r for r in res.records if r.phase != "washout"))
    with pytest.raises(ValueError, match="baseline, field and washout"):
        claim_figures(cut)
    with pytest.raises(ValueError, match="trajectories"):
        claim_figures(dataclasses.replace(res, trajectories={}))


def _with_plan_offsets(res, trial, offset_perp):
    """``res`` with trial ``trial``'s planned path shifted by ``offset_perp`` [m]
    perpendicular to the reach (executed minus planned = -offset_perp there)."""
    tr = dict(res.trajectories)
    e = tr["target_hand"] - tr["start_hand"]
    e_perp = np.array([-e[1], e[0]]) / np.linalg.norm(e)
    plan = np.array(tr["plan_hand"], dtype=float)
    bump = np.sin(np.linspace(0.0, np.pi, plan.shape[1]))[:, None] * e_perp
    plan[trial - 1] = plan[trial - 1] + offset_perp * bump
    tr["plan_hand"] = plan
    return dataclasses.replace(res, trajectories=tr)


def test_aftereffect_sign_is_judged_on_prediction_errors():
    res = fake_adaptation(n_baseline=5, n_field=8, n_washout=7)
    f1 = next(r for r in res.records if r.phase == "field").trial
    w1 = next(r for r in res.records if r.phase == "washout").trial
    # field trial 1 pushed 30 mm to one side of its plan, washout trial 1 20 mm the other way
    opposite = _with_plan_offsets(_with_plan_offsets(res, f1, 0.03), w1, -0.02)
    fig = claim_figures(opposite)
    assert fig["r4_first_field_prediction_error_m"] == pytest.approx(-0.03, rel=1e-3)
    assert fig["r4_first_washout_prediction_error_m"] == pytest.approx(0.02, rel=1e-3)
    assert fig["holds"]["r4_sign"]
    same = _with_plan_offsets(_with_plan_offsets(res, f1, 0.03), w1, 0.02)
    assert not claim_figures(same)["holds"]["r4_sign"]
    small = _with_plan_offsets(_with_plan_offsets(res, f1, 0.03), w1, -0.005)
    assert not claim_figures(small)["holds"]["r4_sign"]  # opposite but below 1 cm
    # what the trial's noise draws did to the null plan is removed (common random numbers)
    tr = dict(opposite.trajectories)
    n = len(res.records)
    e = tr["target_hand"] - tr["start_hand"]
    e_perp = np.array([-e[1], e[0]]) / np.linalg.norm(e)
    bump = np.sin(np.linspace(0.0, np.pi, tr["null_hand"].shape[0]))[:, None] * e_perp
    trial_null = np.repeat(tr["null_hand"][None], n, axis=0)
    trial_null[w1 - 1] = trial_null[w1 - 1] + 0.05 * bump  # a draw that pushed 50 mm
    tr["trial_null_hand"] = trial_null
    noisy = claim_figures(dataclasses.replace(opposite, trajectories=tr))
    assert noisy["r4_first_washout_prediction_error_m"] == pytest.approx(0.02 - 0.05, rel=1e-3)
    assert not noisy["holds"]["r4_sign"]
    # the deviations from the null path are still reported, not judged
    assert fig["r4_first_washout_deviation_m"] == [r for r in res.records
                                                   if r.phase == "washout"][0].deviation_m


def test_gap_threshold_follows_the_learner_and_is_validated():
    from scenarios._claims import GAP_RATIO, GAP_RATIO_LWPR, default_gap_ratio

    res = fake_adaptation()
    assert default_gap_ratio(res) == GAP_RATIO
    for kind in ("lwpr", "two-rate-lwpr"):
        lwpr = dataclasses.replace(res, study=res.study.replace(learner={"kind": kind}))
        assert default_gap_ratio(lwpr) == GAP_RATIO_LWPR
    fig = claim_figures(lwpr)
    assert fig["holds"]["r3_last_gap"] == (fig["r3_last_gap_over_first"] <= GAP_RATIO_LWPR)
    for bad in (0, -0.1, float("nan"), "0.3", True):
        with pytest.raises(ValueError, match="gap_ratio"):
            claim_figures(res, gap_ratio=bad)


def test_cost_and_endpoint_claims_use_probe_executions_when_present():
    res = fake_adaptation(n_baseline=5, n_field=8, n_washout=7)
    rng = np.random.default_rng(5)
    base = [r.trial for r in res.records if r.phase == "baseline"][-5:]
    field = [r.trial for r in res.records if r.phase == "field"][-5:]
    trials = np.array(base + field)
    M = 6
    ref = 0.2 + rng.random((10, M))
    ratio = 1.0 + 0.3 * rng.random((10, M))
    end = rng.normal(0.002, 0.001, (10, M, 2))
    tr = dict(res.trajectories, probe_trials=trials, probe_cost=ref * ratio,
              probe_reference_cost=ref, probe_end=end,
              probe_reference_end=np.zeros((10, M, 2)))
    fig = claim_figures(dataclasses.replace(res, trajectories=tr))
    assert fig["claims_probe_draws"] == M
    assert fig["r1_cost_ratio"] == pytest.approx(np.median(ratio[:5]))
    assert fig["r3_last_cost_over_oracle"] == pytest.approx(np.median(ratio[5:]))
    assert fig["r3_last_endpoint_m"] == pytest.approx(
        np.linalg.norm(end[5:].reshape(-1, 2).mean(axis=0)))
    assert fig["r3_last_oracle_endpoint_m"] == 0.0
    assert fig["holds"]["r3_last_cost"] == (np.median(ratio[5:]) <= 1.1)
    # the block's own trials stay reported; without probes they are the judged figures
    plain = claim_figures(res)
    assert plain["claims_probe_draws"] == 0
    assert fig["r3_last_cost_block"] == plain["r3_last_cost_over_oracle"]
    assert fig["r3_last_endpoint_block_m"] == plain["r3_last_endpoint_m"]
    # probes of other trials than the blocks' are not used
    other = dict(tr, probe_trials=trials + 1)
    assert claim_figures(dataclasses.replace(res, trajectories=other))["claims_probe_draws"] == 0


def test_path_claims_use_probe_paths_when_present():
    """Gaps and washout deviations on the probe executions' mean paths, against a direct
    computation; the trials' own figures stay reported."""
    from scenarios import _measures as M

    res = fake_adaptation(n_baseline=5, n_field=8, n_washout=7)
    recs = res.records
    phase = {p: [r.trial for r in recs if r.phase == p] for p in ("baseline", "field", "washout")}
    trials = sorted(set(phase["baseline"][-5:] + phase["field"][-5:] + phase["field"][:1]
                        + phase["washout"][-5:] + phase["washout"][:1]))
    k, M_draws = len(trials), 4
    rng = np.random.default_rng(11)
    tr = res.trajectories
    T1 = tr["hand"].shape[1]
    hand = tr["hand"][np.array(trials) - 1] + rng.normal(0, 3e-3, (k, T1, 2))
    ref = tr["oracle_hand"][None] + rng.normal(0, 3e-3, (k, T1, 2))
    zeros = np.zeros((k, M_draws))
    probes = dict(tr, probe_trials=np.array(trials), probe_cost=zeros + 1.0,
                  probe_reference_cost=zeros + 1.0, probe_end=np.zeros((k, M_draws, 2)),
                  probe_reference_end=np.zeros((k, M_draws, 2)), probe_hand=hand,
                  probe_reference_hand=ref)
    fig = claim_figures(dataclasses.replace(res, trajectories=probes))
    row = {t: i for i, t in enumerate(trials)}

    def mean(ts, arr):
        return arr[[row[t] for t in ts]].mean(axis=0)

    f1, fb = phase["field"][:1], phase["field"][-5:]
    w1, wb = phase["washout"][:1], phase["washout"][-5:]
    first = M.path_gap(mean(f1, hand), mean(f1, ref))
    last = M.path_gap(mean(fb, hand), mean(fb, ref))
    ps, pt = tr["start_hand"], tr["target_hand"]
    w1_dev = M.deviation_from_path(mean(w1, hand), mean(w1, ref), ps, pt)
    wb_dev = M.deviation_from_path(mean(wb, hand), mean(wb, ref), ps, pt)
    assert fig["r3_first_gap_m"] == pytest.approx(first, rel=1e-12)
    assert fig["r3_last_gap_m"] == pytest.approx(last, rel=1e-12)
    assert fig["r3_last_gap_over_first"] == pytest.approx(last / first, rel=1e-12)
    assert fig["r4_first_washout_deviation_m"] == pytest.approx(w1_dev, rel=1e-12)
    assert fig["r4_last_over_first_washout"] == pytest.approx(abs(wb_dev) / abs(w1_dev), rel=1e-12)
    assert fig["holds"]["r3_last_gap"] == (last / first <= 0.25)
    plain = claim_figures(res)
    assert fig["r3_first_gap_trial_m"] == plain["r3_first_gap_m"]
    assert fig["r3_last_gap_block_m"] == plain["r3_last_gap_m"]
    assert fig["r4_first_washout_deviation_trial_m"] == plain["r4_first_washout_deviation_m"]
    # without the first field trial's probe the trials' own paths are judged
    missing = dict(probes, probe_trials=np.where(np.array(trials) == f1[0], -1, trials))
    assert claim_figures(dataclasses.replace(res, trajectories=missing))["r3_first_gap_m"] \
        == plain["r3_first_gap_m"]
