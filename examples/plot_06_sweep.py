"""
A small sweep
=============

A sweep runs one study over axes of study keys and summarises the points: a tidy table
(one row per point and trial), the claims per condition, and figures over seeds. Here
two learners (the known arm's model plus a fast LWPR, and one LWPR learning everything
from 3,000 babbling samples) times three seeds, on a scaled-down adaptation study (2/6/4
trials, no exploratory reaches). The points run one after another in this process
(``workers=0``); ``ilqg-ld sweep`` runs them on a Dask LocalCluster by default.
"""
import tempfile

import matplotlib.pyplot as plt

import scenarios
from scenarios.plotting import (plot_sweep_claims_vs_axis, plot_sweep_learning_curves,
                                plot_sweep_pass_counts)

# %%
# The sweep is data
# -----------------
# The same table as a sweep file's ``study``, ``[set]`` and ``[axes]``: every combination
# of the axes (``mode = "product"``) is one full study.
sweep = scenarios.Sweep.from_dict({
    "study": "default_adaptation",
    "set": {"n_baseline": 2, "n_field": 6, "n_washout": 4, "learner.n_babble": 3000,
            "loop.explore_trials": 0},
    "axes": {"learner.kind": ["prior-lwpr", "lwpr"], "seed": "0-2"},
})
for p in sweep.points:
    print(p.id, dict(p.axes))

# %%
# Run it and read the report
# --------------------------
out = tempfile.mkdtemp(prefix="gallery-sweep-")
report = scenarios.run_sweep(sweep, out, workers=0, progress=False, say=print)
table = scenarios.sweep_table(out)
claims = scenarios.sweep_claims(out)
print(table[["learner.kind", "seed", "trial", "phase", "oracle_gap_m"]].head(12))
for c in claims["conditions"]:
    print(c["axes"], f"every claim holds in {c['all_pass']} of {c['n_points']} points")

# %%
# Learning curves over seeds
# --------------------------
# The mean over each condition's points (here its three seeds) with the 95 % confidence
# interval of the mean. With the plant's own model as prior the seeds (which draw the
# babbling) hardly matter; 3,000 babbling samples are far too few for an LWPR that
# learns the whole arm, whose reaches miss the oracle by centimetres in every phase.
plot_sweep_learning_curves(table, claims["condition_axes"],
                           fig=plt.figure(figsize=(12, 4), layout="constrained"))

# %%
# Claim figures against an axis, and pass counts
# ----------------------------------------------
plot_sweep_claims_vs_axis(claims, "learner.kind",
                          fig=plt.figure(figsize=(13, 5.5), layout="constrained"))
plot_sweep_pass_counts(claims, fig=plt.figure(figsize=(7, 5), layout="constrained"))
plt.show()
