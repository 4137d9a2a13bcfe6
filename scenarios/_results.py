"""Writing and reading study outputs: ``results.json``, ``trajectories.npz``, figures.

Layout of an output folder (``write_outputs``)::

    out_dir/
        trajectories.npz   arrays of the run (float64, no pickles)
        study.toml         the study, re-runnable with ``ilqg-ld <kind> --study``
        *.png              figures (unless ``figures=False``)
        results.json       {"format": "ilqg-ld/results", "version": 1, ...}, written last

Every file is written to a temporary file in the same folder and moved into
place with ``os.replace``, so a reader never sees a half-written file. An old
``results.json`` is removed before anything else is written: if
``results.json`` exists, the run that wrote it finished, and the
``trajectories.npz`` next to it belongs to it (its SHA-256 is recorded in
``results.json`` and checked by :func:`load_results`).
"""
from __future__ import annotations

import dataclasses
import enum
import hashlib
import io
import json
import logging
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilqg_ld.io import atomic_write_bytes, atomic_write_text

__all__ = [
    "RESULTS_FORMAT",
    "RESULTS_VERSION",
    "LoadedResults",
    "write_outputs",
    "load_results",
]

log = logging.getLogger(__name__)

RESULTS_FORMAT = "ilqg-ld/results"
RESULTS_VERSION = 1
RESULTS_NAME = "results.json"
TRAJECTORIES_NAME = "trajectories.npz"
STUDY_NAME = "study.toml"
#: every figure write_outputs may draw (both kinds), removed before a new run is written
FIGURE_NAMES = ("hand_paths", "learning_curves", "activations", "receptive_fields", "reaching")


def _silent_unlink(path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


# --------------------------------------------------------------------------- JSON conversion
def _jsonable(obj, where: str, nonfinite: list):
    """Plain JSON data from records/config: numpy scalars and arrays, tuples, enums,
    dataclasses and paths are converted; non-finite floats become ``null`` (and are
    reported in ``nonfinite``)."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, enum.Enum):
        return obj.name if not isinstance(obj.value, (str, int)) else obj.value
    if isinstance(obj, (int, np.integer)) and not isinstance(obj, np.bool_):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if not math.isfinite(v):
            nonfinite.append(where)
            return None
        return v
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v, f"{where}.{k}", nonfinite) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist(), where, nonfinite)
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v, f"{where}[{i}]", nonfinite) for i, v in enumerate(obj)]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _jsonable(dataclasses.asdict(obj), where, nonfinite)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{where}: cannot store a {type(obj).__name__} in results.json")


def _result_kind(result) -> str:
    config = getattr(result, "config", {}) or {}
    kind = config.get("kind")
    if kind in ("adaptation", "reaching"):
        return kind
    name = type(result).__name__.lower()
    if "reach" in name:
        return "reaching"
    return "adaptation"


def _check_result(result) -> None:
    missing = [a for a in ("config", "records", "trajectories") if not hasattr(result, a)]
    if missing:
        raise TypeError(
            f"result must be an AdaptationResult or ReachingResult (with config, records, "
            f"reference, trajectories), got {type(result).__name__} lacking {', '.join(missing)}"
        )
    if not isinstance(result.config, Mapping):
        raise TypeError(f"result.config must be a dict, got {type(result.config).__name__}")
    if not isinstance(result.records, (list, tuple)):
        raise TypeError(f"result.records must be a list of dicts, got {type(result.records).__name__}")
    if not isinstance(result.trajectories, Mapping):
        raise TypeError(
            f"result.trajectories must be a dict of arrays, got {type(result.trajectories).__name__}"
        )


def results_document(result) -> dict:
    """The ``results.json`` content of ``result`` (without the trajectories entry).

    Parameters
    ----------
    result : AdaptationResult or ReachingResult

    Returns
    -------
    dict
        Plain JSON data: ``format``, ``version``, ``kind``, ``config``,
        ``records``, ``reference`` and ``summary``.
    """
    _check_result(result)
    nonfinite: list[str] = []
    doc = {
        "format": RESULTS_FORMAT,
        "version": RESULTS_VERSION,
        "kind": _result_kind(result),
        "config": _jsonable(dict(result.config), "config", nonfinite),
        "records": _jsonable(list(result.records), "records", nonfinite),
        "reference": _jsonable(dict(getattr(result, "reference", {}) or {}), "reference", nonfinite),
    }
    summary = getattr(result, "summary", None)
    if callable(summary):
        doc["summary"] = str(summary())
    if nonfinite:
        shown = ", ".join(nonfinite[:5]) + (" ..." if len(nonfinite) > 5 else "")
        log.warning("results.json: %d non-finite value(s) stored as null: %s", len(nonfinite), shown)
    return doc


def _npz_bytes(trajectories: Mapping[str, Any]) -> tuple[bytes, dict]:
    arrays = {}
    for key, value in trajectories.items():
        if not isinstance(key, str) or not key.isidentifier():
            raise ValueError(f"trajectories key {key!r} must be a valid identifier string")
        arr = np.asarray(value)
        if arr.dtype == object:
            raise TypeError(f"trajectories[{key!r}] must be a numeric or string array, got objects")
        arrays[key] = arr
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    shapes = {k: list(a.shape) for k, a in arrays.items()}
    return buf.getvalue(), shapes


# --------------------------------------------------------------------------- writing
def write_outputs(result, out_dir, *, figures: bool = True,
                  command: list[str] | None = None) -> dict[str, Path]:
    """Write a study result to ``out_dir``: trajectories, study file, figures, results.json.

    Parameters
    ----------
    result : AdaptationResult or ReachingResult
        What ``scenarios.run_adaptation`` / ``scenarios.run_reaching`` returned
        (anything with ``config``, ``records``, ``reference``, ``trajectories``
        and ``summary()`` works, including :class:`LoadedResults`).
    out_dir : str or path-like
        Output folder; created if needed. Files of an earlier run there are
        replaced, and its figures removed (also with ``figures=False``).
    figures : bool, default=True
        Also draw the PNG figures (needs matplotlib).
    command : list of str, optional
        The command line that produced the run, stored as ``"command"``
        (the CLI passes its argv).

    Returns
    -------
    dict of str to Path
        The files written, by role: ``"results"``, ``"trajectories"``,
        ``"study"`` (if the config is a complete study) and one entry per figure.

    Notes
    -----
    ``results.json`` is written last and atomically, after the old one has
    been removed, so an interrupted call never leaves a results file that is
    corrupt or that disagrees with the ``trajectories.npz`` beside it.
    """
    _check_result(result)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir {os.fspath(out)!r} exists and is not a folder")
    doc = results_document(result)  # fail on bad data before touching any file
    if command is not None:
        if not all(isinstance(a, str) for a in command):
            raise TypeError("command must be a list of strings")
        doc["command"] = list(command)
    npz, shapes = _npz_bytes(result.trajectories)
    out.mkdir(parents=True, exist_ok=True)
    _silent_unlink(out / RESULTS_NAME)
    for name in FIGURE_NAMES:  # figures of an earlier run would not match the new results
        _silent_unlink(out / f"{name}.png")

    written: dict[str, Path] = {}
    written["trajectories"] = atomic_write_bytes(out / TRAJECTORIES_NAME, npz)
    study_text = _study_toml(result.config)
    if study_text is not None:
        written["study"] = atomic_write_text(out / STUDY_NAME, study_text)
    if figures:
        from .plotting import save_study_figures

        written.update(save_study_figures(result, out, kind=doc["kind"]))
    doc["trajectories"] = {
        "file": TRAJECTORIES_NAME,
        "sha256": hashlib.sha256(npz).hexdigest(),
        "shapes": shapes,
    }
    text = json.dumps(doc, indent=1, allow_nan=False) + "\n"
    written["results"] = atomic_write_text(out / RESULTS_NAME, text)
    return written


def _study_toml(config: Mapping) -> str | None:
    """TOML of the study embedded in ``config`` (None if it is not a complete study)."""
    from ._study import Study
    from ._study_toml import study_to_toml

    keys = {f.name for f in dataclasses.fields(Study)}
    if not keys <= set(config):
        return None
    try:
        return study_to_toml(Study.from_dict({k: config[k] for k in keys}))
    except (TypeError, ValueError) as exc:
        log.warning("not writing study.toml: config is not a valid study (%s)", exc)
        return None


# --------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class LoadedResults:
    """A results folder read back by :func:`load_results`.

    Attributes
    ----------
    path : Path
        The ``results.json`` file.
    kind : {"adaptation", "reaching"}
    version : int
        Results format version of the file.
    config : dict
        Full configuration of the run (study, package version, plant and
        learner settings used).
    records : list of dict
        Per-trial (adaptation) or per target and planner (reaching) records.
    reference : dict
        Records of the analytic reference planners.
    trajectories : dict of str to ndarray
        Arrays of ``trajectories.npz`` (empty if not loaded).
    summary_text : str
        The run's summary as printed by the CLI.
    """

    path: Path
    kind: str
    version: int
    config: dict
    records: list
    reference: dict
    trajectories: dict
    summary_text: str = ""

    def summary(self) -> str:
        """The stored summary of the run."""
        return self.summary_text


def load_results(path, *, trajectories: bool = True) -> LoadedResults:
    """Read a results folder (or its ``results.json``) written by :func:`write_outputs`.

    Parameters
    ----------
    path : str or path-like
        An output folder or a ``results.json`` file.
    trajectories : bool, default=True
        Also load ``trajectories.npz`` (checked against the SHA-256 stored in
        ``results.json``).

    Returns
    -------
    LoadedResults

    Raises
    ------
    FileNotFoundError
        If there is no results file (e.g. the run was interrupted).
    ValueError
        If the file is corrupt, not an ilqg-ld results file, of an unsupported
        version, or its trajectories do not match; the message names the file.
    """
    p = Path(path)
    if p.is_dir():
        p = p / RESULTS_NAME
    if not p.is_file():
        raise FileNotFoundError(f"no results file at {os.fspath(p)!r} (did the run finish?)")
    raw = p.read_bytes()
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{os.fspath(p)}: not a valid results file (corrupt JSON: {exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != RESULTS_FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ValueError(
            f"{os.fspath(p)}: not an ilqg-ld results file (format {found!r}, "
            f"expected {RESULTS_FORMAT!r})"
        )
    version = doc.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ValueError(f"{os.fspath(p)}: invalid results version {version!r}")
    if version > RESULTS_VERSION:
        raise ValueError(
            f"{os.fspath(p)}: results version {version} was written by a newer ilqg-ld; "
            f"this one reads version {RESULTS_VERSION}"
        )
    expected = {"kind": str, "config": dict, "records": list, "reference": dict}
    for key, typ in expected.items():
        if not isinstance(doc.get(key), typ):
            raise ValueError(
                f"{os.fspath(p)}: corrupt results file: {key!r} must be a {typ.__name__}, "
                f"got {type(doc.get(key)).__name__}"
            )
    arrays: dict[str, np.ndarray] = {}
    if trajectories:
        arrays = _load_trajectories(p, doc)
    return LoadedResults(
        path=p, kind=doc["kind"], version=version, config=doc["config"],
        records=doc["records"], reference=doc["reference"], trajectories=arrays,
        summary_text=str(doc.get("summary", "")),
    )


def _load_trajectories(results_path: Path, doc: dict) -> dict[str, np.ndarray]:
    info = doc.get("trajectories")
    if not isinstance(info, dict) or not isinstance(info.get("file"), str):
        raise ValueError(f"{os.fspath(results_path)}: corrupt results file: no 'trajectories' entry")
    npz_path = results_path.parent / Path(info["file"]).name
    if not npz_path.is_file():
        raise FileNotFoundError(f"trajectories file {os.fspath(npz_path)!r} is missing")
    data = npz_path.read_bytes()
    if hashlib.sha256(data).hexdigest() != info.get("sha256"):
        raise ValueError(
            f"{os.fspath(npz_path)}: does not match {results_path.name} (SHA-256 differs): "
            "it was modified or belongs to another run"
        )
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (ValueError, OSError) as exc:
        raise ValueError(f"{os.fspath(npz_path)}: corrupt trajectories file ({exc})") from None
