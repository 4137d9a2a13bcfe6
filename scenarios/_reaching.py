"""Reaching study: analytic-model iLQG and iLQG-LD to one or several targets, side by side.

For every target, the analytic planner (the plant's own model) and the
learned-model planner are executed closed loop on the unperturbed plant and
measured identically. The learned model is built once by motor babbling and
then practises each target for ``study.n_baseline`` trials (plan, execute,
learn; 0 = babbling only); the record of the last practice trial is the
learned planner's result. Targets are visited in order, sharing one model.
"""
from __future__ import annotations

from typing import Callable


def run_reaching(study, *, progress: Callable | None = None):
    """Run a reaching study (analytic vs learned iLQG per target).

    Parameters
    ----------
    study : scenarios.Study
        ``targets_deg`` lists the targets; ``n_baseline`` practice trials per
        target for the learned planner; the field is not used.
    progress : callable, optional
        ``progress(done, total, record)`` after every record (``record``: TrialRecord).

    Returns
    -------
    scenarios.StudyResult
        ``kind="reaching"``: per target the analytic planner's record, then the
        learned planner's; the reference ``analytic`` (one record per target).

    Raises
    ------
    TypeError
        If ``study`` is not a Study.
    """
    from ilqg_ld import limit_threads

    with limit_threads():  # BLAS and numba on the package's budget (ILQG_LD_THREADS)
        return _run(study, progress)


def _run(study, progress):
    from ._experiment import ReachingExperiment

    exp = ReachingExperiment(study)
    total = 2 * len(exp.tasks)
    records, outcomes, hands = [], [], []
    for i, analytic in enumerate(exp.analytic):
        records.append(analytic.record)
        if progress is not None:
            progress(len(records), total, analytic.record)
        out, rec, hand = exp.practise(i)
        records.append(rec)
        outcomes.append(out)
        hands.append(hand)
        if progress is not None:
            progress(len(records), total, rec)
    return exp.result(records, outcomes, hands)
