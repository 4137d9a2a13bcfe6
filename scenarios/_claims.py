"""The iLQG-LD reproduction claims R1, R3, R4 of one adaptation study.

The claims are those of the iLQG-LD papers' abstracts (Mitrovic, Klanke & Vijayakumar
2008, 2010): iLQG-LD matches iLQG's accuracy (R1), compensates a dynamic perturbation
online (R3), and removing the field leaves an aftereffect (R4). The numeric pass
criteria are project choices, not values from the papers; :data:`CLAIM_CRITERIA`
states each one.
"""
from __future__ import annotations

#: criterion name -> what must hold (the text of the docs' claims tables).
CLAIM_CRITERIA = {
    "r1_cost": "last baseline trial's executed cost / analytic-plan cost <= 1.05",
    "r1_endpoint": "last baseline trial's endpoint error <= 1 cm",
    "r3_first_trial": "first field trial's oracle gap >= 1 cm and endpoint error >= 3 x "
                      "the last baseline trial's",
    "r3_last_gap": "last field trial's oracle gap <= 0.25 x the first field trial's",
    "r3_last_endpoint": "last field trial's endpoint error <= 5 mm",
    "r3_last_cost": "last field trial's cost <= 1.1 x the oracle's",
    "r4_sign": "first washout deviation opposite to the first field trial's, |.| >= 1 cm",
    "r4_decay": "|last washout deviation| <= 0.3 x |first washout deviation|",
}


def claim_figures(result) -> dict:
    """Claim figures of one adaptation study and whether each criterion holds.

    Parameters
    ----------
    result : scenarios.StudyResult
        An adaptation study's result (phases ``baseline``, ``field``, ``washout``).

    Returns
    -------
    dict
        Figures (ratios dimensionless, lengths in metres, keys ending in ``_m``) and
        ``"holds"``: criterion name (the keys of :data:`CLAIM_CRITERIA`) -> bool.
    """
    def phase(name):
        return [r for r in result.records if r.phase == name]

    base_all, field, wash = phase("baseline"), phase("field"), phase("washout")
    if not (base_all and field and wash):
        raise ValueError("result must be an adaptation study with baseline, field and "
                         f"washout trials, got {len(base_all)}, {len(field)}, {len(wash)}")
    base = base_all[-1]
    null_cost = result.references["null"].cost
    f1, fl, w1, wl = field[0], field[-1], wash[0], wash[-1]
    fig = {
        "r1_cost_ratio": base.cost / null_cost,
        "r1_endpoint_m": base.endpoint_error_m,
        "r3_first_gap_m": f1.oracle_gap_m,
        "r3_first_endpoint_over_baseline": f1.endpoint_error_m / max(base.endpoint_error_m,
                                                                        1e-12),
        "r3_last_gap_over_first": fl.oracle_gap_m / f1.oracle_gap_m,
        "r3_last_endpoint_m": fl.endpoint_error_m,
        "r3_last_cost_over_oracle": fl.cost / fl.oracle_cost,
        "r4_first_field_deviation_m": f1.deviation_m,
        "r4_first_washout_deviation_m": w1.deviation_m,
        "r4_last_over_first_washout": abs(wl.deviation_m) / max(abs(w1.deviation_m), 1e-12),
    }
    fig["holds"] = {
        "r1_cost": fig["r1_cost_ratio"] <= 1.05,
        "r1_endpoint": fig["r1_endpoint_m"] <= 0.01,
        "r3_first_trial": fig["r3_first_gap_m"] >= 0.01 and fig["r3_first_endpoint_over_baseline"] >= 3,
        "r3_last_gap": fig["r3_last_gap_over_first"] <= 0.25,
        "r3_last_endpoint": fig["r3_last_endpoint_m"] <= 0.005,
        "r3_last_cost": fig["r3_last_cost_over_oracle"] <= 1.1,
        "r4_sign": (fig["r4_first_washout_deviation_m"] * fig["r4_first_field_deviation_m"] < 0
                    and abs(fig["r4_first_washout_deviation_m"]) >= 0.01),
        "r4_decay": fig["r4_last_over_first_washout"] <= 0.3,
    }
    return fig
