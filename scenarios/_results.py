"""Study results (:class:`StudyResult`) and their output folders: ``results.json``,
``trajectories.npz``, ``study.toml``, figures.

Layout of an output folder (:meth:`StudyResult.save`)::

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
``results.json`` and checked by :meth:`StudyResult.load`).

Version 1 of ``results.json``: ``records`` is a list of tables (the
non-None fields of :class:`scenarios.TrialRecord`), ``reference`` a table of
such records (or tables or lists of them), ``config`` the run's
configuration, ``summary`` the text of :meth:`StudyResult.summary`, ``fits`` (added
without a version change; readers ignore it) the exponential fits of
:meth:`StudyResult.learning_fits`.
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
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilqg_ld.io import FolderLock, atomic_write_bytes, atomic_write_text

from ._records import TrialRecord

__all__ = [
    "RESULTS_FORMAT",
    "RESULTS_VERSION",
    "StudyResult",
]

log = logging.getLogger(__name__)

RESULTS_FORMAT = "ilqg-ld/results"
RESULTS_VERSION = 1
RESULT_KINDS = ("adaptation", "reaching")
RESULTS_NAME = "results.json"
TRAJECTORIES_NAME = "trajectories.npz"
STUDY_NAME = "study.toml"
#: trials per block of the summary's block means
SUMMARY_BLOCK = 5
#: the measure of StudyResult.learning_fits (the same in every phase)
FIT_MEASURE = "oracle_gap_m"
#: file formats of the figures (StudyResult.save removes each of an earlier run)
FIGURE_FORMATS = ("png", "pdf", "svg")
#: every figure StudyResult.save may draw (both kinds), removed before a new run is written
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
    if isinstance(obj, TrialRecord):  # its None fields are left out
        return _jsonable(obj.to_dict(), where, nonfinite)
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


# --------------------------------------------------------------------------- the result
def _check_references(value, where: str):
    """``value`` (a record, a list of records or a mapping of them) with lists as tuples."""
    if isinstance(value, TrialRecord):
        return value
    if isinstance(value, Mapping):
        return {str(k): _check_references(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return tuple(_check_references(v, f"{where}[{i}]") for i, v in enumerate(value))
    raise TypeError(f"{where} must be a TrialRecord, a list or a mapping of them, "
                    f"got {type(value).__name__}")


def _read_references(value, where: str):
    """The references of ``results.json``: a record is a table with a ``cost``."""
    if isinstance(value, list):
        return tuple(_read_references(v, f"{where}[{i}]") for i, v in enumerate(value))
    if isinstance(value, dict) and "cost" not in value:
        return {k: _read_references(v, f"{where}.{k}") for k, v in value.items()}
    return TrialRecord.from_dict(value, where)


@dataclass(frozen=True, eq=False)  # compare records, not arrays
class StudyResult:
    """Outcome of a study run (:func:`scenarios.run_adaptation`,
    :func:`scenarios.run_reaching`) or one read back with :meth:`load`.

    Attributes
    ----------
    kind : {"adaptation", "reaching"}
        Which runner produced it.
    study : scenarios.Study or None
        The study that was run (None for a loaded run whose study cannot be
        rebuilt from its config, e.g. a custom field set from Python).
    config : dict
        ``study.to_dict()`` plus what the run used and found: package version,
        plant parameters (``plant_config``), learner settings actually used
        (``model``), update mode, training target, integrator, babbling report
        (``babble``), the exploratory reaches' report (``explore``; one per
        target for reaching), the loop settings (``loop``), the input/output
        names of the receptive fields, and (adaptation) the field actually
        applied (``field_applied``), ``q_target_rad``, ``n_trials``;
        ``wall_time_s`` [s].
    records : tuple of TrialRecord
        Adaptation: one per trial, in order. Reaching: two per target, in
        target order, the analytic planner's then the learned planner's (after
        its practice trials).
    references : mapping
        The analytic planners executed on the plant. Adaptation:
        ``{"null": record, "oracle": {phase: record}, "field_ignoring":
        {phase: record}}`` (the null-field plan; the plan that knows the field;
        the null-field plan executed in the field). Reaching:
        ``{"analytic": (record per target)}``.
    trajectories : dict of str to ndarray
        Adaptation: ``X`` (n_trials, T+1, n_x), ``U`` (n_trials, T, n_u),
        ``plan_U`` (n_trials, T, n_u) (the planner's commands, before feedback,
        clipping and noise),
        ``hand``, ``plan_hand`` (n_trials, T+1, 2) [m], ``null_hand``,
        ``oracle_hand``, ``field_ignoring_hand`` (T+1, 2), ``null_X``,
        ``null_U``, ``start_hand``, ``target_hand`` (2,), ``t`` (T+1,) [s].
        Reaching: ``analytic_hand``, ``learned_hand`` (n_targets, T+1, 2),
        ``analytic_X``, ``learned_X`` (n_targets, T+1, n_x), ``analytic_U``,
        ``learned_U`` (n_targets, T, n_u), ``start_hand`` (2,),
        ``target_hand`` (n_targets, 2), ``t``. Both: ``rf_centers_<k>``
        (n_rf_k, n_in) in raw input units (the slow model's for a two-rate
        learner, whose fast model's are ``fast_rf_centers_<k>`` unless it is a
        hand-force model, whose centres are in hand coordinates). Adaptation with
        motor noise: ``probe_trials`` (k,), ``probe_cost``, ``probe_reference_cost``
        (k, M), ``probe_end``, ``probe_reference_end`` (k, M, 2) [m],
        ``probe_hand``, ``probe_reference_hand`` (k, T+1, 2) [m]. Empty if
        loaded without trajectories.
    """

    kind: str
    study: Any
    config: dict = dataclasses.field(repr=False)
    records: tuple = dataclasses.field(repr=False)
    references: Mapping = dataclasses.field(repr=False)
    trajectories: dict = dataclasses.field(default_factory=dict, repr=False)

    def __post_init__(self):
        from ._study import Study

        if self.kind not in RESULT_KINDS:
            raise ValueError(f"kind must be one of {list(RESULT_KINDS)}, got {self.kind!r}")
        if self.study is not None and not isinstance(self.study, Study):
            raise TypeError(f"study must be a scenarios.Study, got {type(self.study).__name__}")
        if not isinstance(self.config, Mapping):
            raise TypeError(f"config must be a dict, got {type(self.config).__name__}")
        if not isinstance(self.records, (list, tuple)):
            raise TypeError(f"records must be a tuple of TrialRecord, got "
                            f"{type(self.records).__name__}")
        for i, r in enumerate(self.records):
            if not isinstance(r, TrialRecord):
                raise TypeError(f"records[{i}] must be a TrialRecord, got {type(r).__name__}")
        object.__setattr__(self, "records", tuple(self.records))
        if not isinstance(self.references, Mapping):
            raise TypeError(f"references must be a mapping, got {type(self.references).__name__}")
        object.__setattr__(self, "references", _check_references(self.references, "references"))
        if not isinstance(self.trajectories, Mapping):
            raise TypeError(f"trajectories must be a dict of arrays, got "
                            f"{type(self.trajectories).__name__}")

    # ------------------------------------------------------------------ views
    def summary(self) -> str:
        """A few lines. Adaptation: per phase the gap to the oracle and the endpoint error
        of its first, worst and last trial, the deviation of the first and last, the last
        trial's cost / oracle cost, the gap's means over blocks of :data:`SUMMARY_BLOCK`
        trials and the phase's exponential fit (:meth:`learning_fits`: its tau and R^2,
        or why it was refused). Reaching: one line per target (endpoint errors, cost
        ratio)."""
        name, plant = self.config.get("name", "study"), self.config.get("plant")
        mm = 1e3
        if self.kind == "reaching":
            lines = [f"{name}: reaching on {plant}"]
            by: dict = {}
            for r in self.records:
                by.setdefault(r.target_index, {})[r.planner] = r
            for i, d in sorted(by.items()):
                a, l = d["analytic"], d["learned"]
                lines.append(f"  target {i + 1}: analytic end {mm * a.endpoint_error_m:.1f} mm, "
                             f"learned end {mm * l.endpoint_error_m:.1f} mm, "
                             f"cost ratio {l.cost_ratio:.3f}")
            return "\n".join(lines)
        lines = [f"{name}: {len(self.records)} trials on {plant} "
                 f"({self.config.get('field_applied')})"]
        fits = self.learning_fits()

        def worst(rs, key):
            vals = [getattr(r, key) for r in rs]
            finite = [(v, r) for v, r in zip(vals, rs) if math.isfinite(v)]
            return max(finite, key=lambda vr: vr[0])[1] if finite else rs[0]

        for phase in ("baseline", "field", "washout"):
            rs = [r for r in self.records if r.phase == phase]
            if not rs:
                continue
            a, b = rs[0], rs[-1]
            wg, we = worst(rs, "oracle_gap_m"), worst(rs, "endpoint_error_m")
            lines.append(
                f"  {phase:8s} trials {a.trial}-{b.trial}: gap first {mm * a.oracle_gap_m:.1f}"
                f" / worst {mm * wg.oracle_gap_m:.1f} (trial {wg.trial}) / last "
                f"{mm * b.oracle_gap_m:.1f} mm; end first {mm * a.endpoint_error_m:.1f} / worst "
                f"{mm * we.endpoint_error_m:.1f} (trial {we.trial}) / last "
                f"{mm * b.endpoint_error_m:.1f} mm; dev first {mm * a.deviation_m:+.1f} / last "
                f"{mm * b.deviation_m:+.1f} mm; last cost/oracle {b.cost / b.oracle_cost:.3f}")
            gaps = np.array([r.oracle_gap_m for r in rs], dtype=float)
            blocks = [gaps[i:i + SUMMARY_BLOCK] for i in range(0, len(gaps), SUMMARY_BLOCK)]
            text = ", ".join(f"{mm * np.mean(g):.1f}" for g in blocks)
            line = f"  {'':8s} gap means per {SUMMARY_BLOCK} trials: {text} mm"
            fit = fits.get(phase)
            if fit is not None and phase != "baseline":
                line += (f"; exp. fit tau {fit['tau_trials']:.1f} trials (R^2 {fit['r2']:.2f})"
                         if fit["accepted"] else f"; no exp. fit ({fit['reason']})")
            lines.append(line)
        return "\n".join(lines)

    def learning_fits(self) -> dict:
        """Exponential fits of each adaptation phase's oracle gap (the same measure in
        every phase, so the time constants compare).

        Returns
        -------
        dict
            Phase -> :func:`scenarios._measures.learning_curve_fit` of the phase's
            ``oracle_gap_m`` [m] over its trials (``a``, ``b`` [m], ``tau_trials``,
            ``r2``, ``n``, ``accepted``, ``reason``); ``measure`` names the measure.
            Empty for a reaching result. Stored in ``results.json`` as ``fits``.
        """
        if self.kind != "adaptation":
            return {}
        from ._measures import learning_curve_fit

        fits: dict = {"measure": FIT_MEASURE}
        for phase in ("baseline", "field", "washout"):
            vals = [getattr(r, FIT_MEASURE) for r in self.records if r.phase == phase]
            if vals:
                fits[phase] = learning_curve_fit(vals)
        return fits

    def records_table(self) -> dict[str, np.ndarray]:
        """The records as columns: name -> 1-D array, one row per record.

        Every :class:`TrialRecord` field that is set in some record is a
        column; tuple fields are split into ``<name>_0``, ``<name>_1``, ...
        Numbers are float64 (NaN where a record has None) or int64 (if set in
        every record), strings are str arrays (``""`` for None).
        """
        table: dict[str, np.ndarray] = {}
        for f in dataclasses.fields(TrialRecord):
            values = [getattr(r, f.name) for r in self.records]
            if self.records and all(v is None for v in values):
                continue
            if f.type.startswith("tuple["):
                width = max(len(v) for v in values if v is not None) if self.records else 0
                for j in range(width):
                    col = [None if v is None or j >= len(v) else v[j] for v in values]
                    table[f"{f.name}_{j}"] = _column(col)
            else:
                table[f.name] = _column(values)
        return table

    # ------------------------------------------------------------------ files
    def to_document(self) -> dict:
        """The ``results.json`` content (without the trajectories entry): plain JSON
        data ``format``, ``version``, ``kind``, ``config``, ``records``,
        ``reference`` and ``summary``; non-finite floats become null (logged)."""
        nonfinite: list[str] = []
        doc = {
            "format": RESULTS_FORMAT,
            "version": RESULTS_VERSION,
            "kind": self.kind,
            "config": _jsonable(dict(self.config), "config", nonfinite),
            "records": _jsonable(list(self.records), "records", nonfinite),
            "reference": _jsonable(dict(self.references), "reference", nonfinite),
            "summary": self.summary(),
            "fits": _jsonable(self.learning_fits(), "fits", nonfinite),
        }
        if nonfinite:
            shown = ", ".join(nonfinite[:5]) + (" ..." if len(nonfinite) > 5 else "")
            log.warning("results.json: %d non-finite value(s) stored as null: %s",
                        len(nonfinite), shown)
        return doc

    def save(self, out_dir, *, figures: bool = True, command: list[str] | None = None,
             figure_formats=("png",), dpi: int = 130) -> dict[str, Path]:
        """Write the result to ``out_dir``: trajectories, study file, figures, results.json.

        Parameters
        ----------
        out_dir : str or path-like
            Output folder; created if needed. Files of an earlier run there are
            replaced, and its figures removed (also with ``figures=False``).
        figures : bool, default=True
            Also draw the PNG figures (needs matplotlib).
        command : list of str, optional
            The command line that produced the run, stored as ``"command"``
            (the CLI passes its argv).
        figure_formats : sequence of {"png", "pdf", "svg"}, default=("png",)
            File formats of the figures.
        dpi : int, default=130
            Resolution of PNG figures [dots per inch], >= 10.

        Returns
        -------
        dict of str to Path
            The files written, by role: ``"results"``, ``"trajectories"``,
            ``"study"`` (unless the study cannot be written as TOML) and one
            entry per figure.

        Raises
        ------
        ilqg_ld.io.FolderLocked
            (a ``RuntimeError``) if another process, or another thread, is writing
            ``out_dir`` (it holds its lock file ``.ilqg-ld.lock``); the message
            names the folder and the holder's pid, and no file is touched.

        Notes
        -----
        ``results.json`` is written last and atomically, after the old one has
        been removed, so an interrupted call never leaves a results file that is
        corrupt or that disagrees with the ``trajectories.npz`` beside it. The
        folder is locked (:class:`ilqg_ld.io.FolderLock`) while the call writes
        it, so two saves into one folder never interleave their files: the second
        fails. A lock left by a killed process of this host is taken over.
        """
        out = Path(out_dir)
        if out.exists() and not out.is_dir():
            raise ValueError(f"out_dir {os.fspath(out)!r} exists and is not a folder")
        formats = [figure_formats] if isinstance(figure_formats, str) else list(figure_formats)
        bad = [f for f in formats if f not in FIGURE_FORMATS]
        if bad or not formats:
            raise ValueError(f"figure_formats must be among {list(FIGURE_FORMATS)}, got "
                             f"{figure_formats!r}")
        if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi < 10:
            raise ValueError(f"dpi must be a whole number >= 10, got {dpi!r}")
        figure_formats = tuple(formats)
        doc = self.to_document()  # fail on bad data before touching any file
        if command is not None:
            if not all(isinstance(a, str) for a in command):
                raise TypeError("command must be a list of strings")
            doc["command"] = list(command)
        npz, shapes = _npz_bytes(self.trajectories)
        study_text = self._study_toml()
        with FolderLock(out):  # creates the folder; re-entered inside the CLI's own lock
            return self._write(out, doc, npz, shapes, study_text, figures, figure_formats, dpi)

    def _write(self, out: Path, doc: dict, npz: bytes, shapes: dict, study_text, figures: bool,
               figure_formats: tuple, dpi: int) -> dict[str, Path]:
        """The writes of :meth:`save` (validated arguments, ``out`` locked)."""
        _silent_unlink(out / RESULTS_NAME)
        for name in FIGURE_NAMES:  # figures of an earlier run would not match the new results
            for ext in FIGURE_FORMATS:
                _silent_unlink(out / f"{name}.{ext}")

        written: dict[str, Path] = {}
        written["trajectories"] = atomic_write_bytes(out / TRAJECTORIES_NAME, npz)
        if study_text is not None:
            written["study"] = atomic_write_text(out / STUDY_NAME, study_text)
        if figures:
            from .plotting import save_study_figures  # lazily: plotting imports matplotlib

            written.update(save_study_figures(self, out, formats=figure_formats, dpi=dpi))
        doc["trajectories"] = {
            "file": TRAJECTORIES_NAME,
            "sha256": hashlib.sha256(npz).hexdigest(),
            "shapes": shapes,
        }
        text = json.dumps(doc, indent=1, allow_nan=False) + "\n"
        written["results"] = atomic_write_text(out / RESULTS_NAME, text)
        return written

    def _study_toml(self) -> str | None:
        from ._study_toml import study_to_toml

        if self.study is None:
            return None
        try:
            return study_to_toml(self.study)
        except (TypeError, ValueError) as exc:
            log.warning("not writing study.toml: the study cannot be written as TOML (%s)", exc)
            return None

    @classmethod
    def load(cls, path, *, trajectories: bool = True) -> "StudyResult":
        """Read a results folder (or its ``results.json``) written by :meth:`save`.

        Parameters
        ----------
        path : str or path-like
            An output folder or a ``results.json`` file.
        trajectories : bool, default=True
            Also load ``trajectories.npz`` (checked against the SHA-256 stored in
            ``results.json``).

        Returns
        -------
        StudyResult

        Raises
        ------
        FileNotFoundError
            If there is no results file (e.g. the run was interrupted).
        ValueError
            If the file is corrupt, not an ilqg-ld results file, of an unsupported
            version, or its trajectories do not match; the message names the file.
            Checked: the format and version, the ``kind``, every record (a table
            of known keys with values of their types, phases and planners among
            the documented ones), the references, the trajectories' SHA-256, the
            stored shapes against the arrays, the arrays each kind needs, and
            (adaptation) one trial row per record.
        """
        p = Path(path)
        if p.is_dir():
            p = p / RESULTS_NAME
        doc = _read_document(p)
        where = os.fspath(p)
        try:
            records = tuple(TrialRecord.from_dict(r, f"records[{i}]")
                            for i, r in enumerate(doc["records"]))
            references = _read_references(doc["reference"], "reference")
        except ValueError as exc:
            raise ValueError(f"{where}: corrupt results file: {exc}") from None
        if doc["kind"] not in RESULT_KINDS:
            raise ValueError(f"{where}: corrupt results file: kind {doc['kind']!r} is not one "
                             f"of {list(RESULT_KINDS)}")
        arrays = _load_trajectories(p, doc) if trajectories else {}
        if trajectories:
            _check_trajectories(where, doc["kind"], records, arrays)
        return cls(kind=doc["kind"], study=_study_of(doc["config"], where),
                   config=doc["config"], records=records, references=references,
                   trajectories=arrays)


#: trajectories each kind of result needs (the figures draw them)
REQUIRED_TRAJECTORIES = {"adaptation": ("X", "U", "hand", "plan_hand"),
                         "reaching": ("analytic_hand", "learned_hand")}
#: adaptation trajectories with one row per trial (per record)
PER_TRIAL_TRAJECTORIES = ("X", "U", "plan_U", "hand", "plan_hand")


def _check_trajectories(where: str, kind: str, records, arrays: Mapping) -> None:
    """Refuse trajectories a results file of ``kind`` cannot hold (ValueError)."""
    missing = [k for k in REQUIRED_TRAJECTORIES[kind] if k not in arrays]
    if missing:
        raise ValueError(f"{where}: corrupt results file: a {kind} result needs trajectories "
                         f"{', '.join(map(repr, missing))}, which are missing")
    if kind == "adaptation":
        for key in PER_TRIAL_TRAJECTORIES:
            if key in arrays and (arrays[key].ndim < 1 or arrays[key].shape[0] != len(records)):
                raise ValueError(f"{where}: corrupt results file: trajectories[{key!r}] has "
                                 f"shape {arrays[key].shape}, expected one row per record "
                                 f"({len(records)})")


def _column(values: list) -> np.ndarray:
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, str) for v in present):
        return np.array(["" if v is None else v for v in values], dtype=str)
    if present and len(present) == len(values) and all(isinstance(v, int) for v in present):
        return np.array(values, dtype=np.int64)
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def _study_of(config: Mapping, where: str):
    """The Study embedded in ``config`` (None, with a warning, if it cannot be rebuilt)."""
    from ._study import Study

    keys = {f.name for f in dataclasses.fields(Study)}
    if not keys <= set(config):
        log.warning("%s: the config holds no complete study", where)
        return None
    try:
        return Study.from_dict({k: config[k] for k in keys})
    except (TypeError, ValueError) as exc:
        log.warning("%s: the config's study cannot be rebuilt (%s)", where, exc)
        return None


def _read_document(p: Path) -> dict:
    """The checked JSON document of the results file ``p``."""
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
    return doc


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
            arrays = {k: z[k] for k in z.files}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{os.fspath(npz_path)}: corrupt trajectories file ({exc})") from None
    shapes = info.get("shapes")
    if not isinstance(shapes, dict):
        raise ValueError(f"{os.fspath(results_path)}: corrupt results file: 'trajectories' "
                         "holds no 'shapes' table")
    if set(shapes) != set(arrays):
        extra = sorted(set(arrays) ^ set(shapes))
        raise ValueError(f"{os.fspath(results_path)}: corrupt results file: the stored shapes "
                         f"and {npz_path.name} name different arrays ({', '.join(extra)})")
    for key, arr in arrays.items():
        if shapes[key] != list(arr.shape):
            raise ValueError(f"{os.fspath(results_path)}: corrupt results file: stored shape "
                             f"of {key!r} is {shapes[key]!r}, but {npz_path.name} holds "
                             f"{list(arr.shape)}")
    return arrays
