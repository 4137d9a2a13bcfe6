"""The iLQG-LD reproduction claims R1, R3, R4 of one adaptation study.

The claims are those of the iLQG-LD papers' abstracts (Mitrovic, Klanke & Vijayakumar
2008, 2010): iLQG-LD matches iLQG's accuracy (R1), compensates a dynamic perturbation
online (R3), and removing the field leaves an aftereffect (R4). The numeric pass
criteria are project choices, not values from the papers; :data:`CLAIM_CRITERIA`
states each one.
"""
from __future__ import annotations

import numpy as np

#: trials per block: with motor noise the claims are judged on the mean of blocks of trials
BLOCK = 5

#: criterion name -> what must hold (the text of the docs' claims tables). "Block" is
#: the last ``BLOCK`` trials of a phase; its path is the time-aligned mean of the trials'
#: executed hand paths, compared with the mean path of the reference executed with the
#: same motor-noise draws (common random numbers).
CLAIM_CRITERIA = {
    "r1_cost": "baseline block: mean executed cost <= 1.05 x the analytic plan's",
    "r1_endpoint": "baseline block: error of the mean endpoint <= 1 cm",
    "r3_first_trial": "field trial 1: oracle gap >= 1 cm (the field perturbs the reach)",
    "r3_last_gap": "last field block: gap of the mean path to the oracle's mean path <= "
                   "0.25 x field trial 1's gap",
    "r3_last_endpoint": "last field block: error of the mean endpoint <= 5 mm",
    "r3_last_cost": "last field block: mean cost <= 1.1 x the oracle's",
    "r4_sign": "washout trial 1: deviation opposite to field trial 1's, |.| >= 1 cm",
    "r4_decay": "last washout block: |deviation of the mean path from the null plan's| <= "
                "0.3 x |washout trial 1's deviation|",
}

#: default pass thresholds of the criteria (``claim_figures(..., gap_ratio=...)``)
GAP_RATIO = 0.25


def _block(result, records, reference: str):
    """(mean hand path, mean reference path) of the trials ``records``."""
    tr = result.trajectories
    if "hand" not in tr:
        raise ValueError("result has no trajectories: load it with trajectories=True")
    idx = [r.trial - 1 for r in records]
    hand = np.asarray(tr["hand"])[idx].mean(axis=0)
    key = f"trial_{reference}_hand"
    if key in tr:
        ref = np.asarray(tr[key])[idx].mean(axis=0)
    else:  # results written before per-trial references: the noiseless reference
        ref = np.asarray(tr[f"{reference}_hand"])
    return hand, ref


def claim_figures(result, *, gap_ratio: float = GAP_RATIO) -> dict:
    """Claim figures of one adaptation study and whether each criterion holds.

    Blocks are the last :data:`BLOCK` trials of a phase (all of them if the phase
    is shorter). Paths of blocks are time-aligned means of the executed hand paths;
    costs are block means of the executed costs over those of the reference
    executed with the same noise draws.

    Parameters
    ----------
    result : scenarios.StudyResult
        An adaptation study's result (phases ``baseline``, ``field``, ``washout``)
        with its trajectories.
    gap_ratio : float, default=0.25
        Pass threshold of ``r3_last_gap`` (the LWPR-only learner is judged at 0.4).

    Returns
    -------
    dict
        Figures (ratios dimensionless, lengths in metres, keys ending in ``_m``) and
        ``"holds"``: criterion name (the keys of :data:`CLAIM_CRITERIA`) -> bool.

    Raises
    ------
    ValueError
        If a phase has no trials or the trajectories are missing.
    """
    from . import _measures as M

    def phase(name):
        return [r for r in result.records if r.phase == name]

    base_all, field, wash = phase("baseline"), phase("field"), phase("washout")
    if not (base_all and field and wash):
        raise ValueError("result must be an adaptation study with baseline, field and "
                         f"washout trials, got {len(base_all)}, {len(field)}, {len(wash)}")
    tr = result.trajectories
    ps = np.asarray(tr["start_hand"]) if "start_hand" in tr else None
    pt = np.asarray(tr["target_hand"]) if "target_hand" in tr else None
    if ps is None or pt is None:
        raise ValueError("result has no trajectories: load it with trajectories=True")
    base, fblock, wblock = base_all[-BLOCK:], field[-BLOCK:], wash[-BLOCK:]
    f1, w1 = field[0], wash[0]

    def mean(records, key):
        return float(np.mean([getattr(r, key) for r in records]))

    b_hand, _ = _block(result, base, "null")
    f_hand, f_ref = _block(result, fblock, "oracle")
    w_hand, w_ref = _block(result, wblock, "null")
    e, ep = M.reach_frame(ps, pt)
    f_ends = np.asarray(tr["hand"])[[r.trial - 1 for r in fblock], -1] - pt
    b_end = M.endpoint_error(b_hand, pt)
    last_gap = M.path_gap(f_hand, f_ref)
    last_dev = M.deviation_from_path(w_hand, w_ref, ps, pt)
    fig = {
        "block_trials": BLOCK,
        "r1_cost_ratio": mean(base, "cost") / mean(base, "oracle_cost"),
        "r1_endpoint_m": b_end,
        "r3_first_gap_m": f1.oracle_gap_m,
        "r3_first_endpoint_over_baseline": f1.endpoint_error_m / max(b_end, 1e-12),
        "r3_last_gap_m": last_gap,
        "r3_last_gap_over_first": last_gap / f1.oracle_gap_m,
        "r3_last_endpoint_m": M.endpoint_error(f_hand, pt),
        "r3_last_mean_trial_endpoint_m": mean(fblock, "endpoint_error_m"),
        "r3_last_endpoint_sd_along_m": float(np.std(f_ends @ e)),
        "r3_last_endpoint_sd_across_m": float(np.std(f_ends @ ep)),
        "r3_last_cost_over_oracle": mean(fblock, "cost") / mean(fblock, "oracle_cost"),
        "r4_first_field_deviation_m": f1.deviation_m,
        "r4_first_washout_deviation_m": w1.deviation_m,
        "r4_last_washout_deviation_m": last_dev,
        "r4_last_over_first_washout": abs(last_dev) / max(abs(w1.deviation_m), 1e-12),
    }
    fig["holds"] = {
        "r1_cost": fig["r1_cost_ratio"] <= 1.05,
        "r1_endpoint": fig["r1_endpoint_m"] <= 0.01,
        "r3_first_trial": fig["r3_first_gap_m"] >= 0.01,
        "r3_last_gap": fig["r3_last_gap_over_first"] <= gap_ratio,
        "r3_last_endpoint": fig["r3_last_endpoint_m"] <= 0.005,
        "r3_last_cost": fig["r3_last_cost_over_oracle"] <= 1.1,
        "r4_sign": (fig["r4_first_washout_deviation_m"] * fig["r4_first_field_deviation_m"] < 0
                    and abs(fig["r4_first_washout_deviation_m"]) >= 0.01),
        "r4_decay": fig["r4_last_over_first_washout"] <= 0.3,
    }
    return fig
