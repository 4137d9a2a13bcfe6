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
    assert fig["r3_last_cost_over_oracle"] == pytest.approx(
        np.mean([r.cost for r in block]) / np.mean([r.oracle_cost for r in block]))
    base = [r for r in res.records if r.phase == "baseline"]
    assert fig["r1_cost_ratio"] == pytest.approx(
        np.mean([r.cost for r in base]) / np.mean([r.oracle_cost for r in base]))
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
