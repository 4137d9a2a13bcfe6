"""Studies as data: a frozen, validated description of a reaching or adaptation study.

A :class:`Study` holds every free choice of the iLQG-LD protocol
(the papers give none of these settings): plant and its options, start posture, targets, time
step and horizon, cost weights, initial control guess, force field, the
number of baseline / field / washout trials, learner and solver settings and
the seed. Nothing a runner does may depend on a setting that is not in here,
and ``Study.to_dict()`` is embedded in every results file.

Studies load from TOML (:func:`load_study`) or are built in Python::

    >>> import scenarios
    >>> s = scenarios.Study.default("adaptation", "kawato")
    >>> s.n_steps
    50
    >>> s.replace(n_field=30).n_trials
    45

Validation happens on construction (the dataclasses are frozen), so an
invalid study cannot exist; error messages name the dotted key, e.g.
``learner.n_babble must be >= 1, got 0``. The nested tables (``field``,
``weights``, ``learner`` with ``learner.babble``, ``loop``) live in
``_study_tables.py`` and are re-exported here.
"""
from __future__ import annotations

import dataclasses
import difflib
import numbers
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from dataclasses import field as _field
from typing import Any

from ilqg_ld.validation import check_choice, check_int, check_real

from ._study_tables import (
    BabbleSettings,
    CostWeights,
    FieldSpec,
    GpLwprSettings,
    LearnerSettings,
    LoopSettings,
    NoiseSettings,
    LwprSettings,
    PriorLwprSettings,
    TwoRateLwprSettings,
    _check_keys,
    _empty_mapping,
    _freeze_mapping,
    _pair,
    _set,
    _thaw,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "FieldSpec",
    "CostWeights",
    "LearnerSettings",
    "LwprSettings",
    "TwoRateLwprSettings",
    "PriorLwprSettings",
    "GpLwprSettings",
    "BabbleSettings",
    "LoopSettings",
    "NoiseSettings",
    "Study",
    "PLANT_DEFAULTS",
    "load_study",
    "read_study_dict",
]

STUDY_KINDS = ("adaptation", "reaching")
PLANTS = ("kawato", "todorov-li", "mujoco")
PHASES = ("baseline", "field", "washout")


# --------------------------------------------------------------------------- Study
_LD_WEIGHTS = {"w_p": 1000.0, "w_v": 1.0, "w_e": 1.0}
# Per-plant adjustments of the defaults, applied by Study.default() and by
# Study.from_dict()/load_study() for keys a study file leaves out. Values are
# partial study dicts (nested like the TOML file). Filled in by the iLQG-LD
# core after tuning; an empty table means the class defaults are used.
PLANT_DEFAULTS: dict[str, dict[str, Any]] = {
    # iLQG-LD core tuning (project choices; the design notes, iLQG-LD studies). The cost
    # weights (w_p, w_v, w_e) = (1e3, 1, 1) of every plant: their analytic plans still end on
    # target, and with the protocol's suggested (1e4, 1e2, 0.1) a millimetre of learned-model
    # residual already costs several times the optimum. Babbling may exceed the Kawato joint
    # limits (metadata; the analytic optimum itself flexes the elbow past them): the babbling
    # box is start/targets +- margin_deg.
    "kawato": {"weights": _LD_WEIGHTS, "learner": {"babble": {"clip_to_limits": False}}},
    "todorov-li": {"weights": _LD_WEIGHTS},
    # learner.babble.region = "plan" (the box spans the analytic null plan too) is not the
    # default of any plant: on MyoSuite's arm26 port it made the learned plans worse (design
    # notes, arms).
    "mujoco": {"weights": _LD_WEIGHTS},
}

# Per-kind adjustments applied by Study.default() before PLANT_DEFAULTS: reaching
# studies compare planners on the unperturbed plant (run_reaching uses no field).
KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "adaptation": {},
    "reaching": {"field": {"kind": "none", "magnitude": 0.0}},
}

_NESTED = {"weights": CostWeights, "field": FieldSpec, "learner": LearnerSettings,
           "loop": LoopSettings, "noise": NoiseSettings}


@dataclass(frozen=True)
class Study:
    """A complete, immutable description of one reaching or adaptation study.

    Parameters
    ----------
    name : str, default="default-adaptation"
        Free-form label, used in summaries and figure titles.
    kind : {"adaptation", "reaching"}, default="adaptation"
        ``"reaching"``: analytic-model and learned-model iLQG to every target,
        side by side. ``"adaptation"``: the iLQG-LD trial loop
        (baseline -> field -> washout).
    plant : {"kawato", "todorov-li", "mujoco"}, default="kawato"
        The arm plant (``arm_models.make_plant`` name).
    plant_options : mapping, default={}
        Keyword arguments of the plant constructor.
    start_deg : (float, float), default=(45.0, 70.0)
        Start posture (shoulder q1, elbow q2) [deg]; the start velocity is 0.
    targets_deg : tuple of (float, float), default=((80.0, 40.0),)
        Target postures [deg]; at least one.
    dt : float, default=0.01
        Time step [s]. Must be > 0.
    horizon_s : float, default=0.5
        Movement duration [s]; must be a whole multiple of ``dt``.
    weights : CostWeights
        Cost weights w_p, w_v, w_e.
    u_init : float, default=0.1
        Initial control guess of trial 1 (all muscles); in [0, 1].
    field : FieldSpec, default=constant 2 N
        Field applied in the field phase (adaptation) or to every reach
        (reaching).
    n_baseline, n_field, n_washout : int, default=5, 20, 10
        Trials per phase (>= 0 each; an adaptation study needs >= 1 in total).
    learner : LearnerSettings, default=GpLwprSettings()
        Learner, babbling and update settings: one class per ``learner.kind``
        (:class:`LwprSettings`, :class:`TwoRateLwprSettings`,
        :class:`PriorLwprSettings`, :class:`GpLwprSettings`).
    loop : LoopSettings
        Learning passes, warm-start and trust-region settings of the trial loop.
    noise : NoiseSettings
        Motor noise of every executed reach (on by default; see NoiseSettings).
    solver : mapping, default={}
        Overrides of ``ilqg_ld.SolverOptions`` fields.
    seed : int, default=0
        Seed of every random choice (babbling, noise). Must be >= 0.
    """

    name: str = "default-adaptation"
    kind: str = "adaptation"
    plant: str = "kawato"
    plant_options: Mapping[str, Any] = _field(default_factory=_empty_mapping)
    start_deg: tuple[float, float] = (45.0, 70.0)
    targets_deg: tuple[tuple[float, float], ...] = ((80.0, 40.0),)
    dt: float = 0.01
    horizon_s: float = 0.5
    weights: CostWeights = _field(default_factory=CostWeights)
    u_init: float = 0.1
    field: FieldSpec = _field(default_factory=FieldSpec)
    n_baseline: int = 5
    n_field: int = 20
    n_washout: int = 10
    learner: LearnerSettings = _field(default_factory=GpLwprSettings)
    loop: LoopSettings = _field(default_factory=LoopSettings)
    noise: NoiseSettings = _field(default_factory=NoiseSettings)
    solver: Mapping[str, Any] = _field(default_factory=_empty_mapping)
    seed: int = 0

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        check_choice(self.kind, "kind", STUDY_KINDS)
        if not isinstance(self.plant, str):
            raise TypeError(f"plant must be a string, got {type(self.plant).__name__}")
        _set(self, "plant", self.plant.lower().replace("_", "-"))
        check_choice(self.plant, "plant", PLANTS)
        _set(self, "plant_options", _freeze_mapping(self.plant_options, "plant_options"))
        _set(self, "start_deg", _pair(self.start_deg, "start_deg"))
        targets = self.targets_deg
        if isinstance(targets, (str, bytes)) or not hasattr(targets, "__len__"):
            raise TypeError(f"targets_deg must be a list of [q1, q2] pairs, got {type(targets).__name__}")
        if len(targets) == 0:
            raise ValueError("targets_deg must hold at least one [q1, q2] pair [deg]")
        if len(targets) == 2 and all(isinstance(t, numbers.Real) for t in targets):
            raise TypeError(f"targets_deg must be a list of [q1, q2] pairs; for one target write "
                            f"[[{targets[0]}, {targets[1]}]], got [{targets[0]}, {targets[1]}]")
        _set(self, "targets_deg",
             tuple(_pair(t, f"targets_deg[{i}]") for i, t in enumerate(targets)))
        _set(self, "dt", check_real(self.dt, "dt", low=0.0, low_open=True))
        _set(self, "horizon_s", check_real(self.horizon_s, "horizon_s", low=0.0, low_open=True))
        n = round(self.horizon_s / self.dt)
        if n < 1 or abs(n * self.dt - self.horizon_s) > 1e-9 * max(1.0, self.horizon_s):
            raise ValueError(
                f"horizon_s must be a whole multiple of dt >= dt, got horizon_s={self.horizon_s} "
                f"and dt={self.dt} (ratio {self.horizon_s / self.dt:.6g})"
            )
        for name, cls in _NESTED.items():
            if not isinstance(getattr(self, name), cls):
                raise TypeError(
                    f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}"
                    f" (use Study.from_dict for plain mappings)"
                )
        if self.learner.babble.episode_s < self.dt:
            raise ValueError(f"learner.babble.episode_s must be >= dt = {self.dt} [s], got "
                             f"{self.learner.babble.episode_s}")
        _set(self, "u_init", check_real(self.u_init, "u_init", low=0.0, high=1.0))
        for name in ("n_baseline", "n_field", "n_washout"):
            _set(self, name, check_int(getattr(self, name), name, low=0))
        if self.kind == "reaching" and not (self.field.kind == "none"
                                            or (self.field.kind != "custom"
                                                and self.field.magnitude == 0.0)):
            # run_reaching plans and executes on the unperturbed plant: a field here
            # would be silently ignored
            raise ValueError(f"field must be 'none' for a reaching study (reaches run on the "
                             f"unperturbed plant; fields are for adaptation studies), "
                             f"got {self.field.kind}:{self.field.magnitude:g}")
        if self.kind == "adaptation" and self.n_trials < 1:
            raise ValueError("an adaptation study needs at least one trial "
                             "(n_baseline + n_field + n_washout >= 1)")
        _set(self, "solver", _freeze_mapping(self.solver, "solver"))
        self._check_solver_keys()
        _set(self, "seed", check_int(self.seed, "seed", low=0))

    def _check_solver_keys(self) -> None:
        # Catch a misspelt solver option when the study is made, not minutes into a run.
        if not self.solver:
            return
        try:
            from ilqg_ld import SolverOptions
        except ImportError:  # solver not installed yet: the runner reports it
            return
        if not dataclasses.is_dataclass(SolverOptions):
            return
        allowed = [f.name for f in dataclasses.fields(SolverOptions)]
        for key in self.solver:
            if key not in allowed:
                hint = difflib.get_close_matches(key, allowed, n=1)
                extra = f" (did you mean 'solver.{hint[0]}'?)" if hint else ""
                raise ValueError(f"unknown key 'solver.{key}'{extra}; "
                                 f"allowed keys: {', '.join(allowed)}")
        try:  # the options validate their own ranges
            SolverOptions(**self.solver)
        except (TypeError, ValueError) as exc:
            msg = str(exc)
            named = any(msg.startswith(k) for k in self.solver)
            raise type(exc)(f"solver.{msg}" if named else f"solver: {msg}") from None

    # ------------------------------------------------------------------ derived
    @property
    def n_steps(self) -> int:
        """Number of control steps N = round(horizon_s / dt)."""
        return round(self.horizon_s / self.dt)

    @property
    def n_trials(self) -> int:
        """Total adaptation trials n_baseline + n_field + n_washout."""
        return self.n_baseline + self.n_field + self.n_washout

    @property
    def phases(self) -> tuple[str, ...]:
        """Phase name of each adaptation trial, in order (length ``n_trials``)."""
        return (("baseline",) * self.n_baseline + ("field",) * self.n_field
                + ("washout",) * self.n_washout)

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(cls, kind: str = "adaptation", plant: str = "kawato") -> "Study":
        """The default study of ``kind`` on ``plant``.

        The class defaults, then ``KIND_DEFAULTS[kind]`` (reaching: no field),
        then ``PLANT_DEFAULTS[plant]``.

        Parameters
        ----------
        kind : {"adaptation", "reaching"}, default="adaptation"
        plant : {"kawato", "todorov-li", "mujoco"}, default="kawato"
        """
        check_choice(kind, "kind", STUDY_KINDS)
        if not isinstance(plant, str):
            raise TypeError(f"plant must be a string, got {type(plant).__name__}")
        plant = plant.lower().replace("_", "-")
        check_choice(plant, "plant", PLANTS)
        name = f"default-{kind}" if plant == "kawato" else f"default-{kind}-{plant}"
        # built as an adaptation study: the class defaults include its field
        base = dict(cls(name=name, kind="adaptation", plant=plant).to_dict(), kind=kind)
        base = _deep_merge(base, KIND_DEFAULTS.get(kind, {}))
        return cls._from_full_dict(_deep_merge(base, PLANT_DEFAULTS.get(plant, {})))

    def replace(self, **changes) -> "Study":
        """A validated copy with top-level fields changed.

        Parameters
        ----------
        **changes
            Field names of :class:`Study` and their new values. Nested fields
            take their dataclass or, for convenience, a mapping merged into
            the current value (``replace(weights={"w_e": 0.2})``); ``field``
            also takes the CLI string form (``replace(field="curl:0.3")``).

        Returns
        -------
        Study

        Raises
        ------
        TypeError
            On an unknown field name or a wrongly typed value.
        ValueError
            On an out-of-range value (the message names the key).
        """
        allowed = {f.name for f in dataclasses.fields(self)}
        for key in changes:
            if key not in allowed:
                raise TypeError(f"Study.replace() got an unknown field {key!r}")
        for name, cls in _NESTED.items():
            if name in changes and isinstance(changes[name], Mapping):
                merged = _deep_merge(getattr(self, name).to_dict(), changes[name])
                changes[name] = cls.from_dict(merged, prefix=f"{name}.")
            elif name == "field" and isinstance(changes.get(name), str):
                changes[name] = FieldSpec.parse(changes[name])
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """The full configuration as plain JSON-able data (lists, dicts, numbers, strings)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "plant": self.plant,
            "plant_options": _thaw(self.plant_options),
            "start_deg": list(self.start_deg),
            "targets_deg": [list(t) for t in self.targets_deg],
            "dt": self.dt,
            "horizon_s": self.horizon_s,
            "weights": self.weights.to_dict(),
            "u_init": self.u_init,
            "field": self.field.to_dict(),
            "n_baseline": self.n_baseline,
            "n_field": self.n_field,
            "n_washout": self.n_washout,
            "learner": self.learner.to_dict(),
            "loop": self.loop.to_dict(),
            "noise": self.noise.to_dict(),
            "solver": _thaw(self.solver),
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Study":
        """Build a study from a (possibly partial) mapping, strictly.

        Parameters
        ----------
        d : mapping
            Keys as in :meth:`to_dict`; ``field`` may also be the CLI string.

        Keys left out take the values of ``Study.default(kind, plant)`` (so
        per-plant defaults apply); nested tables are merged key by key.
        Unknown or mistyped keys raise an error naming the dotted key.

        Raises
        ------
        ValueError, TypeError
            Naming the offending key, e.g. ``learner.n_babble must be >= 1, got 0``.
        """
        _check_keys(d, cls, "")
        kind = d.get("kind", "adaptation")
        plant = d.get("plant", "kawato")
        base = cls.default(kind, plant).to_dict()  # validates kind and plant
        return cls._from_full_dict(_deep_merge(base, d))

    @classmethod
    def _from_full_dict(cls, d: Mapping[str, Any]) -> "Study":
        kwargs = dict(d)
        for name, sub in _NESTED.items():
            if name in kwargs:
                kwargs[name] = sub.from_dict(kwargs[name], prefix=f"{name}.")
        return cls(**kwargs)

    def __str__(self) -> str:
        t = ", ".join(f"({a:g}, {b:g})" for a, b in self.targets_deg)
        s = (f"{self.name}: {self.kind} on {self.plant}, start ({self.start_deg[0]:g}, "
             f"{self.start_deg[1]:g}) deg -> {t} deg, T={self.horizon_s:g} s, dt={self.dt:g} s")
        if self.kind == "adaptation":
            s += (f", field {self.field}, trials {self.n_baseline}+{self.n_field}"
                  f"+{self.n_washout}")
        return s + f", babble {self.learner.n_babble}, seed {self.seed}"


def _deep_merge(base: Mapping, over: Mapping) -> dict:
    """``base`` updated by ``over``; nested mappings merged key by key (recursively).

    A string ``field`` (CLI form) replaces the whole field table.
    """
    out = dict(base)
    for key, value in (over.items() if isinstance(over, Mapping) else ()):
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


# --------------------------------------------------------------------------- TOML I/O
def read_study_dict(path) -> dict:
    """Parse a study TOML file into a plain dict (no validation of the keys).

    Parameters
    ----------
    path : str or path-like

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the file is not valid TOML (the message names the file).
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not a valid TOML study file: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a valid TOML study file (not UTF-8 text: {exc})") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: is a directory, expected a TOML study file") from None


def load_study(path) -> Study:
    """Load and validate a study from a TOML file.

    Keys follow :meth:`Study.to_dict`; nested tables ``[weights]``,
    ``[field]`` (or ``field = "constant:2"``), ``[learner]``,
    ``[learner.lwpr]``, ``[learner.babble]``, ``[loop]``, ``[plant_options]``,
    ``[solver]``. Keys left out take
    the defaults of ``Study.default(kind, plant)``.

    Parameters
    ----------
    path : str or path-like
        The TOML file.

    Returns
    -------
    Study

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError, TypeError
        On invalid TOML or an invalid/unknown key; the message starts with
        the file name and names the dotted key.
    """
    data = read_study_dict(path)
    try:
        return Study.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{os.fspath(path)}: {exc}") from None
