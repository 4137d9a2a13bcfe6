"""The nested tables of a :class:`scenarios.Study`: field, cost weights, learner
(with its babbling table) and trial loop, plus the strict-mapping helpers they share.

Each table is a frozen dataclass validated on construction; ``from_dict`` is
strict (unknown keys are rejected with a hint) and every error names the
dotted study key, e.g. ``learner.babble.p_silent must be < 1.0, got 1.0``.
The public names are re-exported by ``scenarios._study`` and ``scenarios``.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from dataclasses import field as _field
from types import MappingProxyType
from typing import Any, ClassVar

from ilqg_ld.validation import check_choice, check_int, check_real

__all__ = ["FieldSpec", "CostWeights", "BabbleSettings", "LearnerSettings", "LwprSettings",
           "TwoRateLwprSettings", "PriorLwprSettings", "GpLwprSettings", "LoopSettings",
           "LwrSettings", "KnnSettings", "RbfSettings", "RfwrSettings", "BlwrSettings",
           "CmacSettings", "TwoRateSettings"]

FIELD_KINDS = ("none", "constant", "curl", "custom")
LEARNERS = ("lwpr", "two-rate-lwpr", "prior-lwpr", "gp-lwpr")
GP_KEYS = {"max_points": 2, "n_fit": 2, "n_hyper": 2, "n_restarts": 1, "max_iter": 1}  # key -> lowest value
FAST_INPUTS = ("auto", "all", "q", "q_qdot", "hand_state")
UPDATE_MODES = ("after_trial", "online")
TRAINING_TARGETS = ("finite_difference", "exact")
FIRST_WARM_STARTS = ("null_plan", "u_init")
#: what the babbling box spans (``learner.babble.region``)
BABBLE_REGIONS = ("postures", "plan")
PLANNING_DERIVATIVES = ("learned", "plant")
LEARNER_SEES = ("executed", "command")
LINE_SEARCHES = ("parallel", "serial")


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


def _check_keys(d, cls, prefix: str, allowed=None) -> None:
    """Reject a non-mapping ``d`` and keys that are not fields of ``cls`` (or in ``allowed``)."""
    if not isinstance(d, Mapping):
        where = prefix.rstrip(".") or "study"
        raise TypeError(f"{where} must be a table (mapping), got {type(d).__name__}")
    if allowed is None:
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


def _strict(cls, d, own: str, prefix: str):
    """``cls(**d)`` after checking the keys; errors name ``<prefix><key>`` (the class's
    own messages name ``<own><key>``)."""
    _check_keys(d, cls, prefix)
    try:
        return cls(**d)
    except (TypeError, ValueError) as exc:
        raise _reprefix(exc, own, prefix) from None


# --------------------------------------------------------------------------- CostWeights
@dataclass(frozen=True)
class CostWeights:
    """Weights of the reaching cost (Mitrovic, Klanke, Osu, Kawato & Vijayakumar 2010, SI).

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
        return _strict(cls, d, "weights.", prefix)


# --------------------------------------------------------------------------- BabbleSettings
@dataclass(frozen=True)
class BabbleSettings:
    """How motor babbling samples the unperturbed plant (project choices, not from the papers).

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
    u_exponent : float, default=2.0
        Commands are ``u_min + (u_max - u_min) * r**u_exponent``, r ~ U[0, 1];
        values > 1 favour low activations (as effort-optimal reaches use). Must
        be > 0.
    p_silent : float, default=0.5
        Probability in [0, 1) that a muscle is silent (u = u_min) in a newly
        drawn command, independently per muscle (sparse commands, as
        effort-optimal reaches use).
    clip_to_limits : bool, default=True
        Clip the babbling box to the plant's joint limits ``q_min``/``q_max``;
        False lets babbling cover task postures beyond the metadata limits.
    n_parallel : int, default=50
        Babbling arms run side by side, their samples streamed interleaved in
        time order (``scenarios._babble.babble``); 1 records one episode after
        another. Interleaving keeps LWPR (with forgetting) from fitting each
        episode's narrow burst of data. Must be >= 1.
    region : {"postures", "plan"}, default="postures"
        What the box spans before the margin: ``"postures"`` the start posture and
        the targets; ``"plan"`` also every knot of the analytic null-field plan of
        each target (its joint range), so that babbling covers where the planner
        goes even when that leaves the start-target box (a sagittal arm under
        gravity). With ``clip_to_limits`` the box is clipped to the joint limits
        but never inside the plan's own range (a plan may press into a soft limit).
    """

    margin_deg: float = 25.0
    episode_s: float = 1.0
    u_exponent: float = 2.0
    p_silent: float = 0.5
    clip_to_limits: bool = True
    n_parallel: int = 50
    region: str = "postures"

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
        _set(self, "n_parallel", check_int(self.n_parallel, p + "n_parallel", low=1))
        check_choice(self.region, p + "region", BABBLE_REGIONS)

    def to_dict(self) -> dict:
        """``{"margin_deg", "episode_s", "u_exponent", "p_silent", "clip_to_limits",
        "n_parallel", "region"}``."""
        return {"margin_deg": self.margin_deg, "episode_s": self.episode_s,
                "u_exponent": self.u_exponent, "p_silent": self.p_silent,
                "clip_to_limits": self.clip_to_limits, "n_parallel": self.n_parallel,
                "region": self.region}

    @classmethod
    def from_dict(cls, d, prefix: str = "learner.babble.") -> "BabbleSettings":
        """Strict construction from a mapping; errors name ``<prefix><key>``."""
        if isinstance(d, cls):
            return d
        return _strict(cls, d, "learner.babble.", prefix)


def _check_bool(value, name: str) -> None:
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be a bool (true or false), got {type(value).__name__}")


# --------------------------------------------------------------------------- learner settings
#: the kind-specific keys of a ``[learner]`` table and the value each kind that does not
#: use the key writes (``to_dict``) and accepts (``from_dict``) for it
KIND_KEYS: dict[str, Any] = {"lwpr": {}, "fast_lwpr": {}, "gp": {}, "fast_inputs": "auto"}


@dataclass(frozen=True)
class LearnerSettings:
    """How the internal model is learned (iLQG-LD, Mitrovic, Klanke & Vijayakumar 2010;
    the papers give no learner settings, so these are project choices): the settings
    every learner kind shares, and the base of one frozen class per kind.

    ``learner.kind`` picks the class: :class:`LwprSettings` (``"lwpr"``),
    :class:`TwoRateLwprSettings` (``"two-rate-lwpr"``), :class:`PriorLwprSettings`
    (``"prior-lwpr"``) or :class:`GpLwprSettings` (``"gp-lwpr"``, the default).
    Each class has only the keys its kind uses, so an invalid combination (e.g.
    a ``gp`` table with kind ``"lwpr"``) cannot be built. Build them directly or
    with :meth:`LearnerSettings.from_dict`, which reads the TOML/dict form (the
    same for every kind: ``to_dict`` writes every key, the unused ones as
    ``{}`` / ``"auto"``, and ``from_dict`` accepts those) and names the key of a
    combination the kind does not allow.

    The kinds: ``"gp-lwpr"``: an ``ilqg_ld.TwoRateLearner`` whose slow model is
    an ``ilqg_ld.GaussianProcess`` fitted to the babbling data (smooth, with
    derivatives close to the arm's along the reach), then frozen,
    plus a fast LWPR (with forgetting) that learns the residual of every
    executed sample (the force field); its plans need no trust region
    (``loop.trust_weight = 0``). ``"two-rate-lwpr"``: the same with a slow LWPR
    learned from babbling -- the papers' LWPR-only iLQG-LD, whose derivatives
    are far less accurate along the reach (see the design notes); use it with ``loop.trust_weight = 300``
    (``studies/lwpr_adaptation.toml``). ``"lwpr"``: one LWPR model learns the
    babbling data and every executed sample (it degrades the babbled Jacobian
    along the repeated path; also with ``trust_weight = 300``).
    ``"prior-lwpr"``: the *known-arm* case, no babbling: the slow model is
    ``arm_models.PlantPrior`` (the plant's own unperturbed accelerations) and
    the fast LWPR learns only the perturbation (``studies/prior_adaptation.toml``).

    Parameters
    ----------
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
    babble : BabbleSettings
        Babbling box, episode length and command distribution
        (TOML table ``[learner.babble]``).

    Attributes
    ----------
    kind : str
        The learner kind of the class (a class attribute, not a field).
    two_rate : bool
        Whether the learner is an ``ilqg_ld.TwoRateLearner`` (slow + fast model).
    """

    kind: ClassVar[str] = ""
    two_rate: ClassVar[bool] = False
    n_babble: int = 20000
    babble_hold_s: tuple[float, float] = (0.05, 0.2)
    update_mode: str = "after_trial"
    target: str = "finite_difference"
    sensor_noise: float = 0.0
    babble: BabbleSettings = _field(default_factory=BabbleSettings)

    def __post_init__(self):
        if not self.kind:
            raise TypeError("LearnerSettings is the base of the per-kind learner settings: build "
                            "LwprSettings, TwoRateLwprSettings, PriorLwprSettings or "
                            "GpLwprSettings, or LearnerSettings.from_dict({'kind': ...})")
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
        for key in ("lwpr", "fast_lwpr", "gp"):
            if hasattr(self, key):
                _set(self, key, _freeze_mapping(getattr(self, key), f"learner.{key}"))
        for key, value in getattr(self, "gp", {}).items():
            if key not in GP_KEYS:
                raise ValueError(f"unknown key 'learner.gp.{key}' (expected one of "
                                 f"{sorted(GP_KEYS)})")
            check_int(value, f"learner.gp.{key}", low=GP_KEYS[key])
        if hasattr(self, "fast_inputs"):
            check_choice(self.fast_inputs, "learner.fast_inputs", FAST_INPUTS)
        if not isinstance(self.babble, BabbleSettings):
            raise TypeError(f"learner.babble must be a BabbleSettings, got "
                            f"{type(self.babble).__name__} (use LearnerSettings.from_dict for "
                            f"plain mappings)")

    def to_dict(self) -> dict:
        """JSON-able form, the same keys for every kind (lists for tuples, plain dicts
        for ``lwpr``, ``fast_lwpr``, ``gp``, ``babble``; a key the kind does not use is
        written as in :data:`KIND_KEYS`)."""
        return {
            "kind": self.kind,
            "n_babble": self.n_babble,
            "babble_hold_s": list(self.babble_hold_s),
            "update_mode": self.update_mode,
            "target": self.target,
            "sensor_noise": self.sensor_noise,
            **{key: _thaw(getattr(self, key, unused)) for key, unused in KIND_KEYS.items()},
            "babble": self.babble.to_dict(),
        }

    @classmethod
    def from_dict(cls, d, prefix: str = "learner.") -> "LearnerSettings":
        """Strict construction from a mapping; errors name ``<prefix><key>``.

        Parameters
        ----------
        d : mapping
            Keys as in :meth:`to_dict`; ``kind`` (default: the class's own, or
            ``"gp-lwpr"`` on ``LearnerSettings``) picks the class. A key the kind
            does not use must have its unused value (:data:`KIND_KEYS`);
            ``babble`` may be a mapping (built with :meth:`BabbleSettings.from_dict`)
            or a BabbleSettings.
        prefix : str, default="learner."
            Dotted path of this table in error messages.

        Returns
        -------
        LearnerSettings
            An instance of the kind's class.
        """
        names = [f.name for f in dataclasses.fields(cls) if f.name != "babble"]
        allowed = ["kind", *names, *(k for k in KIND_KEYS if k not in names), "babble"]
        target = LEARNER_CLASSES.get(d.get("kind", cls.kind or DEFAULT_LEARNER)) \
            if isinstance(d, Mapping) else None
        if isinstance(target, type) and issubclass(target, cls):  # keys of the kind's own class
            allowed[-1:-1] = [f.name for f in dataclasses.fields(target)
                              if f.name not in allowed]
        _check_keys(d, cls, prefix, allowed=allowed)
        kwargs = dict(d)
        kind = kwargs.pop("kind", cls.kind or DEFAULT_LEARNER)
        try:
            check_choice(kind, "learner.kind", LEARNERS)
            sub = LEARNER_CLASSES[kind]
            if cls is not LearnerSettings and sub is not cls:
                raise ValueError(f"learner.kind must be {cls.kind!r} for {cls.__name__}, "
                                 f"got {kind!r}")
            own = {f.name for f in dataclasses.fields(sub)}
            for key in [k for k in kwargs if k in KIND_KEYS and k not in own]:
                _check_unused(kind, key, kwargs.pop(key))
        except (TypeError, ValueError) as exc:
            raise _reprefix(exc, "learner.", prefix) from None
        if "babble" in kwargs:
            kwargs["babble"] = BabbleSettings.from_dict(kwargs["babble"], prefix=f"{prefix}babble.")
        try:
            return sub(**kwargs)
        except (TypeError, ValueError) as exc:
            raise _reprefix(exc, "learner.", prefix) from None


_UNUSED_REASON = {
    ("lwpr", "fast_lwpr"): "is only used with kind='two-rate-lwpr', 'prior-lwpr' or 'gp-lwpr'",
    ("lwpr", "fast_inputs"): "must be 'auto' or 'all' for kind='lwpr' (no fast model)",
    ("prior-lwpr", "lwpr"): ("is not used with kind='prior-lwpr' (its slow model is the plant's "
                             "own; use learner.fast_lwpr)"),
    ("gp-lwpr", "lwpr"): ("is not used with kind='gp-lwpr' (its slow model is a "
                          "GaussianProcess: use learner.gp; the fast model: learner.fast_lwpr)"),
}


def _check_unused(kind: str, key: str, value) -> None:
    """Accept ``value`` for a key ``kind`` does not use only if it is the unused value
    (an empty table; ``fast_inputs`` ``"auto"`` or ``"all"``)."""
    name = f"learner.{key}"
    if key == "fast_inputs":
        check_choice(value, name, FAST_INPUTS)
        if value in ("auto", "all"):
            return
        got = repr(value)
    else:
        value = _freeze_mapping(value, name)
        if not value:
            return
        got = f"keys {sorted(value)}"
    reason = _UNUSED_REASON.get((kind, key), "is only used with kind='gp-lwpr'")
    raise ValueError(f"{name} {reason}, got kind={kind!r} and {key} {got}")


@dataclass(frozen=True)
class LwprSettings(LearnerSettings):
    """``learner.kind = "lwpr"``: one ``ilqg_ld.LWPR`` learns the babbling data and
    every executed sample (see :class:`LearnerSettings` for the shared keys).

    Parameters
    ----------
    lwpr : mapping, default={}
        Overrides of the LWPR keyword arguments of
        ``ilqg_ld._learned.default_lwpr_options`` (e.g. ``init_D``, ``w_gen``).
        The values actually used are reported in the results' ``config["model"]``.
    n_babble, babble_hold_s, update_mode, target, sensor_noise, babble
        The settings every kind shares (see :class:`LearnerSettings`).
    """

    kind: ClassVar[str] = "lwpr"
    lwpr: Mapping[str, Any] = _field(default_factory=_empty_mapping)


@dataclass(frozen=True)
class _TwoRateSettings(LearnerSettings):
    """The keys of the two-rate kinds' fast LWPR (documented on :class:`TwoRateLwprSettings`).

    Parameters
    ----------
    fast_lwpr, fast_inputs
        The fast model's LWPR overrides and inputs.
    n_babble, babble_hold_s, update_mode, target, sensor_noise, babble
        The settings every kind shares (see :class:`LearnerSettings`).
    """

    two_rate: ClassVar[bool] = True
    fast_lwpr: Mapping[str, Any] = _field(default_factory=_empty_mapping)
    fast_inputs: str = "auto"


@dataclass(frozen=True)
class TwoRateLwprSettings(_TwoRateSettings):
    """``learner.kind = "two-rate-lwpr"``: an ``ilqg_ld.TwoRateLearner`` of a slow
    LWPR learned from babbling and a fast LWPR learning every executed sample.

    Parameters
    ----------
    n_babble, babble_hold_s, update_mode, target, sensor_noise, babble
        The settings every kind shares (see :class:`LearnerSettings`).
    lwpr : mapping, default={}
        Overrides of ``ilqg_ld._learned.default_lwpr_options`` for the slow model.
    fast_lwpr : mapping, default={}
        Overrides of ``ilqg_ld._learned.default_fast_lwpr_options`` for the fast
        model (for a subset of inputs, vectors such as ``init_D`` are given for
        all inputs and sliced).
    fast_inputs : {"auto", "all", "q", "q_qdot", "hand_state"}, default="auto"
        What the fast model sees. A joint-space model of the residual
        acceleration on a subset of the learner inputs (``ilqg_ld.InputSubset``):
        all of (q, qdot, u|a), the joint angles only (a constant hand field's
        torque J(q)^T F depends on q alone) or angles and velocities (also
        velocity fields such as curl fields). Or ``"hand_state"``: a model of the
        hand force F(p, pdot) of the hand's position and velocity, carried into
        the joints by the arm's M(q)^-1 J(q)^T (``ilqg_ld.MappedLearner`` with
        ``arm_models.HandForceMap``; LWPR options from
        ``arm_models.default_hand_force_lwpr_options``, per-input vectors of
        ``fast_lwpr`` then given for the four hand features). ``"auto"``: ``"all"``.
    """

    kind: ClassVar[str] = "two-rate-lwpr"
    lwpr: Mapping[str, Any] = _field(default_factory=_empty_mapping)


@dataclass(frozen=True)
class PriorLwprSettings(_TwoRateSettings):
    """``learner.kind = "prior-lwpr"``: the known arm, no babbling; the slow model is
    ``arm_models.PlantPrior`` and a fast LWPR learns only the perturbation.

    Parameters
    ----------
    fast_lwpr, fast_inputs
        The fast model's settings, as for :class:`TwoRateLwprSettings` except that
        ``fast_inputs = "auto"`` is ``"hand_state"``, whatever the field: a force
        field is a force on the hand, a function of the limb's state.
    n_babble, babble_hold_s, update_mode, target, sensor_noise, babble
        The settings every kind shares (see :class:`LearnerSettings`).
    """

    kind: ClassVar[str] = "prior-lwpr"


@dataclass(frozen=True)
class GpLwprSettings(_TwoRateSettings):
    """``learner.kind = "gp-lwpr"`` (the default): a slow ``ilqg_ld.GaussianProcess``
    fitted to babbling, then frozen, and a fast LWPR learning every executed sample.

    Parameters
    ----------
    gp : mapping, default={}
        Overrides of the ``ilqg_ld.GaussianProcess`` settings (``max_points``,
        ``n_fit``, ``n_hyper``, ``n_restarts``, ``max_iter``; integers); its
        seed is the study's.
    fast_lwpr, fast_inputs
        As for :class:`PriorLwprSettings` (the same fast model and ``"auto"`` inputs).
    n_babble, babble_hold_s, update_mode, target, sensor_noise, babble
        The keys of every kind (:class:`LearnerSettings`).
    """

    kind: ClassVar[str] = "gp-lwpr"
    gp: Mapping[str, Any] = _field(default_factory=_empty_mapping)


DEFAULT_LEARNER = "gp-lwpr"
#: learner.kind -> its settings class
LEARNER_CLASSES: dict[str, type[LearnerSettings]] = {
    c.kind: c for c in (LwprSettings, TwoRateLwprSettings, PriorLwprSettings, GpLwprSettings)
}


# ------------------------------------------------- the locally weighted family (issue 17)
#: learner kinds that are one learner of ``ilqg_ld.learners.LEARNER_KINDS`` (alone)
FAMILY_KINDS = ("lwr", "knn", "rbf", "rfwr", "blwr", "cmac")
#: the two-rate kind whose slow and fast parts each name a registered learner kind
TWO_RATE_KIND = "two-rate"


def _check_learner_table(kind, options, name: str, kind_name: str) -> None:
    """Refuse a learner ``kind`` this version lacks, or ``options`` that are not keyword
    arguments of its class (errors name ``<name>.<key>`` / ``kind_name``)."""
    import inspect

    from ilqg_ld.learners import learner_class

    try:
        cls = learner_class(kind)
    except ValueError as exc:
        raise ValueError(f"{kind_name}: {exc}") from None
    params = [p for p in inspect.signature(cls.__init__).parameters
              if p not in ("self", "n_in", "n_out")]
    for key in options:
        if key not in params:
            hint = difflib.get_close_matches(str(key), params, n=1)
            extra = f" (did you mean '{name}.{hint[0]}'?)" if hint else ""
            raise ValueError(f"{name}.{key} is not an option of ilqg_ld.{cls.__name__}{extra}; "
                             f"allowed keys: {', '.join(params)}")


@dataclass(frozen=True)
class _FamilySettings(LearnerSettings):
    """One learner of the locally weighted family learns the babbling data and every
    executed sample (``learner.kind`` = ``"lwr"``, ``"knn"``, ``"rbf"``, ``"rfwr"``,
    ``"blwr"`` or ``"cmac"``).

    Parameters
    ----------
    options : mapping, default={}
        Keyword arguments of the learner's class (``ilqg_ld.LWR``,
        ``ilqg_ld.KNNRegressor``, ``ilqg_ld.RBFNetwork``, ...), TOML table
        ``[learner.options]``; unknown keys are refused with their name.
        ``x_scale`` defaults to the plant's input ranges (the ``norm_in`` of
        ``ilqg_ld.default_lwpr_options``) and ``seed`` to the study's.
    n_babble, babble_hold_s, update_mode, target, sensor_noise, babble
        The settings every kind shares (see :class:`LearnerSettings`).
    """

    options: Mapping[str, Any] = _field(default_factory=_empty_mapping)

    def __post_init__(self):
        super().__post_init__()
        _set(self, "options", _freeze_mapping(self.options, "learner.options"))
        _check_learner_table(self.kind, self.options, "learner.options", "learner.kind")

    def to_dict(self) -> dict:
        """JSON-able form: :meth:`LearnerSettings.to_dict` plus ``options``."""
        d = super().to_dict()
        babble = d.pop("babble")
        return {**d, "options": _thaw(self.options), "babble": babble}


def _family_class(kind: str, cls_name: str, learner: str):
    doc = (f"``learner.kind = \"{kind}\"``: one ``ilqg_ld.{learner}`` learns the babbling "
           f"data and every executed sample.\n\n    Parameters\n    ----------\n"
           f"    options : mapping, default={{}}\n        Keyword arguments of "
           f"``ilqg_ld.{learner}`` (TOML table ``[learner.options]``).\n"
           f"    n_babble, babble_hold_s, update_mode, target, sensor_noise, babble\n"
           f"        The settings every kind shares (see :class:`LearnerSettings`).\n")
    cls = type(cls_name, (_FamilySettings,), {"__doc__": doc, "kind": kind,
                                              "__module__": __name__,
                                              "__annotations__": {}})
    cls.__qualname__ = cls_name
    return dataclass(frozen=True)(cls)


LwrSettings = _family_class("lwr", "LwrSettings", "LWR")
KnnSettings = _family_class("knn", "KnnSettings", "KNNRegressor")
RbfSettings = _family_class("rbf", "RbfSettings", "RBFNetwork")
RfwrSettings = _family_class("rfwr", "RfwrSettings", "RFWR")
BlwrSettings = _family_class("blwr", "BlwrSettings", "BayesianLWR")
CmacSettings = _family_class("cmac", "CmacSettings", "CMAC")


def _part_table(value, name: str) -> Mapping[str, Any]:
    table = _freeze_mapping(value, name)
    if "kind" not in table:
        raise ValueError(f"{name}.kind is required (a learner kind such as 'lwr', 'lwpr' or "
                         f"'gp')")
    options = {k: v for k, v in table.items() if k != "kind"}
    _check_learner_table(table["kind"], options, name, f"{name}.kind")
    return table


def _lwpr_part():
    return MappingProxyType({"kind": "lwpr"})


@dataclass(frozen=True)
class TwoRateSettings(LearnerSettings):
    """``learner.kind = "two-rate"``: an ``ilqg_ld.TwoRateLearner`` whose slow and fast
    models are any registered learners (``ilqg_ld.learners.LEARNER_KINDS``): the slow
    model learns the babbling data and is then consolidated, the fast one learns
    the residual of every executed sample.

    Parameters
    ----------
    slow : mapping, default={"kind": "lwpr"}
        TOML table ``[learner.slow]``: ``kind`` (``"lwpr"``, ``"gp"``, ``"lwr"``,
        ``"knn"``, ``"rbf"``, ...) and that class's keyword arguments. For
        ``"lwpr"`` they override ``ilqg_ld.default_lwpr_options``.
    fast : mapping, default={"kind": "lwpr"}
        TOML table ``[learner.fast]``, as ``slow``; for ``"lwpr"`` the options
        override ``ilqg_ld.default_fast_lwpr_options``. Per-input vectors are
        given for all inputs and sliced to ``fast_inputs``.
    fast_inputs : {"auto", "all", "q", "q_qdot"}, default="auto"
        As for :class:`TwoRateLwprSettings` (``"auto"``: ``"all"``; ``"hand_state"``
        is refused: it is for LWPR fast models).
    n_babble, babble_hold_s, update_mode, target, sensor_noise, babble
        The settings every kind shares (see :class:`LearnerSettings`).
    """

    kind: ClassVar[str] = TWO_RATE_KIND
    two_rate: ClassVar[bool] = True
    slow: Mapping[str, Any] = _field(default_factory=_lwpr_part)
    fast: Mapping[str, Any] = _field(default_factory=_lwpr_part)
    fast_inputs: str = "auto"

    def __post_init__(self):
        super().__post_init__()
        if self.fast_inputs == "hand_state":
            raise ValueError("learner.fast_inputs = 'hand_state' is available for the LWPR "
                             "fast models (kinds 'two-rate-lwpr', 'prior-lwpr', 'gp-lwpr'); "
                             f"for kind {self.kind!r} expected one of 'auto', 'all', 'q', "
                             "'q_qdot'")
        for key in ("slow", "fast"):
            _set(self, key, _part_table(getattr(self, key), f"learner.{key}"))

    def to_dict(self) -> dict:
        """JSON-able form: :meth:`LearnerSettings.to_dict` plus ``slow`` and ``fast``."""
        d = super().to_dict()
        babble = d.pop("babble")
        return {**d, "slow": _thaw(self.slow), "fast": _thaw(self.fast), "babble": babble}


LEARNERS = (*LEARNERS, *FAMILY_KINDS, TWO_RATE_KIND)
LEARNER_CLASSES.update({c.kind: c for c in (LwrSettings, KnnSettings, RbfSettings, RfwrSettings,
                                            BlwrSettings, CmacSettings, TwoRateSettings)})
for _kind in (*FAMILY_KINDS, TWO_RATE_KIND):
    _UNUSED_REASON[(_kind, "lwpr")] = (f"is not used with kind={_kind!r} (use "
                                       + ("learner.slow / learner.fast" if _kind == TWO_RATE_KIND
                                          else "learner.options") + ")")
    _UNUSED_REASON[(_kind, "fast_lwpr")] = (f"is not used with kind={_kind!r} (use "
                                            + ("learner.fast" if _kind == TWO_RATE_KIND
                                               else "learner.options") + ")")
    _UNUSED_REASON[(_kind, "gp")] = f"is not used with kind={_kind!r}"
    _UNUSED_REASON[(_kind, "fast_inputs")] = (f"must be 'auto' or 'all' for kind={_kind!r} "
                                              f"(no fast model)")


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
    trust_weight : float, default=0.0
        Weight of the trust-region term ``trust_weight * dt * |u - u_prev|^2``
        added to warm-started replans (``scenarios._trial.ProximalCost``) [1/s];
        0 disables it. Must be >= 0. Off for learners with accurate
        derivatives (``gp-lwpr``, ``prior-lwpr``); the LWPR base models need
        about 300, or the plans exploit their derivative errors and drift.
    first_warm_start : {"u_init", "null_plan"}, default="u_init"
        The first exploratory reach and trial 1 plan cold on the learned model
        from ``u_init`` with ``study.solver`` (``"u_init"``: the planner needs no
        analytic model), or start from the analytic null-field plan's controls
        and are treated like warm replans (``"null_plan"``).
    warm_alphas : tuple of float or None, default=(1.0, 0.3, 0.1, 0.01)
        Line-search step sizes of warm-started replans, each in (0, 1]; None
        keeps ``study.solver``'s. In TOML (which has no null) write
        ``warm_alphas = "solver"`` for None; ``to_dict`` writes it that way too.
    warm_line_search : {"serial", "parallel"}, default="serial"
        Line search of warm-started replans (``ilqg_ld.SolverOptions.line_search``):
        ``"serial"`` accepts the first step size that passes the reduction test,
        ``"parallel"`` rolls all of them out (in parallel threads) and takes the
        best. Near the loop's fixed point the full step is both accepted and best,
        so on the default study both give the same plans and serial is cheaper.
    warm_tol_fun : float, default=1e-6
        ``tol_fun`` of warm-started replans: stop after an accepted step that
        lowers the cost by less than this (cost units). Near the adapted plan
        the cost is flat -- plans millimetres apart differ by a fraction of a
        per cent -- so the tolerance must be far below the cost differences the
        claims compare, or the plans stop short of the model's optimum. Must
        be >= 0.
    explore_trials : int, default=40
        Exploratory reaches after babbling, before the first trial (per target
        in reaching studies): plan on the learned model (warm-started and held
        near the previous plan like a replan), execute on the unperturbed plant
        with smooth random command offsets, learn the samples (the fast model
        of the two-rate kinds). They show the model the neighbourhood of the
        task's path, which babbling covers only coarsely. Not recorded as
        trials. Must be >= 0 (0: none).
    explore_noise : float, default=0.15
        Standard deviation of the command offsets (command units), drawn per
        muscle and held for ``explore_hold_s``. Must be >= 0.
    explore_hold_s : float, default=0.1
        Hold time of each offset [s]. Must be > 0.
    derivatives : {"learned", "plant"}, default="learned"
        Where the planner's linearisation (A, B) on the learned model comes
        from. ``"learned"`` is iLQG-LD. ``"plant"`` is a diagnostic ablation:
        every plan on the learned model (exploratory reaches and trials) takes
        its derivatives from the plant's analytic model with the field of the
        previous trial (the plant the model was last trained on, so that a
        field's derivative arrives with its data), while every rollout, the
        line search and the feedback plan stay on the learned model's values.
        It separates what the learner's values and what its derivatives
        contribute; it is not a learner.
    trial_regression : bool, default=True
        Correct the learned model's Jacobian per time step by a local linear
        regression of its error across the last trials (``ilqg_ld.TrialRegression``):
        what varies from trial to trial at the same moment of the reach -- the motor
        noise, the changing plan -- tests the slopes across the path that repeated
        reaches along it cannot (a guided-policy-search-style time-varying fit,
        Levine & Abbeel 2014). Adaptation studies with ``derivatives = "learned"``.
    regression_trials : int, default=5
        Trials the regression remembers (>= 2).
    regression_window : int, default=2
        Time steps on either side pooled into each step's regression (>= 0).
    regression_ridge : float, default=0.1
        Ridge weight towards no correction, in standardised units (>= 0).
    regression_reset_factor : float, default=3.0
        The regression forgets its trials before a trial whose RMS prediction error
        exceeds this multiple of the remembered trials' median (> 1): the dynamics
        changed (a field switched on or off), and trials of different dynamics must
        not be regressed together.
    """

    passes: int = 8
    warm_max_iter: int = 20
    trust_weight: float = 0.0
    first_warm_start: str = "u_init"
    warm_alphas: tuple[float, ...] | None = (1.0, 0.3, 0.1, 0.01)
    warm_line_search: str = "serial"
    warm_tol_fun: float = 1e-6
    explore_trials: int = 40
    explore_noise: float = 0.15
    explore_hold_s: float = 0.1
    derivatives: str = "learned"
    trial_regression: bool = True
    regression_trials: int = 5
    regression_window: int = 2
    regression_ridge: float = 0.1
    regression_reset_factor: float = 3.0

    def __post_init__(self):
        _set(self, "passes", check_int(self.passes, "loop.passes", low=1))
        _set(self, "warm_max_iter", check_int(self.warm_max_iter, "loop.warm_max_iter", low=1))
        _set(self, "trust_weight", check_real(self.trust_weight, "loop.trust_weight", low=0.0))
        check_choice(self.first_warm_start, "loop.first_warm_start", FIRST_WARM_STARTS)
        _set(self, "warm_alphas", _alphas(self.warm_alphas, "loop.warm_alphas"))
        check_choice(self.warm_line_search, "loop.warm_line_search", LINE_SEARCHES)
        _set(self, "warm_tol_fun", check_real(self.warm_tol_fun, "loop.warm_tol_fun", low=0.0))
        _set(self, "explore_trials", check_int(self.explore_trials, "loop.explore_trials", low=0))
        _set(self, "explore_noise", check_real(self.explore_noise, "loop.explore_noise", low=0.0))
        _set(self, "explore_hold_s", check_real(self.explore_hold_s, "loop.explore_hold_s",
                                                low=0.0, low_open=True))
        check_choice(self.derivatives, "loop.derivatives", PLANNING_DERIVATIVES)
        _check_bool(self.trial_regression, "loop.trial_regression")
        _set(self, "regression_trials", check_int(self.regression_trials,
                                                  "loop.regression_trials", low=2))
        _set(self, "regression_window", check_int(self.regression_window,
                                                  "loop.regression_window", low=0))
        _set(self, "regression_ridge", check_real(self.regression_ridge,
                                                  "loop.regression_ridge", low=0.0))
        _set(self, "regression_reset_factor",
             check_real(self.regression_reset_factor, "loop.regression_reset_factor",
                        low=1.0, low_open=True))

    def to_dict(self) -> dict:
        """JSON/TOML-able form; ``warm_alphas`` None is written as ``"solver"``."""
        return {"passes": self.passes, "warm_max_iter": self.warm_max_iter,
                "trust_weight": self.trust_weight, "first_warm_start": self.first_warm_start,
                "warm_alphas": "solver" if self.warm_alphas is None else list(self.warm_alphas),
                "warm_line_search": self.warm_line_search, "warm_tol_fun": self.warm_tol_fun,
                "explore_trials": self.explore_trials, "explore_noise": self.explore_noise,
                "explore_hold_s": self.explore_hold_s, "derivatives": self.derivatives,
                "trial_regression": self.trial_regression,
                "regression_trials": self.regression_trials,
                "regression_window": self.regression_window,
                "regression_ridge": self.regression_ridge,
                "regression_reset_factor": self.regression_reset_factor}

    @classmethod
    def from_dict(cls, d, prefix: str = "loop.") -> "LoopSettings":
        """Strict construction from a mapping; errors name ``<prefix><key>``."""
        return _strict(cls, d, "loop.", prefix)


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


# --------------------------------------------------------------------------- NoiseSettings
@dataclass(frozen=True)
class NoiseSettings:
    """Motor (execution) noise of the study's reaches (TOML table ``[noise]``).

    Every executed reach -- exploratory reaches, trials and, in each trial, the
    analytic references with the trial's own draws (common random numbers) --
    runs with ``arm_models.MotorNoise(signal_dependent, constant, correlation_s)``
    on its muscle commands: signal-dependent noise (standard deviation
    proportional to the command; Harris & Wolpert 1998; Todorov 2005) plus a
    small command-independent part (van Beers, Haggard & Wolpert 2004). The
    default levels are a package choice, set so that the analytic null-field plan
    of the default Kawato reach ends with an endpoint scatter of a few millimetres
    along its major axis, the order of the endpoint variability of unseen-hand
    reaches of that length (van Beers et al. 2004; Gordon, Ghilardi & Ghez 1994);
    the calibration is in the design notes.

    Parameters
    ----------
    enabled : bool, default=True
        False (CLI ``--no-motor-noise``) executes every reach noiselessly: the
        results are those of the noiseless code path.
    signal_dependent : float, default=0.3
        Coefficient of variation of a command (dimensionless, >= 0).
    constant : float, default=0.02
        Standard deviation of the command-independent part (command units, >= 0).
    correlation_s : float, default=0.05
        Time constant [s] of the noise (Ornstein-Uhlenbeck, >= 0; 0 = white per
        control step).
    learner_sees : {"executed", "command"}, default="executed"
        What the learner is given as a sample's muscle commands: the executed
        ones (the muscle activations a subject senses through its tendon organs)
        or the commanded ones (the efference copy alone: the noise then is part
        of what the learner cannot explain; the design notes show the loop
        failing that way).
    probe_draws : int, default=20
        Evaluation only (>= 0; 0 = none): the plans of the last block of the
        baseline and of the field phase of an adaptation study are each executed
        again with this many further draws of their own stream, beside their
        reference with the same draws, without learning from them. The cost and
        endpoint claims are judged on these executions (a block's own five draws
        estimate a heavy-tailed cost too coarsely: ``scenarios.claim_figures``).
    """

    enabled: bool = True
    signal_dependent: float = 0.3
    constant: float = 0.02
    correlation_s: float = 0.05
    learner_sees: str = "executed"
    probe_draws: int = 20

    def __post_init__(self):
        _check_bool(self.enabled, "noise.enabled")
        for key in ("signal_dependent", "constant", "correlation_s"):
            _set(self, key, check_real(getattr(self, key), f"noise.{key}", low=0.0))
        check_choice(self.learner_sees, "noise.learner_sees", LEARNER_SEES)
        _set(self, "probe_draws", check_int(self.probe_draws, "noise.probe_draws", low=0,
                                            high=10_000))

    def motor_noise(self):
        """The ``arm_models.MotorNoise`` of these settings, or None if disabled or zero."""
        from arm_models import MotorNoise

        noise = MotorNoise(self.signal_dependent, self.constant, self.correlation_s)
        return noise if self.enabled and noise.active else None

    def to_dict(self) -> dict:
        """JSON/TOML-able form."""
        return {"enabled": self.enabled, "signal_dependent": self.signal_dependent,
                "constant": self.constant, "correlation_s": self.correlation_s,
                "learner_sees": self.learner_sees, "probe_draws": self.probe_draws}

    @classmethod
    def from_dict(cls, d, prefix: str = "noise.") -> "NoiseSettings":
        """Strict construction from a mapping; errors name ``<prefix><key>``."""
        return _strict(cls, d, "noise.", prefix)
