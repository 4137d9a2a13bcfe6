"""Study definitions (reaching, adaptation) and their runners.

Studies are data: :class:`scenarios.Study` (a frozen dataclass, loadable from
TOML) describes plant, task, cost, field schedule, learner settings and seed.
The runners return a :class:`scenarios.StudyResult` (one
:class:`scenarios.TrialRecord` per trial), which saves to and loads from an
output folder.
"""
from __future__ import annotations

from ilqg_ld.lazy import lazy_exports

_EXPORTS = {
    "Study": "._study",
    "load_study": "._study",
    "FieldSpec": "._study",
    "CostWeights": "._study",
    "LearnerSettings": "._study",
    "LwprSettings": "._study",
    "TwoRateLwprSettings": "._study",
    "PriorLwprSettings": "._study",
    "GpLwprSettings": "._study",
    "LwrSettings": "._study_tables",
    "KnnSettings": "._study_tables",
    "RbfSettings": "._study_tables",
    "RfwrSettings": "._study_tables",
    "BlwrSettings": "._study_tables",
    "CmacSettings": "._study_tables",
    "TwoRateSettings": "._study_tables",
    "BabbleSettings": "._study",
    "LoopSettings": "._study",
    "NoiseSettings": "._study",
    "PLANT_DEFAULTS": "._study",
    "study_to_toml": "._study_toml",
    "dump_study": "._study_toml",
    "StudyResult": "._results",
    "TrialRecord": "._records",
    "run_reaching": "._reaching",
    "run_adaptation": "._adaptation",
    "claim_figures": "._claims",
    "CLAIM_CRITERIA": "._claims",
    "Sweep": "._sweep",
    "SweepPoint": "._sweep",
    "load_sweep": "._sweep",
    "run_sweep": "._sweep_run",
    "sweep_table": "._sweep_report",
    "sweep_claims": "._sweep_report",
    "write_sweep_report": "._sweep_report",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
