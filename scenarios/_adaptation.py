"""The iLQG-LD adaptation study: baseline -> force field -> washout (``experiments.md`` §5).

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
import time
from dataclasses import dataclass, field as dc_field
from typing import Any, Callable

import numpy as np

from . import _measures as M
from . import _setup as S

log = logging.getLogger("scenarios")

@dataclass(frozen=True)
class AdaptationResult:
    """Outcome of :func:`run_adaptation`.

    Attributes
    ----------
    config : dict
        ``study.to_dict()`` plus package version, plant parameters, LWPR
        settings, integrator, training target, update mode, babbling report
        (``config["babble"]``, including the ``learner.babble`` settings), the
        exploratory reaches' report (``config["explore"]``: settings, updates,
        #RFs, time, model quality along the null-field plan afterwards), the
        loop settings (``config["loop"]``) and the field actually applied.
    records : list of dict
        One per trial (1-based ``trial``), keys: ``trial``, ``phase``,
        ``mpd_m``, ``deviation_m``, ``oracle_gap_m``, ``endpoint_error_m``,
        ``cost``, ``oracle_cost``, ``iterations``, ``solve_time_s``,
        ``num_rfs`` (list, one count per output q1dd, q2dd), ``model_error``
        (RMS qddot error [rad/s^2] on the trial's executed samples before
        learning them), ``coactivation`` [s]; extras ``status``,
        ``planned_cost``, ``stationarity``, ``joint_error_rad``,
        ``final_speed``, ``perp_error_at_peak_speed_m``, ``bound_share``,
        ``u_range``, ``n_updates``, ``coverage``, ``target_index``,
        ``model_oracle_cost`` (the cost the trial's planning model predicts for
        the oracle's controls, rolled out open loop from x0; compare
        ``planned_cost``).
    reference : dict
        ``{"oracle": {phase: record}, "field_ignoring": {phase: record},
        "null": record}`` for the analytic planners executed on the plant.
    trajectories : dict of ndarray
        ``X`` (n_trials, T+1, n_x), ``U`` (n_trials, T, n_u), ``hand``
        (n_trials, T+1, 2), ``plan_hand`` (n_trials, T+1, 2), ``null_hand``,
        ``oracle_hand``, ``field_ignoring_hand`` (T+1, 2), ``start_hand``,
        ``target_hand`` (2,), ``t`` (T+1,) [s], ``rf_centers_<k>``
        (n_rf_k, n_in) in raw input units (the slow model's for a two-rate
        learner, whose fast model's are ``fast_rf_centers_<k>``).
    """

    config: dict
    records: list
    reference: dict
    trajectories: dict = dc_field(repr=False)

    def summary(self) -> str:
        """A few lines: first/last field trial and first/last washout trial."""
        recs = self.records
        lines = [f"{self.config.get('name', 'study')}: {len(recs)} trials on "
                 f"{self.config.get('plant')} ({self.config['field_applied']})"]
        for phase in ("baseline", "field", "washout"):
            rs = [r for r in recs if r["phase"] == phase]
            if not rs:
                continue
            a, b = rs[0], rs[-1]
            lines.append(
                f"  {phase:8s} trial {a['trial']:>2}: gap {1e3 * a['oracle_gap_m']:6.1f} mm, "
                f"dev {1e3 * a['deviation_m']:+6.1f} mm, end {1e3 * a['endpoint_error_m']:5.1f} mm"
                f" | trial {b['trial']:>2}: gap {1e3 * b['oracle_gap_m']:6.1f} mm, "
                f"dev {1e3 * b['deviation_m']:+6.1f} mm, end {1e3 * b['endpoint_error_m']:5.1f} mm,"
                f" cost/oracle {b['cost'] / b['oracle_cost']:.3f}")
        return "\n".join(lines)


def _model_cost(model, cost, x0, U) -> float:
    """Cost J of the controls U (T, n_u), rolled out open loop on the learned model from x0."""
    T, nu = U.shape
    X, Uc = model.rollout_closed_loop(x0, np.zeros((T + 1, model.n_x)), U, np.zeros((T, nu)),
                                      np.zeros((T, nu, model.n_x)), np.ones(1))
    return float(cost.total(X[0], Uc[0]))


def _phases(study) -> list[str]:
    return (["baseline"] * study.n_baseline + ["field"] * study.n_field
            + ["washout"] * study.n_washout)


def run_adaptation(study, *, progress: Callable | None = None) -> AdaptationResult:
    """Run an iLQG-LD adaptation study.

    Parameters
    ----------
    study : scenarios.Study
        Any ``kind``; the first target is used.
    progress : callable, optional
        ``progress(done, total, record)`` after every trial.

    Returns
    -------
    AdaptationResult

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
    task = S.make_task(study, plant, 0)
    field = S.make_field(study.field, task)
    options = S.solver_options(study)
    T, dt, x0 = task.n_steps, task.dt, task.x0
    U_init = np.full((T, plant.n_u), float(study.u_init))

    # analytic references, planned once, executed on the plant
    null_res, null_t = plan(S.analytic_problem(task, None), x0, U_init, options)
    X_null, U_null = execute(plant, null_res, x0, dt, None)
    null_hand = np.asarray(plant.hand_position(X_null[:, :2]))
    null_cost = task.cost.total(X_null, U_null)
    ref_null = {**S.measure(task, X_null, U_null, null_hand=null_hand, oracle_hand=null_hand,
                            oracle_cost=null_cost)[0], **S.plan_record(null_res, null_t)}
    if field is not None:
        orc_res, orc_t = plan(S.analytic_problem(task, field), x0, null_res.U, options)
        X_orc, U_orc = execute(plant, orc_res, x0, dt, field)
        oracle_hand = np.asarray(plant.hand_position(X_orc[:, :2]))
        oracle_cost = task.cost.total(X_orc, U_orc)
        ref_orc = {**S.measure(task, X_orc, U_orc, null_hand=null_hand, oracle_hand=oracle_hand,
                               oracle_cost=oracle_cost)[0], **S.plan_record(orc_res, orc_t)}
        X_fi, U_fi = execute(plant, null_res, x0, dt, field)
        fi_meas, fi_hand = S.measure(task, X_fi, U_fi, null_hand=null_hand,
                                     oracle_hand=oracle_hand, oracle_cost=oracle_cost)
        ref_fi = {**fi_meas, **S.plan_record(null_res, null_t)}
    else:
        oracle_hand, oracle_cost, ref_orc = null_hand, null_cost, ref_null
        fi_hand, ref_fi = null_hand, ref_null

    model, babble_info = S.build_model(study, plant)
    # value and Jacobian accuracy of the babbled model along the optimal reach: the
    # planner's fixed point depends on the Jacobian, which LWPR learns far less well
    babble_info["model_quality_null_plan"] = M.model_quality(model, plant, X_null, U_null)
    cold = study.loop.first_warm_start == "u_init"
    # None unless the derivative ablation (loop.derivatives = "plant") is on
    lin_null = S.planning_linearizer(task, study.loop, None)
    lin_field = S.planning_linearizer(task, study.loop, field) if field is not None else lin_null
    explore_info = S.explore(model, plant, task, study, U_init if cold else null_res.U, options,
                             linearize=lin_null)
    explore_info["model_quality_null_plan"] = M.model_quality(model, plant, X_null, U_null)

    phases = _phases(study)
    n = len(phases)
    Xs = np.empty((n, T + 1, plant.n_x))
    Us = np.empty((n, T, plant.n_u))
    hands = np.empty((n, T + 1, 2))
    plan_hands = np.empty((n, T + 1, 2))
    records = []
    loop = study.loop
    U_warm = U_init if cold else np.asarray(null_res.U)
    warm_options = S.warm_solver_options(options, loop)
    for j, phase in enumerate(phases):
        f = field if phase == "field" else None
        # every warm-started replan (trial 1 too, unless cold) is held near its warm start
        in_field = phase == "field" and field is not None
        # the ablation's derivatives are those of the plant the model was last trained on
        # (the previous trial's), so a field's derivative arrives with its data
        seen_field = j > 0 and phases[j - 1] == "field" and field is not None
        problem = S.replan_problem(model, task, loop, U_warm, cold=j == 0 and cold,
                                   linearize=lin_field if seen_field else lin_null)
        # the planning model's view of the best plan: does it rate it above its own?
        model_oracle_cost = _model_cost(model, task.cost, x0, U_orc if in_field else U_null)
        out = run_trial(model, plant, problem, x0, U_warm, field=f,
                        options=options if (j == 0 and cold) else warm_options,
                        update_mode=study.learner.update_mode, passes=loop.passes)
        meas, hand = S.measure(task, out.X, out.U, null_hand=null_hand,
                               oracle_hand=oracle_hand if in_field else null_hand,
                               oracle_cost=oracle_cost if in_field else null_cost)
        rec = {"trial": j + 1, "phase": phase, **meas,
               **S.plan_record(out.result, out.solve_time_s),
               "num_rfs": model.num_rfs, "model_error": out.model_error,
               "n_updates": model.n_updates, "coverage": model.coverage(out.X[:-1], out.U),
               "model_oracle_cost": model_oracle_cost, "target_index": 0}
        records.append(rec)
        Xs[j], Us[j], hands[j] = out.X, out.U, hand
        plan_hands[j] = np.asarray(plant.hand_position(np.asarray(out.result.X)[:, :2]))
        U_warm = np.asarray(out.result.U)
        log.info("trial %d (%s): gap %.1f mm, dev %+.1f mm, end %.1f mm", j + 1, phase,
                 1e3 * rec["oracle_gap_m"], 1e3 * rec["deviation_m"], 1e3 * rec["endpoint_error_m"])
        if progress is not None:
            progress(j + 1, n, rec)

    trajectories = {
        "X": Xs, "U": Us, "hand": hands, "plan_hand": plan_hands, "null_hand": null_hand,
        "oracle_hand": oracle_hand, "field_ignoring_hand": fi_hand, "start_hand": task.p_start,
        "target_hand": task.p_target, "t": np.arange(T + 1) * dt,
        "null_X": X_null, "null_U": U_null,
    }
    trajectories.update(S.rf_centre_trajectories(model.learner, model.n_in))
    config = {
        **study.to_dict(), "package_version": __version__, "plant_config": S.plant_config(plant),
        "model": model.config(), "update_mode": study.learner.update_mode,
        "training_target": model.target, "integrator": "euler", "babble": babble_info,
        "explore": explore_info, "loop": loop.to_dict(),
        "field_applied": repr(field) if field is not None else "none",
        "rf_input_names": list(model.input_names), "rf_output_names": ["qddot1", "qddot2"],
        "q_target_rad": task.q_target.tolist(), "n_trials": n,
        "wall_time_s": time.perf_counter() - t_start,
    }
    reference = {
        "null": ref_null,
        "oracle": {"baseline": ref_null, "field": ref_orc, "washout": ref_null},
        "field_ignoring": {"baseline": ref_null, "field": ref_fi, "washout": ref_null},
    }
    return AdaptationResult(config=config, records=records, reference=reference,
                            trajectories=trajectories)
