"""scenarios.claim_figures against a direct reading of the records of a synthetic result."""
import dataclasses

import pytest

from _fake_results import fake_adaptation
from scenarios import CLAIM_CRITERIA, claim_figures


def test_figures_read_the_records_directly():
    res = fake_adaptation()
    fig = claim_figures(res)
    base = [r for r in res.records if r.phase == "baseline"][-1]
    field = [r for r in res.records if r.phase == "field"]
    wash = [r for r in res.records if r.phase == "washout"]
    assert fig["r1_cost_ratio"] == base.cost / res.references["null"].cost
    assert fig["r3_last_gap_over_first"] == field[-1].oracle_gap_m / field[0].oracle_gap_m
    assert fig["r4_first_washout_deviation_m"] == wash[0].deviation_m
    assert set(fig["holds"]) == set(CLAIM_CRITERIA)
    # the synthetic washout has the opposite sign of the field's first trial
    assert fig["holds"]["r4_sign"] == (abs(wash[0].deviation_m) >= 0.01)


def test_rejects_a_result_without_the_three_phases():
    res = fake_adaptation()
    res = dataclasses.replace(res, records=tuple(r for r in res.records if r.phase != "washout"))
    with pytest.raises(ValueError, match="baseline, field and washout"):
        claim_figures(res)
