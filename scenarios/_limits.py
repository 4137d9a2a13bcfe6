"""What a study asks of the machine and of the arm, checked before it runs.

Two checks that a study's fields cannot make alone, because they need the plant:

- **Reachability.** The start posture and every target lie within the plant's joint
  limits (``plant.params.q_min`` .. ``q_max``), and every target's hand position is at
  least :data:`MIN_REACH_M` from the start's (a reach to where the hand already is has
  no direction, so its measures are undefined).
- **Memory.** :func:`study_memory_estimate` adds up the dominant arrays of a run
  (babbling samples, the GP's fit matrices, the solver's per-step derivatives and
  workspace, the stored trajectories); a study whose estimate exceeds
  :data:`MEMORY_LIMIT_BYTES` (4 GiB, or the environment variable
  ``ILQG_LD_MAX_MEMORY_GB``) is refused with the figure and its largest term, instead
  of running into memory exhaustion (e.g. ``--babble 10000000000`` or ``--dt 1e-9``).
  The estimate is an order of magnitude, not a measurement: it counts 8-byte floats.
"""
from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["MEMORY_LIMIT_BYTES", "MIN_REACH_M", "check_study_limits", "study_memory_estimate"]

#: Default limit of :func:`study_memory_estimate` [bytes] (4 GiB); the environment
#: variable ``ILQG_LD_MAX_MEMORY_GB`` (a positive number of GiB) replaces it.
MEMORY_LIMIT_BYTES = 4 * 2**30
#: Shortest reach [m]: the hand distance between the start posture and a target.
MIN_REACH_M = 1e-3

#: default GP sizes of ``learner.gp`` (scenarios.GpLwprSettings)
_GP_DEFAULTS = {"max_points": 1000, "n_fit": 20000}


def memory_limit_bytes() -> float:
    """The memory limit in force [bytes]: ``ILQG_LD_MAX_MEMORY_GB`` if set, else
    :data:`MEMORY_LIMIT_BYTES`.

    Raises
    ------
    ValueError
        If ``ILQG_LD_MAX_MEMORY_GB`` is set but not a positive finite number.
    """
    text = os.environ.get("ILQG_LD_MAX_MEMORY_GB")
    if text is None:
        return float(MEMORY_LIMIT_BYTES)
    try:
        gb = float(text)
    except ValueError:
        gb = math.nan
    if not (math.isfinite(gb) and gb > 0):
        raise ValueError(f"ILQG_LD_MAX_MEMORY_GB must be a positive number of GiB, got {text!r}")
    return gb * 2**30


def study_memory_estimate(study, n_x: int = 10, n_u: int = 6) -> dict[str, float]:
    """Estimated peak memory of running ``study`` [bytes], by term.

    Parameters
    ----------
    study : scenarios.Study
        The study.
    n_x, n_u : int, default=10, 6
        State and control dimensions of its plant.

    Returns
    -------
    dict of str to float
        ``"babbling"`` (n_babble samples of states, commands and targets, a few
        copies), ``"gp"`` (the GP's n_fit x max_points fit matrices, gp-lwpr only),
        ``"solver"`` (per step: the dynamics and cost derivatives, gains, value
        function and line-search rollouts), ``"trajectories"`` (the stored arrays of
        every trial) and ``"total"``, all in bytes.
    """
    f = 8.0
    z = n_x + n_u
    T = study.n_steps
    n_trials = max(study.n_trials, 1) * max(len(study.targets_deg), 1) * 2
    terms = {
        "babbling": 4 * study.learner.n_babble * (2 * n_x + n_u) * f,
        "gp": 0.0,
        "solver": 12 * (T + 1) * (z * z + 12 * z) * f,
        "trajectories": n_trials * (T + 1) * (n_x + n_u + 12) * f,
    }
    if study.learner.kind == "gp-lwpr":
        gp = {**_GP_DEFAULTS, **dict(getattr(study.learner, "gp", {}) or {})}
        terms["gp"] = 3 * min(gp["n_fit"], study.learner.n_babble) * gp["max_points"] * f
    terms["total"] = sum(terms.values())
    return terms


def _gib(nbytes: float) -> str:
    return f"{nbytes / 2**30:.3g} GiB"


def check_study_limits(study, plant) -> None:
    """Refuse a study its plant cannot reach or the machine cannot hold (see the module).

    Parameters
    ----------
    study : scenarios.Study
        The study.
    plant : arm_models.Plant
        The plant it runs on (``make_plant(study.plant, **study.plant_options)``).

    Raises
    ------
    ValueError
        Naming the study key (``start_deg``, ``targets_deg[i]``) and the limits, or the
        memory estimate, its largest term and the limit.
    """
    q_min = np.degrees(np.asarray(plant.params.q_min, dtype=float))
    q_max = np.degrees(np.asarray(plant.params.q_max, dtype=float))
    limits = f"[{q_min[0]:g}, {q_max[0]:g}] x [{q_min[1]:g}, {q_max[1]:g}] deg"
    postures = [("start_deg", study.start_deg)] + [
        (f"targets_deg[{i}]", t) for i, t in enumerate(study.targets_deg)]
    for key, q in postures:
        q = np.asarray(q, dtype=float)
        if np.any(q < q_min) or np.any(q > q_max):
            raise ValueError(f"{key} = ({q[0]:g}, {q[1]:g}) deg is outside the {study.plant} "
                             f"arm's joint limits {limits}: the arm cannot reach it")
    p0 = plant.hand_position(np.radians(study.start_deg))
    for i, t in enumerate(study.targets_deg):
        d = float(np.linalg.norm(plant.hand_position(np.radians(t)) - p0))
        if d < MIN_REACH_M:
            raise ValueError(f"targets_deg[{i}] = ({t[0]:g}, {t[1]:g}) deg puts the hand "
                             f"{1000 * d:.3g} mm from the start posture start_deg; a reach "
                             f"needs at least {1000 * MIN_REACH_M:g} mm")
    est = study_memory_estimate(study, plant.n_x, plant.n_u)
    limit = memory_limit_bytes()
    if est["total"] > limit:
        name, big = max(((k, v) for k, v in est.items() if k != "total"), key=lambda kv: kv[1])
        hint = {"babbling": "learner.n_babble", "gp": "learner.gp.n_fit / max_points",
                "solver": "horizon_s / dt (steps per reach)",
                "trajectories": "trials x steps"}[name]
        raise ValueError(
            f"the study needs an estimated {_gib(est['total'])} of memory, more than the limit "
            f"{_gib(limit)} (ILQG_LD_MAX_MEMORY_GB): the largest term is {name}, {_gib(big)} "
            f"(from {hint}: learner.n_babble = {study.learner.n_babble}, "
            f"{study.n_steps} steps of dt = {study.dt:g} s)")
