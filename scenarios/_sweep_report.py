"""The report of a sweep folder: tidy table, claims per condition, figures.

:func:`sweep_table` reads every finished point of a sweep folder (written by
:func:`scenarios.run_sweep`) into one pandas table, one row per point and trial;
:func:`sweep_claims` judges every adaptation point with :func:`scenarios.claim_figures`
and summarises each claim figure per condition (the axis values except ``seed``) by
its median, inter-quartile range and pass counts; :func:`write_sweep_report` writes
``sweep.parquet``, ``sweep.csv``, ``claims.json`` and the figures.
"""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from ilqg_ld.io import FolderLock, atomic_write_bytes, atomic_write_text

from ._results import RESULTS_NAME, StudyResult
from ._sweep_run import ERROR_NAME, SWEEP_FORMAT, SWEEP_NAME, SWEEP_VERSION

__all__ = ["sweep_table", "sweep_claims", "write_sweep_report", "read_sweep_manifest",
           "SWEEP_TABLE_COLUMNS"]

CLAIMS_NAME = "claims.json"
TABLE_NAME = "sweep.parquet"
CSV_NAME = "sweep.csv"
#: the table's columns before the axes and the record fields: name -> meaning
SWEEP_TABLE_COLUMNS = {
    "point": "the point's id (its folder in points/)",
    "study": "the point's study name",
    "kind": "the study kind (adaptation or reaching)",
    "plant": "the point's plant",
}
#: the axis that is pooled within a condition
SEED_AXIS = "seed"


def read_sweep_manifest(out) -> dict:
    """The ``sweep.json`` of a sweep folder (format and version checked).

    Raises
    ------
    FileNotFoundError
        If ``out`` holds no ``sweep.json``.
    ValueError
        If the file is not a sweep manifest of a known version.
    """
    path = Path(out) / SWEEP_NAME
    if not path.exists():
        raise FileNotFoundError(f"{path}: not found; is {str(out)!r} a folder written by "
                                f"'ilqg-ld sweep'?")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a sweep manifest (invalid JSON: {exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != SWEEP_FORMAT:
        raise ValueError(f"{path}: not a sweep manifest (format is not {SWEEP_FORMAT!r})")
    if doc.get("version") != SWEEP_VERSION:
        raise ValueError(f"{path}: sweep manifest version {doc.get('version')!r} is not "
                         f"supported (this version reads {SWEEP_VERSION})")
    return doc


def _cell(value):
    """An axis value as a table cell: scalars stay, lists and tables become JSON text."""
    if isinstance(value, (str, bool, int, float)):
        return value
    return json.dumps(value)


def _finished(out: Path, manifest: dict, trajectories: bool = False):
    """(point entry, StudyResult) of every finished point."""
    for entry in manifest["points"]:
        folder = out / "points" / entry["id"]
        if (folder / RESULTS_NAME).exists():
            yield entry, StudyResult.load(folder, trajectories=trajectories)


def sweep_table(out):
    """One row per finished point and trial of the sweep folder ``out``.

    Parameters
    ----------
    out : str or path-like
        A folder written by :func:`scenarios.run_sweep`.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`SWEEP_TABLE_COLUMNS`, then one per axis (its dotted study key;
        lists and tables as JSON text, an axis of mixed types as text), then the columns of
        :meth:`scenarios.StudyResult.records_table` (every
        :class:`scenarios.TrialRecord` field set in some record, tuples split into
        ``<name>_0``, ``<name>_1``, ...). Points without ``results.json`` (failed or not
        run) have no rows.
    """
    import pandas as pd

    out = Path(out)
    manifest = read_sweep_manifest(out)
    axes = manifest["axes"]
    # an axis whose values mix types (e.g. 1 and "a") becomes text, so it has one column type
    kinds = {a: {type(_cell(e["axes"][a])) for e in manifest["points"]} for a in axes}
    as_text = {a for a, k in kinds.items() if len(k) > 1 and not k <= {int, float}}
    frames = []
    for entry, res in _finished(out, manifest):
        table = res.records_table()
        n = len(res.records)
        cols = {"point": [entry["id"]] * n, "study": [res.config.get("name", "")] * n,
                "kind": [res.kind] * n, "plant": [res.config.get("plant", "")] * n}
        clash = [a for a in axes if a in table or a in cols]
        if clash:
            raise ValueError(f"axis {clash[0]!r} has the name of a table column; rename it")
        cols.update({a: [str(_cell(entry["axes"][a])) if a in as_text
                         else _cell(entry["axes"][a])] * n for a in axes})
        cols.update(table)
        frames.append(pd.DataFrame(cols))
    if not frames:
        return pd.DataFrame(columns=[*SWEEP_TABLE_COLUMNS, *axes])
    return pd.concat(frames, ignore_index=True)


def _stats(values) -> dict:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"n": 0, "median": None, "q25": None, "q75": None, "iqr": None,
                "min": None, "max": None}
    q25, med, q75 = np.percentile(v, [25, 50, 75])
    return {"n": int(v.size), "median": float(med), "q25": float(q25), "q75": float(q75),
            "iqr": float(q75 - q25), "min": float(v.min()), "max": float(v.max())}


def sweep_claims(out) -> dict:
    """The claims of every finished adaptation point, summarised per condition.

    Parameters
    ----------
    out : str or path-like
        A folder written by :func:`scenarios.run_sweep`.

    Returns
    -------
    dict
        ``format``, ``version``, ``axes``, ``condition_axes`` (the axes except
        ``seed``), ``criteria`` (:data:`scenarios.CLAIM_CRITERIA`), ``points``
        (per point: ``id``, ``axes``, the claim figures and ``holds``; or its
        ``error``), ``failed`` (ids of points with an ``error.json``), ``not_run``
        and ``conditions``: per condition its ``axes``, ``n_points``, ``figures``
        (figure name -> ``n``, ``median``, ``q25``, ``q75``, ``iqr``, ``min``,
        ``max``; ``None`` where no point has a finite value), ``passes`` (criterion
        -> points where it holds) and ``all_pass`` (points where every criterion
        holds). The figures and criteria are whatever
        :func:`scenarios.claim_figures` returns.
    """
    from ._claims import CLAIM_CRITERIA, claim_figures

    out = Path(out)
    manifest = read_sweep_manifest(out)
    axes = manifest["axes"]
    cond_axes = [a for a in axes if a != SEED_AXIS]
    points, failed, not_run = [], [], []
    done = set()
    for entry, res in _finished(out, manifest, trajectories=True):  # claims may use paths
        done.add(entry["id"])
        item = {"id": entry["id"], "axes": entry["axes"]}
        if res.kind != "adaptation":
            item["error"] = "a reaching study has no adaptation claims"
        else:
            try:
                item.update(claim_figures(res))
            except (ValueError, KeyError, ZeroDivisionError) as exc:
                item["error"] = f"{type(exc).__name__}: {exc}"
        points.append(item)
    for entry in manifest["points"]:
        if entry["id"] not in done:
            (failed if (out / "points" / entry["id"] / ERROR_NAME).exists()
             else not_run).append(entry["id"])
    groups: dict[str, dict] = {}
    for item in points:
        if "holds" not in item:
            continue
        cond = {a: item["axes"][a] for a in cond_axes}
        g = groups.setdefault(json.dumps(cond, sort_keys=True), {"axes": cond, "items": []})
        g["items"].append(item)
    conditions = []
    for g in groups.values():
        items = g["items"]
        names = [k for k in items[0] if k not in ("id", "axes", "holds")]
        criteria = list(items[0]["holds"])
        conditions.append({
            "axes": g["axes"], "n_points": len(items),
            "points": [it["id"] for it in items],
            "figures": {k: _stats([it.get(k) for it in items]) for k in names},
            "passes": {c: int(sum(bool(it["holds"].get(c)) for it in items)) for c in criteria},
            "all_pass": int(sum(all(it["holds"].values()) for it in items)),
        })
    return {"format": f"{SWEEP_FORMAT}-claims", "version": SWEEP_VERSION, "axes": axes,
            "condition_axes": cond_axes, "criteria": dict(CLAIM_CRITERIA),
            "points": points, "failed": failed, "not_run": not_run,
            "conditions": conditions}


def _json_safe(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    return obj


def _parquet_bytes(df) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"ilqg-ld"] = json.dumps({"format": f"{SWEEP_FORMAT}-table",
                                   "version": SWEEP_VERSION}).encode()
    buf = io.BytesIO()
    pq.write_table(table.replace_schema_metadata(meta), buf)
    return buf.getvalue()


def write_sweep_report(out, *, figures: bool = True, formats=("png",), dpi: int = 150) -> dict:
    """Write the report of the sweep folder ``out`` from its point folders.

    Parameters
    ----------
    out : str or path-like
        A folder written by :func:`scenarios.run_sweep`.
    figures : bool, default=True
        Also draw ``sweep_learning_curves``, ``sweep_claims_vs_<axis>`` (per
        condition axis with more than one value) and ``sweep_pass_counts``
        (:func:`scenarios.plotting.save_sweep_figures`).
    formats : sequence of {"png", "pdf", "svg"}, default=("png",)
        File formats of every figure.
    dpi : int, default=150
        Resolution of raster figures [dots per inch].

    Returns
    -------
    dict
        Name -> written path: ``table`` (``sweep.parquet``, with the format and
        version in its schema metadata under ``ilqg-ld``), ``csv`` (``sweep.csv``),
        ``claims`` (``claims.json``) and the figures.

    Raises
    ------
    ilqg_ld.io.FolderLocked
        (a ``RuntimeError``) if another process is writing ``out`` (a sweep still
        running there); the message names the folder and the holder's pid.
    """
    out = Path(out)
    df = sweep_table(out)
    claims = sweep_claims(out)
    with FolderLock(out):  # re-entered inside run_sweep's caller's lock (the CLI)
        return _write_report(out, df, claims, figures, formats, dpi)


def _write_report(out: Path, df, claims: dict, figures: bool, formats, dpi: int) -> dict:
    written = {
        "table": atomic_write_bytes(out / TABLE_NAME, _parquet_bytes(df)),
        "csv": atomic_write_text(out / CSV_NAME, df.to_csv(index=False)),
        "claims": atomic_write_text(out / CLAIMS_NAME,
                                    json.dumps(_json_safe(claims), indent=1) + "\n"),
    }
    if figures:
        from .plotting import save_sweep_figures

        written.update(save_sweep_figures(df, claims, out, formats=formats, dpi=dpi))
    return written
