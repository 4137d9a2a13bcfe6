"""The per-trial record of a study result (:class:`TrialRecord`).

One record per executed reach: every adaptation trial, every reaching
planner and target, and every analytic reference plan. The records are the
rows of ``results.json`` (``records`` and ``reference``); the results schema
in the docs is generated from ``dataclasses.fields(TrialRecord)`` and the
``Attributes`` section below.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["TrialRecord"]


#: the values of TrialRecord.phase (the adaptation phases) and TrialRecord.planner
RECORD_PHASES = ("baseline", "field", "washout")
RECORD_PLANNERS = ("analytic", "learned")


@dataclass(frozen=True)
class TrialRecord:
    """The measures of one executed reach (project definitions, not from the papers).

    Fields that exist only for some records are None elsewhere (and left out
    of ``results.json``): the trial number and phase only for adaptation
    trials, planner and cost ratio only for reaching records, the model's
    numbers only for reaches planned on the learned model. The measures every
    record has default to NaN (``u_range`` to (NaN, NaN), ``iterations`` to 0,
    ``status`` to ``""``) for records built by hand; values are converted to
    plain ``int``/``float``/``str``/``tuple`` on construction.

    Attributes
    ----------
    trial : int or None
        1-based trial number of an adaptation trial; None for reaching records
        and the analytic references.
    phase : {"baseline", "field", "washout"} or None
        Adaptation phase of the trial; None for reaching records and references.
    planner : {"analytic", "learned"} or None
        Reaching records: the planner (the plant's analytic model or the
        learned model); None for adaptation records.
    target_index : int or None
        0-based index of the target in ``study.targets_deg``; None for the
        adaptation references.
    mpd_m : float
        Maximum perpendicular distance [m] of the hand path from the straight
        start-target line.
    deviation_m : float
        Signed perpendicular deviation [m] of the hand path from the reference
        path (adaptation: the null-field plan's; reaching: the analytic plan's)
        at its largest magnitude; positive to the left of the reach.
    oracle_gap_m : float
        Largest distance [m] between the hand path and the oracle's (in the
        field phase the analytic planner that knows the field, elsewhere the
        null-field plan; reaching: the analytic plan).
    endpoint_error_m : float
        Distance [m] of the final hand position from the target.
    joint_error_rad : float
        Norm of the final joint-angle error [rad].
    final_speed : float
        Norm of the final joint velocity [rad/s].
    perp_error_at_peak_speed_m : float
        Perpendicular distance [m] of the hand from the start-target line at
        the time of peak hand speed.
    cost : float
        Cost J of the executed trajectory (``arm_models.ReachCost``; cost units).
    oracle_cost : float
        Cost J of the oracle's executed trajectory (as for ``oracle_gap_m``).
    coactivation : float
        Co-activation index of the antagonist muscle pairs, integrated over
        the movement [s].
    bound_share : float
        Share in [0, 1] of the commands at a control bound.
    u_range : (float, float)
        Smallest and largest command (command units).
    iterations : int
        iLQG iterations of the plan.
    solve_time_s : float
        Wall time of the plan [s].
    status : str
        Solver exit status (``ilqg_ld`` status name, lower case, e.g. ``"tol_fun"``).
    planned_cost : float
        Cost J the planner predicted for its plan (on its model).
    stationarity : float
        Stationarity measure of the final plan (solver units; NaN if unknown).
    cost_ratio : float or None
        Reaching records: ``cost`` / analytic plan's cost (1.0 for the
        analytic planner; inf if that cost is 0); None for adaptation records.
    num_rfs : tuple of int or None
        Receptive fields of the learned model, one count per output (q1dd,
        q2dd) after the trial; for a two-rate learner the sum of slow and fast
        model. None for analytic plans.
    model_error : float or None
        RMS joint-acceleration error [rad/s^2] of the learned model on the
        trial's executed samples before learning them; None for analytic plans.
    n_updates : int or None
        Samples the learned model has been updated with in total after the
        trial (babbling included); None for analytic plans.
    coverage : float or None
        Share in [0, 1] of the executed samples inside the learned model's
        receptive fields (activation above its generation threshold); None for
        analytic plans.
    model_oracle_cost : float or None
        Adaptation trials: the cost J the trial's planning model predicts for
        the oracle's controls, rolled out open loop from the start (compare
        ``planned_cost``); None elsewhere.
    practice_trials : int or None
        Reaching records of the learned planner: practice trials per target
        (``study.n_baseline``); None elsewhere.
    """

    trial: int | None = None
    phase: str | None = None
    planner: str | None = None
    target_index: int | None = None
    mpd_m: float = math.nan
    deviation_m: float = math.nan
    oracle_gap_m: float = math.nan
    endpoint_error_m: float = math.nan
    joint_error_rad: float = math.nan
    final_speed: float = math.nan
    perp_error_at_peak_speed_m: float = math.nan
    cost: float = math.nan
    oracle_cost: float = math.nan
    coactivation: float = math.nan
    bound_share: float = math.nan
    u_range: tuple[float, float] = (math.nan, math.nan)
    iterations: int = 0
    solve_time_s: float = math.nan
    status: str = ""
    planned_cost: float = math.nan
    stationarity: float = math.nan
    cost_ratio: float | None = None
    num_rfs: tuple[int, ...] | None = None
    model_error: float | None = None
    n_updates: int | None = None
    coverage: float | None = None
    model_oracle_cost: float | None = None
    practice_trials: int | None = None

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            optional = f.type.endswith("| None")
            if value is None:
                if not optional:
                    raise TypeError(f"TrialRecord.{f.name} must not be None")
                continue
            object.__setattr__(self, f.name, _convert(value, f.type, f"TrialRecord.{f.name}"))
        for name, allowed in (("phase", RECORD_PHASES), ("planner", RECORD_PLANNERS)):
            value = getattr(self, name)
            if value is not None and value not in allowed:
                raise ValueError(f"TrialRecord.{name} must be one of {list(allowed)} or None, "
                                 f"got {value!r}")
        for name in ("trial", "target_index", "iterations", "practice_trials", "n_updates"):
            value = getattr(self, name)
            if value is not None and value < (1 if name == "trial" else 0):
                raise ValueError(f"TrialRecord.{name} must be >= {1 if name == 'trial' else 0}, "
                                 f"got {value}")

    def to_dict(self) -> dict:
        """The record as a plain dict (JSON-able apart from non-finite floats); fields
        that are None are left out, tuples become lists."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_dict(cls, d, where: str = "record") -> "TrialRecord":
        """A record from its :meth:`to_dict` form (as read from ``results.json``).

        A ``null`` float (``results.json`` stores non-finite floats as null) is
        read as NaN; a missing optional key is None.

        Parameters
        ----------
        d : mapping
            Field name -> value.
        where : str, default="record"
            Where the record is (e.g. ``records[3]``), for error messages.

        Returns
        -------
        TrialRecord

        Raises
        ------
        ValueError
            On unknown keys or wrongly typed values; the message starts with ``where``.
        """
        if not isinstance(d, Mapping):
            raise ValueError(f"{where}: a record must be a table, got {type(d).__name__}")
        types = {f.name: f.type for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - set(types))
        if unknown:
            raise ValueError(f"{where}: unknown record key(s) {', '.join(map(repr, unknown))}")
        kwargs = {}
        for key, value in d.items():
            if types[key].startswith("float"):
                value = math.nan if value is None else value
            elif types[key].startswith("tuple[float") and isinstance(value, list):
                value = [math.nan if v is None else v for v in value]
            kwargs[key] = value
        try:
            return cls(**kwargs)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None


def _convert(value, typ: str, name: str):
    """``value`` as the plain Python type of the annotation ``typ`` (a string)."""
    if typ.startswith("tuple["):
        if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
            raise TypeError(f"{name} must be a sequence, got {type(value).__name__}")
        item = typ[len("tuple["):].split(",")[0].split("]")[0].strip()
        out = tuple(_convert(v, item, f"{name}[{i}]") for i, v in enumerate(value))
        if "..." not in typ and len(out) != typ.count(",") + 1:
            raise TypeError(f"{name} must have {typ.count(',') + 1} entries, got {len(out)}")
        return out
    if typ.startswith("int"):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
        return int(value)
    if typ.startswith("float"):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
        return float(value)
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, got {type(value).__name__}")
    return value
