"""Sweeps: one study varied over axes of study keys (:class:`Sweep`, :func:`load_sweep`).

A sweep file is TOML::

    study = "default_adaptation"     # a shipped study's name, or a study file
                                     # (relative to the sweep file)
    mode = "product"                 # "product" (every combination, default) | "zip"

    [set]                            # overrides of the study, dotted keys as --set
    "learner.n_babble" = 5000

    [axes]                           # study key -> list of values, or "a-b" (whole
    seed = "0-4"                     # numbers a..b, both included)
    field = ["constant:2", "curl:0.25"]

Every point of the sweep is a full :class:`scenarios.Study`: the study file's table,
then ``[set]``, then the point's axis values (dotted keys; ``field`` also in its
one-line form), resolved by :meth:`scenarios.Study.from_dict` so that keys the file
leaves out take the defaults of the point's plant. A point's id is a hash of its
resolved study, so a point keeps its folder when axes are added to a sweep.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import numbers
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._study import FieldSpec, Study, read_study_dict, tomllib

__all__ = ["Sweep", "SweepPoint", "load_sweep", "SWEEP_MODES"]

#: how the axes combine: every combination, or the i-th value of every axis together
SWEEP_MODES = ("product", "zip")
SWEEP_KEYS = ("study", "mode", "set", "axes")
_RANGE = re.compile(r"^\s*(\d+)\s*-\s*(\d+)\s*$")
_SCALARS = (str, bool, numbers.Real)


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep.

    Attributes
    ----------
    id : str
        12 hexadecimal digits of the SHA-256 of the resolved study (its
        ``to_dict()`` as sorted JSON): the name of the point's folder.
    index : int
        0-based position of the point in the sweep's order.
    axes : dict
        Axis key -> this point's value (as written in the sweep file, ranges
        expanded).
    study : scenarios.Study
        The resolved study of the point.
    """

    id: str
    index: int
    axes: Mapping[str, Any]
    study: Study


@dataclass(frozen=True)
class Sweep:
    """A study varied over axes of study keys.

    Parameters
    ----------
    base : dict
        The study table the points start from (a study file's content: partial,
        keys left out take the defaults of each point's kind and plant).
    settings : dict
        Dotted study key -> value applied to every point (the ``[set]`` table).
    axes : tuple of (str, sequence) or mapping
        (dotted study key, values) per axis, in file order (or a mapping key ->
        values); each axis has at least one value (strings, numbers, booleans, lists
        or tables).
    mode : {"product", "zip"}, default="product"
        ``"product"``: every combination (the last axis varies fastest);
        ``"zip"``: the i-th values of all axes together (all axes equally long).
    source : str, default=""
        Where the sweep came from (for messages).

    The points are built and validated on construction; an invalid point raises
    ``ValueError`` or ``TypeError`` naming the key and the point's axis values.
    """

    base: Mapping[str, Any]
    settings: Mapping[str, Any]
    axes: tuple
    mode: str = "product"
    source: str = ""

    def __post_init__(self):
        where = f"{self.source}: " if self.source else ""
        if self.mode not in SWEEP_MODES:
            raise ValueError(f"{where}mode must be one of {list(SWEEP_MODES)}, got {self.mode!r}")
        if not isinstance(self.base, Mapping):
            raise TypeError(f"{where}study must be a study table, got {type(self.base).__name__}")
        if not isinstance(self.settings, Mapping):
            raise TypeError(f"{where}set must be a table, got {type(self.settings).__name__}")
        raw = self.axes.items() if isinstance(self.axes, Mapping) else self.axes
        try:
            axes = tuple((str(k), tuple(v)) for k, v in raw)
        except (TypeError, ValueError):
            raise TypeError(f"{where}axes must be (key, values) pairs or a mapping of key -> "
                            f"list of values") from None
        for key, values in axes:
            for i, v in enumerate(values):
                _check_plain(v, f"{where}axes.{key}[{i}]")
        object.__setattr__(self, "axes", axes)
        names = [k for k, _ in axes]
        for key in names:
            if names.count(key) > 1:
                raise ValueError(f"{where}axes.{key} is given twice")
            if key in self.settings:
                raise ValueError(f"{where}{key} is both in [set] and in [axes]; keep one")
        for key, values in axes:
            if not values:
                raise ValueError(f"{where}axes.{key} needs at least one value")
        if self.mode == "zip" and len({len(v) for _, v in axes}) > 1:
            lengths = ", ".join(f"{k}: {len(v)}" for k, v in axes)
            raise ValueError(f"{where}mode = 'zip' needs axes of one length, got {lengths}")
        object.__setattr__(self, "_points", self._build_points(where))

    # ------------------------------------------------------------------ points
    @property
    def axis_names(self) -> tuple[str, ...]:
        """The axis keys, in file order."""
        return tuple(k for k, _ in self.axes)

    @property
    def points(self) -> tuple[SweepPoint, ...]:
        """Every point of the sweep, in order (see ``mode``)."""
        return self._points

    def _combinations(self):
        names = self.axis_names
        if not names:
            return [{}]
        values = [v for _, v in self.axes]
        combos = zip(*values) if self.mode == "zip" else itertools.product(*values)
        return [dict(zip(names, c)) for c in combos]

    def _build_points(self, where: str) -> tuple[SweepPoint, ...]:
        common = json.loads(json.dumps(dict(self.base)))  # a deep, plain copy
        for key, value in self.settings.items():
            _set_dotted(common, key, value, f"{where}set.{key}")
        try:
            Study.from_dict(common)
        except (TypeError, ValueError) as exc:
            if not self.axes:
                raise type(exc)(f"{where}{exc}") from None
            # an axis may supply what the base lacks; the points report it
        points, seen = [], {}
        for index, combo in enumerate(self._combinations()):
            data = json.loads(json.dumps(common))
            for key, value in combo.items():
                _set_dotted(data, key, value, f"{where}axes.{key}")
            label = ", ".join(f"{k}={_label(v)}" for k, v in combo.items())
            try:
                study = Study.from_dict(data)
            except (TypeError, ValueError) as exc:
                at = f" (point {index}: {label})" if label else ""
                raise type(exc)(f"{where}{exc}{at}") from None
            if label:
                study = study.replace(name=f"{study.name} [{label}]")
            pid = point_id(study)
            if pid in seen:
                raise ValueError(f"{where}points {seen[pid]} and {index} ({label}) are the same "
                                 f"study; remove the repeated axis value")
            seen[pid] = index
            points.append(SweepPoint(pid, index, combo, study))
        return tuple(points)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, base_dir=".", source: str = "") -> "Sweep":
        """A sweep from the table of a sweep file.

        Parameters
        ----------
        d : mapping
            Keys ``study`` (required: a shipped study's name or a study file, relative
            to ``base_dir``), ``mode``, ``set``, ``axes`` (see the module docstring).
        base_dir : str or path-like, default="."
            Folder that relative study paths start from.
        source : str, default=""
            Name used at the start of error messages (the sweep file).

        Raises
        ------
        ValueError, TypeError
            On unknown or missing keys, bad axis values or an invalid point; the
            message names the key.
        """
        where = f"{source}: " if source else ""
        if not isinstance(d, Mapping):
            raise TypeError(f"{where}a sweep must be a table, got {type(d).__name__}")
        unknown = [k for k in d if k not in SWEEP_KEYS]
        if unknown:
            raise ValueError(f"{where}unknown key {unknown[0]!r} in the sweep; allowed keys: "
                             f"{', '.join(SWEEP_KEYS)}")
        if "study" not in d:
            raise ValueError(f"{where}missing key 'study' (a shipped study's name, e.g. "
                             f"\"default_adaptation\", or a study file)")
        study = d["study"]
        if not isinstance(study, str) or not study.strip():
            raise TypeError(f"{where}study must be a study name or file path (a string), "
                            f"got {study!r}")
        path = resolve_study_path(study, base_dir)
        try:
            base = read_study_dict(path)
        except FileNotFoundError:
            shipped = ", ".join(p.stem for p in shipped_studies())
            raise ValueError(f"{where}study {study!r} not found (shipped studies: {shipped})"
                             ) from None
        mode = d.get("mode", "product")
        if not isinstance(mode, str):
            raise TypeError(f"{where}mode must be a string, got {type(mode).__name__}")
        settings = d.get("set", {})
        if not isinstance(settings, Mapping):
            raise TypeError(f"{where}set must be a table of study keys, got "
                            f"{type(settings).__name__}")
        raw_axes = d.get("axes", {})
        if not isinstance(raw_axes, Mapping):
            raise TypeError(f"{where}axes must be a table of study keys, got "
                            f"{type(raw_axes).__name__}")
        axes = [(key, _axis_values(value, f"{where}axes.{key}"))
                for key, value in _flatten(raw_axes, "", axes=True)]
        return cls(base=base, settings=dict(_flatten(settings, "")), axes=tuple(axes),
                   mode=mode, source=source)

    def to_dict(self) -> dict:
        """The sweep as plain JSON data: ``mode``, ``set``, ``axes`` (lists) and the
        resolved ``study`` table it starts from."""
        return {"study": json.loads(json.dumps(dict(self.base))), "mode": self.mode,
                "set": dict(self.settings), "axes": {k: list(v) for k, v in self.axes}}


def load_sweep(path) -> Sweep:
    """Load and validate a sweep file (TOML; see :class:`Sweep`).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    Sweep

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError, TypeError
        On invalid TOML, unknown keys or an invalid point; the message starts with
        the file name and names the key.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{os.fspath(path)}: not a valid TOML sweep file: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{os.fspath(path)}: not a valid TOML sweep file (not UTF-8: {exc})"
                         ) from None
    except IsADirectoryError:
        raise ValueError(f"{os.fspath(path)}: is a directory, expected a TOML sweep file"
                         ) from None
    return Sweep.from_dict(data, base_dir=path.parent, source=os.fspath(path))


def point_id(study: Study) -> str:
    """12 hexadecimal digits of the SHA-256 of ``study.to_dict()`` as sorted JSON."""
    text = json.dumps(study.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def shipped_studies() -> list[Path]:
    """The study files shipped in ``scenarios/studies/``, sorted (sweeps excluded)."""
    return [p for p in sorted((Path(__file__).parent / "studies").glob("*.toml"))
            if not p.stem.endswith("_sweep")]


def shipped_sweeps() -> list[Path]:
    """The sweep files shipped in ``scenarios/studies/`` (``*_sweep.toml``), sorted."""
    return sorted((Path(__file__).parent / "studies").glob("*_sweep.toml"))


def resolve_study_path(name: str, base_dir=".") -> Path:
    """The study file ``name`` (relative to ``base_dir``), else the shipped study of that
    name (with or without ``.toml``)."""
    path = Path(name)
    candidate = path if path.is_absolute() else Path(base_dir) / path
    if candidate.exists() or len(path.parts) != 1:
        return candidate
    for p in shipped_studies():
        if path.name in (p.name, p.stem):
            return p
    return candidate


# --------------------------------------------------------------------------- helpers
def _label(value) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def _flatten(table: Mapping, prefix: str, axes: bool = False):
    """(dotted key, value) of a TOML table: ``[set] learner.n_babble = 1`` and
    ``[set] "learner.n_babble" = 1`` both give ``learner.n_babble``."""
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if any(not part.isidentifier() for part in dotted.split(".")):
            where = "axes" if axes else "set"
            raise ValueError(f"{where}: {dotted!r} is not a dotted study key")
        if isinstance(value, Mapping) and (value or axes):
            yield from _flatten(value, f"{dotted}.", axes)
        else:
            yield dotted, value


def _axis_values(value, where: str) -> tuple:
    if isinstance(value, str):
        m = _RANGE.match(value)
        if not m:
            raise ValueError(f"{where}: expected a list of values or a range \"a-b\" of whole "
                             f"numbers (e.g. \"0-19\"), got {value!r}")
        lo, hi = int(m.group(1)), int(m.group(2))
        if hi < lo:
            raise ValueError(f"{where}: range {value!r} is empty (the end must be >= the start)")
        return tuple(range(lo, hi + 1))
    if not isinstance(value, list):
        raise TypeError(f"{where}: expected a list of values or a range \"a-b\", got "
                        f"{type(value).__name__} {value!r}")
    if not value:
        raise ValueError(f"{where}: needs at least one value")
    for i, v in enumerate(value):
        _check_plain(v, f"{where}[{i}]")
    return tuple(value)


def _check_plain(v, where: str) -> None:
    if isinstance(v, _SCALARS):
        return
    if isinstance(v, list):
        for i, item in enumerate(v):
            _check_plain(item, f"{where}[{i}]")
        return
    if isinstance(v, Mapping):
        for k, item in v.items():
            _check_plain(item, f"{where}.{k}")
        return
    raise TypeError(f"{where}: values must be strings, numbers, booleans, lists or tables, "
                    f"got {type(v).__name__}")


def _set_dotted(d: dict, key: str, value, where: str) -> None:
    """Set the dotted ``key`` of the study table ``d`` (a one-line ``field`` string is
    expanded into its table when one of its keys is set)."""
    parts = key.split(".")
    node = d
    for part in parts[:-1]:
        child = node.get(part)
        if isinstance(child, str) and node is d and part == "field":
            try:
                child = FieldSpec.parse(child).to_dict()
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
        elif child is None:
            child = {}
        if not isinstance(child, dict):
            raise ValueError(f"{where}: {part!r} is not a table of the study")
        node[part] = child
        node = child
    node[parts[-1]] = json.loads(json.dumps(value))
