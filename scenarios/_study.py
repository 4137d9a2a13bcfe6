"""Studies as data: a frozen, validated description of a reaching or adaptation study.

A :class:`Study` holds every free choice of the iLQG-LD protocol
(``experiments.md`` §8): plant and its options, start posture, targets, time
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
``learner.n_babble must be >= 1, got 0``.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from dataclasses import field as _field
from types import MappingProxyType
from typing import Any

from ilqg_ld._validation import check_choice, check_int, check_real

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "FieldSpec",
    "CostWeights",
    "LearnerSettings",
    "BabbleSettings",
    "LoopSettings",
    "Study",
    "PLANT_DEFAULTS",
    "load_study",
    "read_study_dict",
]

FIELD_KINDS = ("none", "constant", "curl", "custom")
STUDY_KINDS = ("adaptation", "reaching")
PLANTS = ("kawato", "todorov-li", "mujoco")
LEARNERS = ("lwpr",)
UPDATE_MODES = ("after_trial", "online")
TRAINING_TARGETS = ("finite_difference", "exact")
PHASES = ("baseline", "field", "washout")
FIRST_WARM_STARTS = ("null_plan", "u_init")


# --------------------------------------------------------------------------- helpers
def _empty_mapping() -> Mapping[str, Any]:
    return MappingProxyType({})


def _freeze_value(value, name: str):
    """Return an immutable, TOML/JSON-representable copy of an option value."""
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")
        return v
    if isinstance(value, Mapping):
        return _freeze_mapping(value, name)
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        seq = value.tolist() if hasattr(value, "tolist") else value
        if not isinstance(seq, (list, tuple)):  # 0-d numpy array
            return _freeze_value(seq, name)
        return tuple(_freeze_value(v, f"{name}[{i}]") for i, v in enumerate(seq))
    raise TypeError(
        f"{name} must be a bool, number, string, list or table, got {type(value).__name__}"
    )


def _freeze_mapping(value, name: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be a table (mapping), got {type(value).__name__}")
    out = {}
    for k, v in value.items():
        if not isinstance(k, str):
            raise TypeError(f"{name} keys must be strings, got {k!r}")
        out[k] = _freeze_value(v, f"{name}.{k}")
    return MappingProxyType(out)


def _thaw(value):
    """Immutable option value -> plain JSON-able Python (dict/list)."""
    if isinstance(value, Mapping):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


def _pair(value, name: str) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(f"{name} must be a pair of numbers, got {type(value).__name__}")
    if len(value) != 2:
        raise ValueError(f"{name} must be a pair of numbers, got {len(value)} entries")
    return (check_real(value[0], f"{name}[0]"), check_real(value[1], f"{name}[1]"))


def _check_keys(d, cls, prefix: str) -> None:
    if not isinstance(d, Mapping):
        where = prefix.rstrip(".") or "study"
        raise TypeError(f"{where} must be a table (mapping), got {type(d).__name__}")
    allowed = [f.name for f in dataclasses.fields(cls)]
    for key in d:
        if key not in allowed:
            hint = difflib.get_close_matches(str(key), allowed, n=1)
            extra = f" (did you mean '{prefix}{hint[0]}'?)" if hint else ""
            raise ValueError(
                f"unknown key '{prefix}{key}'{extra}; allowed keys: {', '.join(allowed)}"
            )


def _set(obj, name, value) -> None:
    object.__setattr__(obj, name, value)


# --------------------------------------------------------------------------- FieldSpec
@dataclass(frozen=True)
class FieldSpec:
    """The force field applied to the hand during the field phase.

    Parameters
    ----------
    kind : {"none", "constant", "curl", "custom"}, default="constant"
        ``"constant"``: a constant hand force ``magnitude * e_perp`` [N], with
        ``e_perp`` the unit start->target vector rotated by +90 deg (so positive
        pushes to the left of the reach direction). ``"curl"``: the viscous
        Shadmehr & Mussa-Ivaldi (1994) field ``F = magnitude * B v`` with
        ``B = arm_models.SHADMEHR_B`` [N s/m]. ``"custom"``: any
        ``arm_models.Field`` given as ``custom`` (Python only; cannot be
        written to or read from a study file).
    magnitude : float, default=2.0
        Constant field: force [N] (signed). Curl field: dimensionless
        multiplier of the Shadmehr matrix. Set to 0.0 for ``"none"``.
    custom : arm_models.Field, optional
        The field object for ``kind="custom"``; must be None otherwise.
    """

    kind: str = "constant"
    magnitude: float = 2.0
    custom: Any = None

    def __post_init__(self):
        check_choice(self.kind, "field.kind", FIELD_KINDS)
        _set(self, "magnitude", check_real(self.magnitude, "field.magnitude"))
        if self.kind == "none":
            _set(self, "magnitude", 0.0)
        if self.kind == "custom":
            if self.custom is None or not callable(self.custom):
                raise TypeError(
                    "field.custom must be a callable field(p, v, t) -> F for kind='custom'"
                )
        elif self.custom is not None:
            raise ValueError(f"field.custom is only allowed with kind='custom', got kind={self.kind!r}")

    @classmethod
    def parse(cls, text: str) -> "FieldSpec":
        """Parse the CLI form ``none``, ``constant:<N>`` or ``curl:<scale>``.

        Parameters
        ----------
        text : str
            Case-insensitive; the number after the colon is the magnitude
            (newtons for ``constant``, a multiplier for ``curl``).

        Returns
        -------
        FieldSpec

        Raises
        ------
        TypeError
            If ``text`` is not a string.
        ValueError
            If it has none of the three forms or the number is not finite.

        Examples
        --------
        >>> FieldSpec.parse("constant:-1.5")
        FieldSpec(kind='constant', magnitude=-1.5, custom=None)
        >>> FieldSpec.parse("none").kind
        'none'
        """
        expected = "expected 'none', 'constant:<newtons>' or 'curl:<scale>'"
        if not isinstance(text, str):
            raise TypeError(f"field must be a string ({expected}), got {type(text).__name__}")
        s = text.strip().lower()
        if s == "none":
            return cls(kind="none", magnitude=0.0)
        kind, sep, number = s.partition(":")
        if kind not in ("constant", "curl") or not sep:
            raise ValueError(f"field: {expected}, got {text!r}")
        try:
            magnitude = float(number)
        except ValueError:
            raise ValueError(f"field: {expected}, got {text!r} ({number!r} is not a number)") from None
        if not math.isfinite(magnitude):
            raise ValueError(f"field: magnitude must be finite, got {text!r}")
        return cls(kind=kind, magnitude=magnitude)

    def __str__(self) -> str:
        if self.kind == "none":
            return "none"
        if self.kind == "custom":
            return f"custom:{self.custom!r}"
        return f"{self.kind}:{self.magnitude:g}"

    def to_dict(self) -> dict:
        """JSON-able form; a custom field is recorded by its ``repr``."""
        d = {"kind": self.kind, "magnitude": self.magnitude}
        if self.kind == "custom":
            d["custom"] = repr(self.custom)
        return d

    @classmethod
    def from_dict(cls, d, prefix: str = "field.") -> "FieldSpec":
        """Build from a mapping ``{"kind", "magnitude"}`` or the CLI string form."""
        if isinstance(d, str):
            try:
                return cls.parse(d)
            except (TypeError, ValueError) as exc:
                raise _reprefix(exc, "field", prefix.rstrip(".")) from None
        if not isinstance(d, Mapping):
            raise TypeError(f"{prefix.rstrip('.')} must be a table {{kind, magnitude}} or a string "
                            f"like 'constant:2', got {type(d).__name__}")
        _check_keys(d, cls, prefix)
        if d.get("kind") == "custom" or "custom" in d:
            raise ValueError(f"{prefix}kind 'custom' can only be set from Python, not from a study file")
        kwargs = dict(d)
        if kwargs.get("kind") == "none":
            kwargs.setdefault("magnitude", 0.0)
        try:
            return cls(**kwargs)
        except (TypeError, ValueError) as exc:
            raise _reprefix(exc, "field.", prefix) from None


def _reprefix(exc: Exception, own: str, prefix: str) -> Exception:
    """Messages of nested classes start with their own key path (e.g. ``field.``);
    swap it for the caller's dotted prefix."""
    msg = str(exc)
    if msg.startswith(own):
        msg = msg[len(own):]
    return type(exc)(f"{prefix}{msg}")


# --------------------------------------------------------------------------- CostWeights
@dataclass(frozen=True)
class CostWeights:
    """Weights of the reaching cost (``ilqg.md`` §2).

    ``J = w_p |q_N - q*|^2 + w_v |qdot_N|^2 + w_e sum_k |u_k|^2 dt``.

    Parameters
    ----------
    w_p : float, default=1e4
        Final joint-angle error weight [1/rad^2]. Must be >= 0.
    w_v : float, default=1e2
        Final joint-velocity weight [s^2/rad^2]. Must be >= 0.
    w_e : float, default=0.1
        Effort weight on ``sum |u|^2 dt`` [1/s]. Must be >= 0.
    """

    w_p: float = 1e4
    w_v: float = 1e2
    w_e: float = 0.1

    def __post_init__(self):
        for name in ("w_p", "w_v", "w_e"):
            _set(self, name, check_real(getattr(self, name), f"weights.{name}", low=0.0))
        if self.w_p == 0.0 and self.w_v == 0.0:
            raise ValueError("weights.w_p and weights.w_v are both 0: the task has no goal")

    def to_dict(self) -> dict:
        """``{"w_p", "w_v", "w_e"}`` as floats."""
        return {"w_p": self.w_p, "w_v": self.w_v, "w_e": self.w_e}

    @classmethod
    def from_dict(cls, d, prefix: str = "weights.") -> "CostWeights":
        """Strict construction from a mapping; errors name ``<prefix><key>``."""
        _check_keys(d, cls, prefix)
        try:
            return cls(**d)
        except (TypeError, ValueError) as exc:
            raise _reprefix(exc, "weights.", prefix) from None


# --------------------------------------------------------------------------- BabbleSettings
@dataclass(frozen=True)
class BabbleSettings:
    """How motor babbling samples the unperturbed plant (``experiments.md`` §3).

    TOML table ``[learner.babble]``; the sample count and hold times are
    ``learner.n_babble`` and ``learner.babble_hold_s``.

    Parameters
    ----------
    margin_deg : float, default=25.0
        The babbling joint box is the box spanned by the start posture and the
        targets, widened by this margin on every side [deg]. Must be >= 0.
    episode_s : float, default=1.0
        Episode length [s] before a new random start posture (episodes also
        end when the arm leaves the box). Must be >= the study's ``dt``.
    u_exponent : float, default=1.0
        Commands are ``u_min + (u_max - u_min) * r**u_exponent``, r ~ U[0, 1];
        values > 1 favour low activations. Must be > 0.
    p_silent : float, default=0.0
        Probability in [0, 1) that a muscle is silent (u = u_min) in a newly
        drawn command, independently per muscle (sparse commands, as
        effort-optimal reaches use).
    clip_to_limits : bool, default=True
        Clip the babbling box to the plant's joint limits ``q_min``/``q_max``;
        False lets babbling cover task postures beyond the metadata limits.
    """

    margin_deg: float = 25.0
    episode_s: float = 1.0
    u_exponent: float = 1.0
    p_silent: float = 0.0
    clip_to_limits: bool = True

    def __post_init__(self):
        p = "learner.babble."
        _set(self, "margin_deg", check_real(self.margin_deg, p + "margin_deg", low=0.0))
        _set(self, "episode_s", check_real(self.episode_s, p + "episode_s", low=0.0,
                                           low_open=True))
        _set(self, "u_exponent", check_real(self.u_exponent, p + "u_exponent", low=0.0,
                                            low_open=True))
        _set(self, "p_silent", check_real(self.p_silent, p + "p_silent", low=0.0, high=1.0,
                                          high_open=True))
        _check_bool(self.clip_to_limits, p + "clip_to_limits")

    def to_dict(self) -> dict:
        """``{"margin_deg", "episode_s", "u_exponent", "p_silent", "clip_to_limits"}``."""
        return {"margin_deg": self.margin_deg, "episode_s": self.episode_s,
                "u_exponent": self.u_exponent, "p_silent": self.p_silent,
                "clip_to_limits": self.clip_to_limits}

    @classmethod
    def from_dict(cls, d, prefix: str = "learner.babble.") -> "BabbleSettings":
        """Strict construction from a mapping; errors name ``<prefix><key>``."""
        if isinstance(d, cls):
            return d
        _check_keys(d, cls, prefix)
        try:
            return cls(**d)
        except (TypeError, ValueError) as exc:
            raise _reprefix(exc, "learner.babble.", prefix) from None


def _check_bool(value, name: str) -> None:
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be a bool (true or false), got {type(value).__name__}")


# --------------------------------------------------------------------------- LearnerSettings
@dataclass(frozen=True)
class LearnerSettings:
    """How the internal model is learned (``experiments.md`` §2, §3, §5).

    Parameters
    ----------
    kind : {"lwpr"}, default="lwpr"
        The online learner.
    n_babble : int, default=20000
        Motor-babbling samples (one per time step ``dt``) used to build the
        initial model on the unperturbed plant. Must be >= 1.
    babble_hold_s : (float, float), default=(0.05, 0.2)
        Range [s] of the hold time of the piecewise-constant random babbling
        commands; ``0 < low <= high``.
    update_mode : {"after_trial", "online"}, default="after_trial"
        Feed a trial's executed samples to the learner after the trial, or
        during execution (the plan is fixed within a trial either way).
    target : {"finite_difference", "exact"}, default="finite_difference"
        Training target for the joint acceleration: ``(qdot_{k+1} - qdot_k) / dt``
        of the executed trajectory, or the simulator's exact qddot.
    sensor_noise : float, default=0.0
        Standard deviation of additive Gaussian noise on the training target
        [rad/s^2]. Must be >= 0.
    lwpr : mapping, default={}
        Overrides of the LWPR keyword arguments chosen by
        ``ilqg_ld.LearnedDynamics`` (e.g. ``init_D``, ``w_gen``); the values
        actually used are reported in the results' ``config``.
    babble : BabbleSettings
        Babbling box, episode length and command distribution
        (TOML table ``[learner.babble]``).
    """

    kind: str = "lwpr"
    n_babble: int = 20000
    babble_hold_s: tuple[float, float] = (0.05, 0.2)
    update_mode: str = "after_trial"
    target: str = "finite_difference"
    sensor_noise: float = 0.0
    lwpr: Mapping[str, Any] = _field(default_factory=_empty_mapping)
    babble: BabbleSettings = _field(default_factory=BabbleSettings)

    def __post_init__(self):
        check_choice(self.kind, "learner.kind", LEARNERS)
        _set(self, "n_babble", check_int(self.n_babble, "learner.n_babble", low=1))
        lo, hi = _pair(self.babble_hold_s, "learner.babble_hold_s")
        if not 0.0 < lo <= hi:
            raise ValueError(
                f"learner.babble_hold_s must satisfy 0 < low <= high [s], got ({lo}, {hi})"
            )
        _set(self, "babble_hold_s", (lo, hi))
        check_choice(self.update_mode, "learner.update_mode", UPDATE_MODES)
        check_choice(self.target, "learner.target", TRAINING_TARGETS)
        _set(self, "sensor_noise", check_real(self.sensor_noise, "learner.sensor_noise", low=0.0))
        _set(self, "lwpr", _freeze_mapping(self.lwpr, "learner.lwpr"))
        if not isinstance(self.babble, BabbleSettings):
            raise TypeError(f"learner.babble must be a BabbleSettings, got "
                            f"{type(self.babble).__name__} (use LearnerSettings.from_dict for "
                            f"plain mappings)")

    def to_dict(self) -> dict:
        """JSON-able form (lists for tuples, plain dicts for ``lwpr`` and ``babble``)."""
        return {
            "kind": self.kind,
            "n_babble": self.n_babble,
            "babble_hold_s": list(self.babble_hold_s),
            "update_mode": self.update_mode,
            "target": self.target,
            "sensor_noise": self.sensor_noise,
            "lwpr": _thaw(self.lwpr),
            "babble": self.babble.to_dict(),
        }

    @classmethod
    def from_dict(cls, d, prefix: str = "learner.") -> "LearnerSettings":
        """Strict construction from a mapping; errors name ``<prefix><key>``.

        Parameters
        ----------
        d : mapping
            Keys as in :meth:`to_dict`; ``babble`` may be a mapping (built with
            :meth:`BabbleSettings.from_dict`) or a BabbleSettings.
        prefix : str, default="learner."
            Dotted path of this table in error messages.
        """
        _check_keys(d, cls, prefix)
        kwargs = dict(d)
        if "babble" in kwargs:
            kwargs["babble"] = BabbleSettings.from_dict(kwargs["babble"], prefix=f"{prefix}babble.")
        try:
            return cls(**kwargs)
        except (TypeError, ValueError) as exc:
            raise _reprefix(exc, "learner.", prefix) from None


# --------------------------------------------------------------------------- LoopSettings
@dataclass(frozen=True)
class LoopSettings:
    """Settings of the iLQG-LD trial loop (TOML table ``[loop]``).

    Package choices, not from the papers; used by ``run_adaptation`` and by
    the practice trials of ``run_reaching``, and recorded in the results'
    ``config["loop"]``.

    Parameters
    ----------
    passes : int, default=8
        Times a trial's executed samples are fed to the learner (>= 1); LWPR's
        fields hold thousands of babbling samples and would otherwise follow
        the plant only over dozens of trials.
    warm_max_iter : int, default=20
        Iteration limit of warm-started replans (>= 1); the cold first plan
        and the analytic references use ``study.solver``.
    trust_weight : float, default=300.0
        Weight of the trust-region term ``trust_weight * dt * |u - u_prev|^2``
        added to warm-started replans (``ilqg_ld._trial.ProximalCost``) [1/s];
        0 disables it. Must be >= 0.
    first_warm_start : {"null_plan", "u_init"}, default="null_plan"
        Trial 1 starts from the analytic null-field plan's controls and is
        treated like a warm replan (``"null_plan"``), or cold from
        ``u_init`` with ``study.solver`` (``"u_init"``).
    warm_alphas : tuple of float or None, default=(1.0, 0.3, 0.1, 0.01)
        Line-search step sizes of warm-started replans, each in (0, 1]; None
        keeps ``study.solver``'s. In TOML (which has no null) write
        ``warm_alphas = "solver"`` for None; ``to_dict`` writes it that way too.
    """

    passes: int = 8
    warm_max_iter: int = 20
    trust_weight: float = 300.0
    first_warm_start: str = "null_plan"
    warm_alphas: tuple[float, ...] | None = (1.0, 0.3, 0.1, 0.01)

    def __post_init__(self):
        _set(self, "passes", check_int(self.passes, "loop.passes", low=1))
        _set(self, "warm_max_iter", check_int(self.warm_max_iter, "loop.warm_max_iter", low=1))
        _set(self, "trust_weight", check_real(self.trust_weight, "loop.trust_weight", low=0.0))
        check_choice(self.first_warm_start, "loop.first_warm_start", FIRST_WARM_STARTS)
        _set(self, "warm_alphas", _alphas(self.warm_alphas, "loop.warm_alphas"))

    def to_dict(self) -> dict:
        """JSON/TOML-able form; ``warm_alphas`` None is written as ``"solver"``."""
        return {"passes": self.passes, "warm_max_iter": self.warm_max_iter,
                "trust_weight": self.trust_weight, "first_warm_start": self.first_warm_start,
                "warm_alphas": "solver" if self.warm_alphas is None else list(self.warm_alphas)}

    @classmethod
    def from_dict(cls, d, prefix: str = "loop.") -> "LoopSettings":
        """Strict construction from a mapping; errors name ``<prefix><key>``."""
        _check_keys(d, cls, prefix)
        try:
            return cls(**d)
        except (TypeError, ValueError) as exc:
            raise _reprefix(exc, "loop.", prefix) from None


def _alphas(value, name: str) -> tuple[float, ...] | None:
    expected = 'a non-empty list of step sizes in (0, 1], or "solver" (keep study.solver\'s)'
    if value is None or (isinstance(value, str) and value == "solver"):
        return None
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__"):
        raise TypeError(f"{name} must be {expected}, got {value!r}")
    if len(value) == 0:
        raise ValueError(f"{name} must be {expected}, got an empty list")
    return tuple(check_real(a, f"{name}[{i}]", low=0.0, high=1.0, low_open=True)
                 for i, a in enumerate(value))


# --------------------------------------------------------------------------- Study
# Per-plant adjustments of the defaults, applied by Study.default() and by
# Study.from_dict()/load_study() for keys a study file leaves out. Values are
# partial study dicts (nested like the TOML file). Filled in by the iLQG-LD
# core after tuning; an empty table means the class defaults are used.
PLANT_DEFAULTS: dict[str, dict[str, Any]] = {
    "kawato": {"weights": {"w_p": 1000.0, "w_v": 1.0, "w_e": 1.0}},  # iLQG-LD core tuning: README "ld"
    "todorov-li": {},
    "mujoco": {},
}

# Per-kind adjustments applied by Study.default() before PLANT_DEFAULTS: reaching
# studies compare planners on the unperturbed plant (run_reaching uses no field).
KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "adaptation": {},
    "reaching": {"field": {"kind": "none", "magnitude": 0.0}},
}

_NESTED = {"weights": CostWeights, "field": FieldSpec, "learner": LearnerSettings,
           "loop": LoopSettings}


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
    learner : LearnerSettings
        Learner, babbling and update settings.
    loop : LoopSettings
        Learning passes, warm-start and trust-region settings of the trial loop.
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
    learner: LearnerSettings = _field(default_factory=LearnerSettings)
    loop: LoopSettings = _field(default_factory=LoopSettings)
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
            from ilqg_ld._options import SolverOptions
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
