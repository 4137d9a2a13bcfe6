"""Figures for arms and studies (matplotlib, imported lazily).

``import ilqg_ld`` never imports matplotlib; it loads on first use of a name
from this package. Functions return ``matplotlib.figure.Figure`` objects.
"""
from __future__ import annotations

from ilqg_ld.lazy import lazy_exports

# public name -> private module that defines it
_EXPORTS = {
    # arm drawing
    "draw_arm": "._arm",
    "draw_hand_path": "._arm",
    "plot_arm": "._arm",
    # studies (scenarios results)
    "plot_hand_paths": "._study",
    "plot_learning_curves": "._study",
    "plot_activations": "._study",
    "plot_receptive_fields": "._study",
    "plot_reaching": "._study",
    "save_study_figures": "._study",
    # sweeps (scenarios.sweep_table / sweep_claims)
    "plot_sweep_learning_curves": "._sweep",
    "plot_sweep_claims_vs_axis": "._sweep",
    "plot_sweep_pass_counts": "._sweep",
    "save_sweep_figures": "._sweep",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
