"""The iLQG-LD adaptation study: baseline -> force field -> washout
(Mitrovic, Klanke & Vijayakumar 2008, 2010; the phase lengths are project choices).

Per trial the learned-model planner (warm-started from the previous trial's
controls) is executed closed loop on the true plant with the trial's field,
every executed sample is learned, and the trial is measured against two
analytic-model references that are planned once and executed on the same plant:

- the **null-field plan** (analytic model, no field): the reference path of
  ``deviation_m`` and, in the null-field phases, the oracle;
- the **oracle** (analytic model including the field, via
  ``plant.casadi_dynamics(dt, field=...)``): the best a planner can do in the
  field, the reference of ``oracle_gap_m`` in the field phase;
- the **field-ignoring planner**: the null-field plan executed in the field
  (it cannot adapt); its record shows what no adaptation gives.

Learning passes, warm starts, trust region and replan limits come from
``study.loop`` (:class:`scenarios.LoopSettings`), babbling from
``study.learner`` (:class:`scenarios.BabbleSettings` in ``learner.babble``).
"""
from __future__ import annotations

import logging
from typing import Callable

import numpy as np

log = logging.getLogger("scenarios")


def run_adaptation(study, *, progress: Callable | None = None):
    """Run an iLQG-LD adaptation study.

    Parameters
    ----------
    study : scenarios.Study
        Any ``kind``; the first target is used.
    progress : callable, optional
        ``progress(done, total, record)`` after every trial (``record``: TrialRecord).

    Returns
    -------
    scenarios.StudyResult
        ``kind="adaptation"``: one record per trial; the references ``null``,
        ``oracle`` and ``field_ignoring``.

    Raises
    ------
    TypeError
        If ``study`` is not a Study.
    """
    from ilqg_ld import limit_threads

    with limit_threads():  # BLAS and numba on the package's budget (ILQG_LD_THREADS)
        return _run(study, progress)


def _run(study, progress):
    from ._experiment import AdaptationExperiment

    exp = AdaptationExperiment(study)
    n = len(exp.trial_fields)
    records, outcomes, hands = [], [], []
    U_warm = exp.U_start
    for j in range(n):
        out, rec, hand = exp.trial(j, U_warm)
        records.append(rec)
        outcomes.append(out)
        hands.append(hand)
        U_warm = np.asarray(out.result.U)
        log.info("trial %d (%s): gap %.1f mm, dev %+.1f mm, end %.1f mm", j + 1, rec.phase,
                 1e3 * rec.oracle_gap_m, 1e3 * rec.deviation_m, 1e3 * rec.endpoint_error_m)
        if progress is not None:
            progress(j + 1, n, rec)
    return exp.result(records, outcomes, hands)
