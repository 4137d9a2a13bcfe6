"""Writing studies as TOML (the reading side is :func:`scenarios.load_study`).

Python 3.11's ``tomllib`` only reads, and the study format is small (strings,
numbers, booleans, arrays and nested tables), so the writer is a few lines
here rather than a dependency.
"""
from __future__ import annotations

import json
from collections.abc import Mapping

from ._study import Study

__all__ = ["study_to_toml", "dump_study"]


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        r = repr(value)
        return r if ("." in r or "e" in r) else r + ".0"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _toml_key(key: str) -> str:
    ok = key and all(c.isalnum() and c.isascii() or c in "-_" for c in key)
    return key if ok else json.dumps(key, ensure_ascii=False)


def _toml_table(lines: list, name: str, table: Mapping) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, Mapping)}
    subtables = {k: v for k, v in table.items() if isinstance(v, Mapping)}
    lines.append("")
    lines.append(f"[{name}]")
    for k, v in scalars.items():
        lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in subtables.items():
        _toml_table(lines, f"{name}.{_toml_key(k)}", v)


def study_to_toml(study: Study) -> str:
    """The study as TOML text that :func:`load_study` reads back to an equal study.

    Parameters
    ----------
    study : Study

    Returns
    -------
    str
        TOML text; every key of ``study.to_dict()`` is written.

    Raises
    ------
    ValueError
        For a study with a custom (Python-only) field.
    """
    if study.field.kind == "custom":
        raise ValueError("a study with a custom field cannot be written to TOML")
    d = study.to_dict()
    lines = ["# ilqg-ld study file (written by scenarios.study_to_toml)"]
    for k, v in d.items():
        if not isinstance(v, Mapping):
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in d.items():
        if isinstance(v, Mapping):
            _toml_table(lines, k, v)
    return "\n".join(lines) + "\n"


def dump_study(study: Study, path) -> None:
    """Write ``study`` as TOML to ``path`` atomically (temp file + ``os.replace``).

    Parameters
    ----------
    study : Study
    path : str or path-like
        Target file; its folder must exist.
    """
    from ilqg_ld.io import atomic_write_text

    atomic_write_text(path, study_to_toml(study))
