"""
A short adaptation study
========================

Run a small iLQG-LD adaptation study in Python: babble to learn a model of the arm,
reach a few times without a field, then in a constant 2 N field, then again without
it. The study is scaled down (5,000 babbling samples, 3/8/5 trials) so that the example
runs in well under a minute once numba's kernels are compiled; the shipped default
study (``ilqg-ld adapt``) uses 20,000 babbling samples and 5/20/10 trials.
"""
import matplotlib.pyplot as plt
import numpy as np

import scenarios
from scenarios.plotting import plot_learning_curves

# %%
# A study is data
# ---------------
# :meth:`scenarios.Study.default` gives the default adaptation study;
# :meth:`scenarios.Study.replace` derives a validated variant. Nested settings take a
# mapping merged into the current value.
study = scenarios.Study.default("adaptation", "kawato").replace(
    name="gallery-adaptation",
    n_baseline=3, n_field=8, n_washout=5,
    learner={"n_babble": 5000},
)
print(scenarios.study_to_toml(study)[:400], "...")

# %%
# Run it
# ------
result = scenarios.run_adaptation(study)

# %%
# The result is a :class:`scenarios.StudyResult`; its records are
# :class:`scenarios.TrialRecord` objects (SI units: metres, seconds).
for r in result.records:
    print(f"trial {r.trial:2d} {r.phase:8s} oracle gap {1e3 * r.oracle_gap_m:6.1f} mm  "
          f"endpoint {1e3 * r.endpoint_error_m:5.2f} mm  deviation {1e3 * r.deviation_m:+6.1f} mm")

# %%
# In the field the gap to the oracle (the planner that knows the field) shrinks as
# the fast model learns the field; in the washout the path first deviates to the side
# opposite to the field (the aftereffect) and then returns.
table = result.records_table()
gaps = table["oracle_gap_m"][table["phase"] == "field"]
print(f"field gap: first {1e3 * gaps[0]:.1f} mm, last {1e3 * gaps[-1]:.1f} mm")

fig = plot_learning_curves(result, fig=plt.figure(figsize=(8, 9)))
