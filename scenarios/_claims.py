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
    "r1_cost": "baseline block: median of the paired ratios of executed cost to the analytic "
               "plan's with the same draws (over the block's probe executions if any) <= 1.05",
    "r1_endpoint": "baseline block: error of the mean endpoint <= 1 cm",
    "r3_first_trial": "field trial 1: gap of its (probe-mean if any) path to the oracle's "
                      ">= 1 cm (the field perturbs the reach)",
    "r3_last_gap": "last field block: gap of the mean path to the oracle's mean path (over "
                   "the probe executions if any) <= 0.25 x field trial 1's gap (0.4 x for "
                   "the LWPR-only learners)",
    "r3_last_endpoint": "last field block: error of the mean endpoint (of the block's probe "
                        "executions if any) <= 5 mm",
    "r3_last_cost": "last field block: median of the paired ratios of executed cost to the "
                    "oracle's with the same draws (over the probe executions if any) <= 1.1",
    "r4_sign": "washout trial 1: its prediction error (executed minus planned path, less "
               "what its noise draws did to the null plan) opposite to field trial 1's, "
               "|.| >= 1 cm",
    "r4_decay": "last washout block: |deviation of the mean path from the null plan's| <= "
                "0.3 x |washout trial 1's deviation| (both over the probe executions if any)",
}

#: default pass threshold of ``r3_last_gap`` (``claim_figures(..., gap_ratio=...)``)
GAP_RATIO = 0.25
#: ``r3_last_gap`` threshold of the papers' LWPR-only internal models
GAP_RATIO_LWPR = 0.4
#: the learner kinds whose models are LWPR only (one model, or a slow and a fast one)
LWPR_ONLY_KINDS = ("lwpr", "two-rate-lwpr")


def default_gap_ratio(result) -> float:
    """The ``r3_last_gap`` threshold of a study: :data:`GAP_RATIO_LWPR` for the
    LWPR-only learners (``learner.kind`` in :data:`LWPR_ONLY_KINDS`, as in
    ``studies/lwpr_adaptation.toml``), :data:`GAP_RATIO` otherwise."""
    study = getattr(result, "study", None)
    kind = getattr(getattr(study, "learner", None), "kind", None)
    return GAP_RATIO_LWPR if kind in LWPR_ONLY_KINDS else GAP_RATIO


def _probe_rows(tr, records):
    """Rows of the probe arrays of ``records``' trials, or None if any is not probed."""
    if "probe_trials" not in tr:
        return None
    rows = {int(t): i for i, t in enumerate(np.asarray(tr["probe_trials"]))}
    if not all(r.trial in rows for r in records):
        return None
    return [rows[r.trial] for r in records]


def _probe_paths(tr, rows):
    """(mean plan path, mean reference path) over the probe executions of ``rows``
    (rows of the probe arrays), or None without probe paths."""
    if rows is None or "probe_hand" not in tr:
        return None
    return (np.asarray(tr["probe_hand"])[rows].mean(axis=0),
            np.asarray(tr["probe_reference_hand"])[rows].mean(axis=0))


def _median_ratio(records) -> float:
    """Median over ``records`` of cost / oracle_cost (pairs of executions with the same
    noise draws). Executed costs under signal-dependent noise are heavy-tailed (a rare
    draw leaves the arm moving at the final time), so the mean of a block's costs
    is dominated by single trials; the median of the paired ratios is not."""
    return float(np.median([r.cost / r.oracle_cost for r in records]))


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


def claim_figures(result, *, gap_ratio: float | None = None) -> dict:
    """Claim figures of one adaptation study and whether each criterion holds.

    Blocks are the last :data:`BLOCK` trials of a phase (all of them if the phase
    is shorter). Paths of blocks are time-aligned means of the executed hand paths;
    cost claims are medians of paired ratios: an executed cost over that of the
    reference executed with the same noise draws.

    With probe executions (``noise.probe_draws`` > 0: the result's ``probe_*``
    arrays), the cost claims and the last field block's endpoint are judged on them:
    each plan of the block executed again with M further draws beside its reference,
    so the median ratio is taken over 5 M pairs and the endpoint is the mean over
    5 M executions (the mean endpoint of the block's plans, not of five draws). With
    probe paths (``probe_hand``, ``probe_reference_hand``) the path claims are judged
    on them too: the gaps of field trial 1 and of the last field block, and the
    washout deviations of trial 1 and of the last block, compare mean paths over the
    probe executions, so the ratios compare plans rather than draws. The same figures
    from the trials' own executions are reported as ``*_block`` and ``*_trial`` (and
    the ratios of the block means of costs as ``*_ratio_of_means``).

    The aftereffect sign (``r4_sign``) compares prediction errors: the signed largest
    perpendicular deviation of a trial's executed hand path from the path its plan
    predicted (``plan_hand``), less the displacement the trial's noise draws gave the
    null plan (``trial_null_hand - null_hand``, common random numbers; zero without
    noise), for washout trial 1 and field trial 1 (Shadmehr &
    Mussa-Ivaldi 1994 measured aftereffects against the straight baseline path, which
    is what their subjects' adapted reaches returned to; an optimal plan in a field
    need not be straight, so its aftereffect is judged against the path it expected).
    The deviations from the null plan's path are reported as well
    (``r4_first_field_deviation_m``, ``r4_first_washout_deviation_m``).

    Parameters
    ----------
    result : scenarios.StudyResult
        An adaptation study's result (phases ``baseline``, ``field``, ``washout``)
        with its trajectories.
    gap_ratio : float, optional
        Pass threshold of ``r3_last_gap``, > 0; default :func:`default_gap_ratio`
        (0.4 for the LWPR-only learners, 0.25 otherwise).

    Returns
    -------
    dict
        Figures (ratios dimensionless, lengths in metres, keys ending in ``_m``) and
        ``"holds"``: criterion name (the keys of :data:`CLAIM_CRITERIA`) -> bool.

    Raises
    ------
    ValueError
        If a phase has no trials, the trajectories are missing or ``gap_ratio`` is
        not a number > 0.
    """
    from . import _measures as M

    def phase(name):
        return [r for r in result.records if r.phase == name]

    if gap_ratio is None:
        gap_ratio = default_gap_ratio(result)
    if isinstance(gap_ratio, bool) or not isinstance(gap_ratio, (int, float)) \
            or not np.isfinite(gap_ratio) or gap_ratio <= 0:
        raise ValueError(f"gap_ratio must be a finite number > 0, got {gap_ratio!r}")
    base_all, field, wash = phase("baseline"), phase("field"), phase("washout")
    if not (base_all and field and wash):
        raise ValueError("result must be an adaptation study with baseline, field and "
                         f"washout trials, got {len(base_all)}, {len(field)}, {len(wash)}")
    tr = result.trajectories
    ps = np.asarray(tr["start_hand"]) if "start_hand" in tr else None
    pt = np.asarray(tr["target_hand"]) if "target_hand" in tr else None
    if ps is None or pt is None or "plan_hand" not in tr:
        raise ValueError("result has no trajectories (hand, plan_hand, start_hand, "
                         "target_hand): load it with trajectories=True")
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

    def prediction_error(record):
        j = record.trial - 1
        hand = np.asarray(tr["hand"])[j]
        if "trial_null_hand" in tr:  # remove what the trial's draws did to the null plan
            hand = hand - (np.asarray(tr["trial_null_hand"])[j] - np.asarray(tr["null_hand"]))
        return M.deviation_from_path(hand, np.asarray(tr["plan_hand"])[j], ps, pt)

    f1_pe, w1_pe = prediction_error(f1), prediction_error(w1)
    b_rows, f_rows = _probe_rows(tr, base), _probe_rows(tr, fblock)
    # paths of single trials and of blocks of five carry their draws' scatter; the
    # probe executions' mean paths are those of the plans
    first_gap, w1_dev = f1.oracle_gap_m, w1.deviation_m
    block_gap, block_dev = last_gap, last_dev
    probe = {key: _probe_paths(tr, _probe_rows(tr, recs))
             for key, recs in (("f1", [f1]), ("f", fblock), ("w1", [w1]), ("w", wblock))}
    if all(v is not None for v in probe.values()):
        first_gap = M.path_gap(*probe["f1"])
        last_gap = M.path_gap(*probe["f"])
        w1_dev = M.deviation_from_path(*probe["w1"], ps, pt)
        last_dev = M.deviation_from_path(*probe["w"], ps, pt)

    def probe_ratio(rows, fallback):
        if rows is None:
            return fallback
        pc, rc = np.asarray(tr["probe_cost"])[rows], np.asarray(tr["probe_reference_cost"])[rows]
        return float(np.median(pc / rc))

    def probe_end(rows, key, fallback):
        if rows is None:
            return fallback
        return float(np.linalg.norm(np.asarray(tr[key])[rows].reshape(-1, 2).mean(axis=0)))

    r1_block, r3_block = _median_ratio(base), _median_ratio(fblock)
    f_end_block = M.endpoint_error(f_hand, pt)
    fig = {
        "block_trials": BLOCK,
        "claims_probe_draws": (0 if b_rows is None or f_rows is None
                               else int(np.asarray(tr["probe_cost"]).shape[1])),
        "r1_cost_ratio": probe_ratio(b_rows, r1_block),
        "r1_cost_ratio_block": r1_block,
        "r1_cost_ratio_of_means": mean(base, "cost") / mean(base, "oracle_cost"),
        "r1_endpoint_m": b_end,
        "r3_first_gap_m": first_gap,
        "r3_first_gap_trial_m": f1.oracle_gap_m,
        "r3_first_endpoint_over_baseline": f1.endpoint_error_m / max(b_end, 1e-12),
        "r3_last_gap_m": last_gap,
        "r3_last_gap_block_m": block_gap,
        "r3_last_gap_over_first": last_gap / first_gap,
        "r3_last_gap_over_first_block": block_gap / f1.oracle_gap_m,
        "r3_last_endpoint_m": probe_end(f_rows, "probe_end", f_end_block),
        "r3_last_endpoint_block_m": f_end_block,
        "r3_last_oracle_endpoint_m": probe_end(f_rows, "probe_reference_end",
                                               M.endpoint_error(f_ref, pt)),
        "r3_last_mean_trial_endpoint_m": mean(fblock, "endpoint_error_m"),
        "r3_last_endpoint_sd_along_m": float(np.std(f_ends @ e)),
        "r3_last_endpoint_sd_across_m": float(np.std(f_ends @ ep)),
        "r3_last_cost_over_oracle": probe_ratio(f_rows, r3_block),
        "r3_last_cost_block": r3_block,
        "r3_last_cost_ratio_of_means": mean(fblock, "cost") / mean(fblock, "oracle_cost"),
        "r4_first_field_deviation_m": f1.deviation_m,
        "r4_first_washout_deviation_m": w1_dev,
        "r4_first_washout_deviation_trial_m": w1.deviation_m,
        "r4_first_field_prediction_error_m": f1_pe,
        "r4_first_washout_prediction_error_m": w1_pe,
        "r4_last_washout_deviation_m": last_dev,
        "r4_last_washout_deviation_block_m": block_dev,
        "r4_last_over_first_washout": abs(last_dev) / max(abs(w1_dev), 1e-12),
        "r4_last_over_first_washout_block": abs(block_dev) / max(abs(w1.deviation_m), 1e-12),
    }
    fig["holds"] = {
        "r1_cost": fig["r1_cost_ratio"] <= 1.05,
        "r1_endpoint": fig["r1_endpoint_m"] <= 0.01,
        "r3_first_trial": fig["r3_first_gap_m"] >= 0.01,
        "r3_last_gap": fig["r3_last_gap_over_first"] <= gap_ratio,
        "r3_last_endpoint": fig["r3_last_endpoint_m"] <= 0.005,
        "r3_last_cost": fig["r3_last_cost_over_oracle"] <= 1.1,
        "r4_sign": (w1_pe * f1_pe < 0 and abs(w1_pe) >= 0.01),
        "r4_decay": fig["r4_last_over_first_washout"] <= 0.3,
    }
    return fig
