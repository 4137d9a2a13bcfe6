"""A study made concrete once: plant, tasks, field schedule, analytic references, model.

:class:`AdaptationExperiment` and :class:`ReachingExperiment` hold everything
a runner needs, built from a :class:`scenarios.Study` by the pieces of
``_setup.py``; ``run_adaptation`` and ``run_reaching`` are loops over their
``trial`` methods, and ``result`` assembles the :class:`scenarios.StudyResult`.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _measures as M
from . import _setup as S
from ._limits import check_study_limits
from ._phases import announce_compilation, say
from ._records import TrialRecord

RF_OUTPUT_NAMES = ["qddot1", "qddot2"]


@dataclass(frozen=True)
class Execution:
    """A plan executed closed loop on the plant, and its measures.

    Attributes
    ----------
    result : ilqg_ld result
        The plan (its ``U`` warm-starts the next plan).
    X : ndarray, shape (T+1, n_x)
    U : ndarray, shape (T, n_u)
        Executed states and commands.
    hand : ndarray, shape (T+1, 2)
        Executed hand path [m].
    record : TrialRecord
    """

    result: Any
    X: np.ndarray
    U: np.ndarray
    hand: np.ndarray
    record: TrialRecord

    @property
    def cost(self) -> float:
        """Cost J of the executed trajectory."""
        return self.record.cost


def _model_cost(model, cost, x0, U) -> float:
    """Cost J of the controls U (T, n_u), rolled out open loop on the learned model from x0."""
    T, nu = U.shape
    X, Uc = model.rollout_closed_loop(x0, np.zeros((T + 1, model.n_x)), U, np.zeros((T, nu)),
                                      np.zeros((T, nu, model.n_x)), np.ones(1))
    return float(cost.total(X[0], Uc[0]))


def _probe_trials(study) -> frozenset[int]:
    """0-based trials whose plans are probed, when the study has motor noise and
    ``noise.probe_draws`` > 0: those the claims judge, i.e. the last claim block of
    the baseline, the field and the washout phase, and the first trial of the field
    and of the washout phase."""
    from ._claims import BLOCK

    if study.noise.motor_noise() is None or study.noise.probe_draws == 0:
        return frozenset()
    out = []
    for name in ("baseline", "field", "washout"):
        idx = [j for j, p in enumerate(study.phases) if p == name]
        out += idx[-BLOCK:]
        if name != "baseline":
            out += idx[:1]
    return frozenset(out)


class Experiment:
    """What every study runner shares: plant, solver options, tasks, the learned model.

    Parameters
    ----------
    study : scenarios.Study
    all_targets : bool
        Make every target of ``study.targets_deg`` a task, or only the first.

    Raises
    ------
    TypeError
        If ``study`` is not a Study.
    ValueError
        If the plant cannot reach the study's postures or the study's memory estimate
        exceeds the limit (:func:`scenarios._limits.check_study_limits`).
    """

    kind = ""

    def __init__(self, study, all_targets: bool):
        from ._study import Study

        if not isinstance(study, Study):
            raise TypeError(f"study must be a scenarios.Study, got {type(study).__name__}")
        self.t_start = time.perf_counter()
        self.study = study
        self.loop = study.loop
        self.plant = S.make_plant(study)
        check_study_limits(study, self.plant)  # reachable targets, memory within the limit
        self.options = S.solver_options(study)
        #: trial 1 (and each target's first plan) cold from u_init, or warm from the analytic plan
        self.cold = study.loop.first_warm_start == "u_init"
        n_tasks = len(study.targets_deg) if all_targets else 1
        self.tasks = [S.make_task(study, self.plant, i) for i in range(n_tasks)]
        #: cold-start controls (study.u_init, or the plant's own: a user's MJCF arm holds
        #: the start posture against gravity); every task shares the start posture
        self.U_init = S.initial_controls(study, self.plant, self.tasks[0])
        self.model = None
        self.babble_info: dict = {}
        #: kernels compile during the set-up (announced; its end is reported by _set_up)
        self.compiling = announce_compilation(study, self.plant)

    def _set_up(self) -> None:
        """Say that the set-up (and any kernel compilation) has finished."""
        seconds = time.perf_counter() - self.t_start
        if self.compiling:
            say("kernels compiled and cached; set-up took %.0f s", seconds)
        else:
            say("set-up took %.1f s", seconds)

    # ------------------------------------------------------------------ pieces
    def _analytic(self, task, field=None, U0=None):
        """The analytic-model plan (result, seconds) of ``task`` in ``field``, from ``U0``."""
        from ._trial import plan

        U0 = self.U_init if U0 is None else U0
        return plan(S.analytic_problem(task, field), task.x0, U0, self.options)

    def _execute(self, task, planned, field=None, *, null: Execution | None = None,
                 oracle: Execution | None = None, draws=None, **extra) -> Execution:
        """Execute the plan ``planned`` (result, seconds) on the plant in ``field``
        with the motor-noise ``draws`` (None: noiseless), measured against ``null``
        and ``oracle`` (default: itself)."""
        from ._trial import execute

        result, seconds = planned
        X, U = execute(self.plant, result, task.x0, task.dt, field,
                       motor_noise=self.study.noise.motor_noise(), noise_draws=draws)
        rec, hand = S.measure(task, X, U, result, seconds,
                              null_hand=None if null is None else null.hand,
                              oracle_hand=None if oracle is None else oracle.hand,
                              oracle_cost=None if oracle is None else oracle.cost, **extra)
        return Execution(result=result, X=X, U=U, hand=hand, record=rec)

    def _learned(self, task, U_warm, *, first: bool, linearize, **run_trial_kw):
        """A replan on the model warm-started from ``U_warm`` (cold if ``first`` and
        ``loop.first_warm_start`` is ``"u_init"``), run on the plant (TrialOutcome)."""
        return S.learned_trial(self.model, self.plant, task, self.study, U_warm, self.options,
                               cold=first and self.cold, linearize=linearize, **run_trial_kw)

    def _measure_learned(self, task, out, *, null: Execution, oracle: Execution, **extra):
        """(record, hand) of the learned-model trial ``out``, with the model's numbers."""
        model = self.model
        return S.measure(task, out.X, out.U, out.result, out.solve_time_s,
                         null_hand=null.hand, oracle_hand=oracle.hand, oracle_cost=oracle.cost,
                         num_rfs=model.num_rfs, model_error=out.model_error,
                         n_updates=model.n_updates_, coverage=model.coverage(out.X[:-1], out.U),
                         **extra)

    def _noise_config(self) -> dict:
        """The motor noise as run: settings, the MotorNoise levels and the stream keys."""
        noise = self.study.noise.motor_noise()
        return {**self.study.noise.to_dict(), "active": noise is not None,
                "model": None if noise is None else noise.to_dict(),
                "streams": {"trial": S.NOISE_TRIAL, "explore": S.NOISE_EXPLORE,
                            "reach": S.NOISE_REACH, "practice": S.NOISE_PRACTICE,
                            "probe": S.NOISE_PROBE},
                "seed": self.study.seed}

    def _build_model(self, plans=()) -> None:
        """Babble and learn; ``plans`` (state trajectories of the analytic null-field
        plans) for ``learner.babble.region = "plan"``."""
        self.model, self.babble_info = S.build_model(self.study, self.plant, plans)

    def _warm_start(self, analytic: Execution) -> np.ndarray:
        return self.U_init if self.cold else np.asarray(analytic.result.U)

    def _config(self, **extra) -> dict:
        from ilqg_ld import __version__, thread_settings

        study, model = self.study, self.model
        return {
            **study.to_dict(), "package_version": __version__,
            "versions": dependency_versions(), "threads": thread_settings(),
            "plant_config": S.plant_config(self.plant), "model": model.config(),
            "update_mode": study.learner.update_mode, "training_target": model.target,
            "integrator": "euler", "babble": self.babble_info, **extra,
            "loop": self.loop.to_dict(),
            "rf_input_names": list(model.input_names), "rf_output_names": list(RF_OUTPUT_NAMES),
        }

    def _result(self, records, references, trajectories, config):
        from ._results import StudyResult

        trajectories.update(S.rf_center_trajectories(self.model.learner, self.model.n_in))
        config["wall_time_s"] = time.perf_counter() - self.t_start
        return StudyResult(kind=self.kind, study=self.study, config=config,
                           records=tuple(records), references=references,
                           trajectories=trajectories)


class AdaptationExperiment(Experiment):
    """The iLQG-LD adaptation study (Mitrovic, Klanke & Vijayakumar 2010), set up: the
    first target's task, the field schedule, the analytic references and the babbled,
    explored model.

    Attributes
    ----------
    task : scenarios._setup.Task
        The reach (the study's first target).
    field : arm_models field or None
        The field of the field phase (None for ``field.kind = "none"`` or magnitude 0).
    trial_fields : tuple
        Per trial, the field it is executed in (``field`` in the field phase, else None).
    null, oracle, field_ignoring : Execution
        The analytic null-field plan; the analytic plan that knows the field (the
        null plan if there is none); the null plan executed in the field.
    linearizers : (callable or None, callable or None)
        The planner's linearisation when the previous trial was outside / inside
        the field (None: the model's own; see ``loop.derivatives``).
    explore_info : dict
        Report of the exploratory reaches.
    """

    kind = "adaptation"

    def __init__(self, study):
        super().__init__(study, all_targets=False)
        task = self.task = self.tasks[0]
        self.field = field = S.make_field(study.field, task)
        self.trial_fields = tuple(field if p == "field" else None for p in study.phases)
        # analytic references, planned once, executed on the plant
        say("planning the analytic references (null-field plan%s)",
            "" if field is None else ", the oracle that knows the field")
        null_plan = self._analytic(task)
        self.null = null = self._execute(task, null_plan)
        if field is not None:
            self.oracle = self._execute(task, self._analytic(task, field, null_plan[0].U),
                                        field, null=null)
            self.field_ignoring = self._execute(task, null_plan, field, null=null,
                                                oracle=self.oracle)
        else:
            self.oracle = self.field_ignoring = null
        self._build_model((null.result.X,))
        # value and Jacobian accuracy of the babbled model along the optimal reach: the
        # planner's fixed point depends on the Jacobian, which LWPR learns far less well
        self.babble_info["model_quality_null_plan"] = self._null_quality()
        lin_null = S.planning_linearizer(task, self.loop, None)  # None unless the ablation
        lin_field = S.planning_linearizer(task, self.loop, field) if field is not None else lin_null
        self.linearizers = (lin_null, lin_field)
        if self.loop.explore_trials:
            say("exploring: %d noisy reaches on the unperturbed plant, learned",
                self.loop.explore_trials)
        self.explore_info = S.explore(self.model, self.plant, task, study,
                                      self._warm_start(null), self.options, linearize=lin_null)
        self.explore_info["model_quality_null_plan"] = self._null_quality()
        #: per trial run so far: its (null, oracle, field-ignoring) references
        self.trial_references: list[tuple[Execution, Execution, Execution]] = []
        loop = self.loop
        #: trial index -> probe executions of its plan and reference (claims' blocks)
        self.probes: dict[int, dict[str, np.ndarray]] = {}
        self.probe_trials = _probe_trials(study)
        #: time-indexed Jacobian corrections from the last trials (None: off)
        self.regression = None
        if loop.trial_regression and loop.derivatives == "learned":
            from ilqg_ld import TrialRegression

            self.regression = TrialRegression(self.model.n_in, 2, task.n_steps,
                                              memory=loop.regression_trials,
                                              window=loop.regression_window,
                                              ridge=loop.regression_ridge,
                                              reset_factor=loop.regression_reset_factor)
        self._set_up()
        say("trials: %d baseline, %d in the field, %d washout", study.n_baseline, study.n_field,
            study.n_washout)

    def _probe_arrays(self) -> dict[str, np.ndarray]:
        """The probe executions as arrays (none without probes): ``probe_trials`` (k,)
        1-based trial numbers; ``probe_cost``, ``probe_reference_cost`` (k, M);
        ``probe_end``, ``probe_reference_end`` (k, M, 2) endpoint offsets [m];
        ``probe_hand``, ``probe_reference_hand`` (k, T+1, 2) mean hand paths over the
        M executions [m]."""
        if not self.probes:
            return {}
        js = sorted(self.probes)
        out = {"probe_trials": np.array([j + 1 for j in js], dtype=np.int64)}
        for key, name in (("plan_cost", "probe_cost"), ("reference_cost", "probe_reference_cost"),
                          ("plan_end", "probe_end"), ("reference_end", "probe_reference_end"),
                          ("plan_hand", "probe_hand"),
                          ("reference_hand", "probe_reference_hand")):
            out[name] = np.stack([self.probes[j][key] for j in js])
        return out

    def _null_quality(self) -> dict:
        return M.model_quality(self.model, self.plant, self.null.X, self.null.U)

    @property
    def U_start(self) -> np.ndarray:
        """Controls trial 1 is warm-started from (the null plan's, or u_init if cold)."""
        return self._warm_start(self.null)

    def trial(self, j: int, U_warm) -> tuple[Any, TrialRecord, np.ndarray]:
        """Trial ``j`` (0-based): replan on the model from ``U_warm``, execute in the trial's
        field, learn every sample ``loop.passes`` times, measure against the references.

        Returns
        -------
        outcome : scenarios._trial.TrialOutcome
        record : TrialRecord
        hand : ndarray, shape (T+1, 2)
        """
        field = self.trial_fields[j]
        # the ablation's derivatives are those of the plant the model was last trained on
        # (the previous trial's), so a field's derivative arrives with its data
        seen_field = j > 0 and self.trial_fields[j - 1] is not None
        draws = S.noise_draws(self.study, self.plant.n_u, S.NOISE_TRIAL, j)
        null, oracle, ignoring = self.references(j, draws)
        # the planning model's view of the best plan: does it rate it above its own?
        model_oracle_cost = _model_cost(self.model, self.task.cost, self.task.x0,
                                        np.asarray(oracle.result.U))
        linearize = self.linearizers[seen_field]
        if self.regression is not None:
            linearize = _corrected(self.model, self.regression.offsets(self.model.learner.predict))
        out = self._learned(self.task, U_warm, first=j == 0, linearize=linearize, field=field,
                            passes=self.loop.passes, noise_draws=draws)
        if self.regression is not None:
            X = out.X
            self.regression.add_trial(self.model.inputs(X[:-1], out.extras["U_learned"]),
                                      (X[1:, 2:4] - X[:-1, 2:4]) / self.task.dt,
                                      out.model_error)
        rec, hand = self._measure_learned(self.task, out, null=null, oracle=oracle,
                                          trial=j + 1, phase=self.study.phases[j],
                                          model_oracle_cost=model_oracle_cost, target_index=0)
        self.trial_references.append((null, oracle, ignoring))
        if j in self.probe_trials:
            self.probes[j] = self._probe(j, out.result, oracle.result)
        return out, rec, hand

    def _probe(self, j: int, plan, reference) -> dict[str, np.ndarray]:
        """Plan and reference of trial ``j`` executed with ``noise.probe_draws`` further
        draws of the probe stream (evaluation only: nothing is learned): executed costs,
        endpoint offsets from the target [m] and the mean executed hand path [m]."""
        from ._trial import execute_probes

        study, task, field = self.study, self.task, self.trial_fields[j]
        noise = study.noise.motor_noise()
        draws = [S.noise_draws(study, self.plant.n_u, S.NOISE_PROBE, j, m)
                 for m in range(study.noise.probe_draws)]
        out = {}
        for name, result in (("plan", plan), ("reference", reference)):
            X, U = execute_probes(self.plant, result, task.x0, task.dt, field, noise, draws)
            out[f"{name}_cost"] = np.array([task.cost.total(x, u) for x, u in zip(X, U)])
            out[f"{name}_end"] = task.hand(X[:, -1]) - task.p_target
            out[f"{name}_hand"] = np.mean([task.hand(x) for x in X], axis=0)
        return out

    def references(self, j: int, draws) -> tuple[Execution, Execution, Execution]:
        """The analytic references of trial ``j`` executed with the trial's motor-noise
        ``draws`` (the same as the learned plan's: common random numbers): the null
        plan in the null field, the oracle (the null plan outside the field phase) and
        the field-ignoring plan, each in the trial's field. Without noise, the
        references planned and executed once."""
        field = self.trial_fields[j]
        if draws is None:
            if field is None:
                return self.null, self.null, self.null
            return self.null, self.oracle, self.field_ignoring
        task = self.task
        null = self._execute(task, (self.null.result, 0.0), None, draws=draws)
        if field is None:
            return null, null, null
        oracle = self._execute(task, (self.oracle.result, 0.0), field, null=null, draws=draws)
        ignoring = self._execute(task, (self.null.result, 0.0), field, null=null,
                                 oracle=oracle, draws=draws)
        return null, oracle, ignoring

    def result(self, records, outcomes, hands) -> Any:
        """The StudyResult of the trials (records, outcomes and hands in trial order)."""
        task, plant = self.task, self.plant
        n = len(records)
        T = task.n_steps
        trajectories = {
            "X": _stack([o.X for o in outcomes], (n, T + 1, plant.n_x)),
            "U": _stack([o.U for o in outcomes], (n, T, plant.n_u)),
            "plan_U": _stack([np.asarray(o.result.U) for o in outcomes], (n, T, plant.n_u)),
            "hand": _stack(hands, (n, T + 1, 2)),
            "plan_hand": _stack([task.hand(np.asarray(o.result.X)) for o in outcomes],
                                (n, T + 1, 2)),
            "null_hand": self.null.hand, "oracle_hand": self.oracle.hand,
            "field_ignoring_hand": self.field_ignoring.hand, "start_hand": task.p_start,
            "target_hand": task.p_target, "t": np.arange(T + 1) * task.dt,
            "null_X": self.null.X, "null_U": self.null.U,
            # the references as executed in each trial (with its motor-noise draws)
            "trial_null_hand": _stack([r[0].hand for r in self.trial_references], (n, T + 1, 2)),
            "trial_oracle_hand": _stack([r[1].hand for r in self.trial_references],
                                        (n, T + 1, 2)),
            "trial_field_ignoring_hand": _stack([r[2].hand for r in self.trial_references],
                                                (n, T + 1, 2)),
            **self._probe_arrays(),
        }
        config = self._config(
            explore=self.explore_info,
            motor_noise=self._noise_config(),
            trial_regression_resets=(None if self.regression is None
                                     else self.regression.n_resets_),
            field_applied=repr(self.field) if self.field is not None else "none",
            q_target_rad=task.q_target.tolist(), n_trials=n)
        null = self.null.record
        references = {
            "null": null,
            "oracle": {"baseline": null, "field": self.oracle.record, "washout": null},
            "field_ignoring": {"baseline": null, "field": self.field_ignoring.record,
                               "washout": null},
        }
        return self._result(records, references, trajectories, config)


class ReachingExperiment(Experiment):
    """The reaching study, set up: one task per target, the babbled model, and per
    target the analytic plan (executed on the plant) and the planner's linearisation.

    Attributes
    ----------
    analytic : list of Execution
        Per target, the analytic plan executed on the unperturbed plant; its
        record is the analytic planner's (``planner="analytic"``).
    linearizers : list of (callable or None)
        Per target, the learned planner's linearisation (None: the model's own).
    explore_info : list of dict
        Reports of the exploratory reaches, one per target explored so far.
    """

    kind = "reaching"

    def __init__(self, study):
        super().__init__(study, all_targets=True)
        n_u = self.plant.n_u
        self.analytic = [self._execute(task, self._analytic(task), planner="analytic",
                                       target_index=i, cost_ratio=1.0,
                                       draws=S.noise_draws(study, n_u, S.NOISE_REACH, i))
                         for i, task in enumerate(self.tasks)]
        # the analytic plans first: learner.babble.region = "plan" babbles where they go
        self._build_model(tuple(a.result.X for a in self.analytic))
        self.linearizers = [S.planning_linearizer(task, self.loop, None) for task in self.tasks]
        self.explore_info: list[dict] = []
        self._set_up()

    def practise(self, i: int) -> tuple[Any, TrialRecord, np.ndarray]:
        """Target ``i``: exploratory reaches, then ``study.n_baseline`` practice trials
        (plan, execute, learn; one unlearned plan for 0), each warm-started from the
        last; the record of the last is the learned planner's.

        Returns
        -------
        outcome : scenarios._trial.TrialOutcome
        record : TrialRecord
        hand : ndarray, shape (T+1, 2)
        """
        study, task, analytic, lin = self.study, self.tasks[i], self.analytic[i], self.linearizers[i]
        U_warm = self._warm_start(analytic)
        say("target %d of %d: %d exploratory reaches, %d practice trials", i + 1,
            len(self.tasks), self.loop.explore_trials, study.n_baseline)
        self.explore_info.append(S.explore(self.model, self.plant, task, study, U_warm,
                                           self.options, target_index=i, linearize=lin))
        n = max(1, study.n_baseline)
        for j in range(n):
            # the measured (last) reach has the analytic reference's draws
            key = (S.NOISE_REACH, i) if j == n - 1 else (S.NOISE_PRACTICE, i, j)
            out = self._learned(task, U_warm, first=j == 0, linearize=lin,
                                learn=study.n_baseline > 0, passes=self.loop.passes,
                                noise_draws=S.noise_draws(study, self.plant.n_u, *key))
            U_warm = np.asarray(out.result.U)
        rec, hand = self._measure_learned(task, out, null=analytic, oracle=analytic,
                                          planner="learned", target_index=i,
                                          practice_trials=int(study.n_baseline))
        cost_a = analytic.cost
        ratio = rec.cost / cost_a if cost_a > 0 else float("inf")
        return out, dataclasses.replace(rec, cost_ratio=ratio), hand

    def result(self, records, outcomes, hands) -> Any:
        """The StudyResult of the targets (``records``: analytic and learned record per
        target; ``outcomes``, ``hands``: the learned planner's, in target order)."""
        study = self.study
        trajectories = {
            "analytic_hand": np.asarray([a.hand for a in self.analytic]),
            "learned_hand": np.asarray(hands),
            "analytic_X": np.asarray([a.X for a in self.analytic]),
            "learned_X": np.asarray([o.X for o in outcomes]),
            "analytic_U": np.asarray([a.U for a in self.analytic]),
            "learned_U": np.asarray([o.U for o in outcomes]),
            "target_hand": np.asarray([t.p_target for t in self.tasks]),
            "start_hand": np.asarray(self.plant.hand_position(np.radians(study.start_deg))),
            "t": np.arange(study.n_steps + 1) * study.dt,
        }
        config = self._config(explore=self.explore_info, motor_noise=self._noise_config())
        return self._result(records, {"analytic": tuple(a.record for a in self.analytic)},
                            trajectories, config)


#: distributions whose versions results.json records (config["versions"])
VERSIONED = ("ilqg-ld", "numpy", "scipy", "numba", "casadi", "mujoco", "threadpoolctl")


def dependency_versions() -> dict:
    """``{distribution: version}`` of :data:`VERSIONED` and Python (None where not installed)."""
    import platform
    from importlib import metadata

    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _corrected(model, offsets):
    """The model's linearisation with the Jacobian corrections ``offsets`` (T, 2, n_in)."""
    def linearize(X, U, t=None):
        return model.linearize(X, U, jacobian_offset=offsets)
    return linearize


def _stack(arrays, shape) -> np.ndarray:
    """``arrays`` stacked into a new float array of ``shape`` (as the runners filled them)."""
    out = np.empty(shape)
    for j, a in enumerate(arrays):
        out[j] = a
    return out
