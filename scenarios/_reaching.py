"""Reaching study: analytic-model iLQG and iLQG-LD to one or several targets, side by side.

For every target, the analytic planner (the plant's own model) and the
learned-model planner are executed closed loop on the unperturbed plant and
measured identically. The learned model is built once by motor babbling and
then practises each target for ``study.n_baseline`` trials (plan, execute,
learn; 0 = babbling only); the record of the last practice trial is the
learned planner's result. Targets are visited in order, sharing one model.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field as dc_field
from typing import Callable

import numpy as np

from . import _setup as S


@dataclass(frozen=True)
class ReachingResult:
    """Outcome of :func:`run_reaching`.

    Attributes
    ----------
    config : dict
        ``study.to_dict()`` plus package version, plant, model and babbling report.
    records : list of dict
        Two per target, in target order: ``planner`` ("analytic" then
        "learned"), ``target_index``, and the measures of the adaptation
        records (``mpd_m``, ``endpoint_error_m``, ``cost``, ``iterations``,
        ``solve_time_s``, ``coactivation``, ...); ``deviation_m`` and
        ``oracle_gap_m`` are relative to the analytic plan's path;
        ``cost_ratio`` = cost / analytic cost; learned records also carry
        ``num_rfs``, ``model_error`` and ``practice_trials``.
    reference : dict
        ``{"analytic": [record per target]}``.
    trajectories : dict of ndarray
        ``analytic_hand``, ``learned_hand`` (n_targets, T+1, 2),
        ``analytic_X``, ``learned_X`` (n_targets, T+1, n_x), ``analytic_U``,
        ``learned_U`` (n_targets, T, n_u), ``start_hand`` (2,),
        ``target_hand`` (n_targets, 2), ``t`` (T+1,) [s], ``rf_centers_<k>``
        (and ``fast_rf_centers_<k>`` for a two-rate learner).
    """

    config: dict
    records: list
    reference: dict
    trajectories: dict = dc_field(repr=False)

    def summary(self) -> str:
        """One line per target: endpoint errors and cost ratio."""
        lines = [f"{self.config.get('name', 'study')}: reaching on {self.config.get('plant')}"]
        by = {}
        for r in self.records:
            by.setdefault(r["target_index"], {})[r["planner"]] = r
        for i, d in sorted(by.items()):
            a, l = d["analytic"], d["learned"]
            lines.append(f"  target {i + 1}: analytic end {1e3 * a['endpoint_error_m']:.1f} mm, "
                         f"learned end {1e3 * l['endpoint_error_m']:.1f} mm, "
                         f"cost ratio {l['cost_ratio']:.3f}")
        return "\n".join(lines)


def run_reaching(study, *, progress: Callable | None = None) -> ReachingResult:
    """Run a reaching study (analytic vs learned iLQG per target).

    Parameters
    ----------
    study : scenarios.Study
        ``targets_deg`` lists the targets; ``n_baseline`` practice trials per
        target for the learned planner; the field is not used.
    progress : callable, optional
        ``progress(done, total, record)`` after every record.

    Returns
    -------
    ReachingResult

    Raises
    ------
    TypeError
        If ``study`` is not a Study.
    """
    from ilqg_ld import __version__
    from ._trial import execute, plan, run_trial

    from ._study import Study

    if not isinstance(study, Study):
        raise TypeError(f"study must be a scenarios.Study, got {type(study).__name__}")
    t_start = time.perf_counter()
    plant = S.make_plant(study)
    options = S.solver_options(study)
    model, babble_info = S.build_model(study, plant)
    n_t = len(study.targets_deg)
    total = 2 * n_t
    records, analytic_refs, explore_infos = [], [], []
    tr = {k: [] for k in ("analytic_hand", "learned_hand", "analytic_X", "learned_X",
                          "analytic_U", "learned_U", "target_hand")}
    for i in range(n_t):
        task = S.make_task(study, plant, i)
        T, dt, x0 = task.n_steps, task.dt, task.x0
        U_init = np.full((T, plant.n_u), float(study.u_init))
        res, secs = plan(S.analytic_problem(task, None), x0, U_init, options)
        Xa, Ua = execute(plant, res, x0, dt, None)
        hand_a = np.asarray(plant.hand_position(Xa[:, :2]))
        cost_a = task.cost.total(Xa, Ua)
        rec_a = {"planner": "analytic", "target_index": i,
                 **S.measure(task, Xa, Ua, null_hand=hand_a, oracle_hand=hand_a,
                             oracle_cost=cost_a)[0], **S.plan_record(res, secs), "cost_ratio": 1.0}
        records.append(rec_a)
        analytic_refs.append(rec_a)
        if progress is not None:
            progress(len(records), total, rec_a)
        loop = study.loop
        cold = loop.first_warm_start == "u_init"
        U_warm, out = (U_init if cold else np.asarray(res.U)), None
        lin = S.planning_linearizer(task, loop, None)  # None unless the derivative ablation
        explore_infos.append(S.explore(model, plant, task, study, U_warm, options,
                                       target_index=i, linearize=lin))
        warm_options = S.warm_solver_options(options, loop)
        for j in range(max(1, study.n_baseline)):
            problem = S.replan_problem(model, task, loop, U_warm, cold=j == 0 and cold,
                                       linearize=lin)
            out = run_trial(model, plant, problem, x0, U_warm,
                            options=options if (j == 0 and cold) else warm_options,
                            update_mode=study.learner.update_mode,
                            learn=study.n_baseline > 0, passes=study.loop.passes)
            U_warm = np.asarray(out.result.U)
        meas, hand_l = S.measure(task, out.X, out.U, null_hand=hand_a, oracle_hand=hand_a,
                                 oracle_cost=cost_a)
        rec_l = {"planner": "learned", "target_index": i, **meas,
                 **S.plan_record(out.result, out.solve_time_s),
                 "cost_ratio": meas["cost"] / cost_a if cost_a > 0 else float("inf"),
                 "num_rfs": model.num_rfs, "model_error": out.model_error,
                 "practice_trials": int(study.n_baseline), "n_updates": model.n_updates,
                 "coverage": model.coverage(out.X[:-1], out.U)}
        records.append(rec_l)
        if progress is not None:
            progress(len(records), total, rec_l)
        tr["analytic_hand"].append(hand_a)
        tr["learned_hand"].append(hand_l)
        tr["analytic_X"].append(Xa)
        tr["learned_X"].append(out.X)
        tr["analytic_U"].append(Ua)
        tr["learned_U"].append(out.U)
        tr["target_hand"].append(task.p_target)
    trajectories = {k: np.asarray(v) for k, v in tr.items()}
    trajectories["start_hand"] = np.asarray(plant.hand_position(np.radians(study.start_deg)))
    trajectories["t"] = np.arange(study.n_steps + 1) * study.dt
    trajectories.update(S.rf_centre_trajectories(model.learner, model.n_in))
    config = {**study.to_dict(), "package_version": __version__,
              "plant_config": S.plant_config(plant), "model": model.config(),
              "update_mode": study.learner.update_mode, "training_target": model.target,
              "integrator": "euler", "babble": babble_info, "explore": explore_infos,
              "loop": study.loop.to_dict(),
              "rf_input_names": list(model.input_names), "rf_output_names": ["qddot1", "qddot2"],
              "wall_time_s": time.perf_counter() - t_start}
    return ReachingResult(config=config, records=records, reference={"analytic": analytic_refs},
                          trajectories=trajectories)
