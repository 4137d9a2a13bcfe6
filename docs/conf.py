"""Sphinx configuration of the ilqg-ld documentation.

Build from the repository root::

    sphinx-build -W --keep-going -b html docs docs/_build/html

These pages are generated here, at build time, into git-ignored paths, so
the documentation follows the code without hand-copied lists:

- ``api/generated/*.rst``: one page per public package listing its ``__all__``
  (autosummary then writes one stub per name next to it);
- ``_generated/claims.rst``: the claims-benchmark tables, rendered from
  ``docs/results/claims.json``;
- ``_generated/trial_record.rst``: the per-trial record schema, from the dataclass
  ``scenarios.TrialRecord``;
- ``_generated/sweep_table.rst``: the columns of a sweep's table, from the same dataclass;
- ``_generated/readme_solver_example.py``: the README's solver example, shown on the
  solver page.
"""
from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import inspect
import json
import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
# document this checkout, not whatever ilqg-ld an environment has installed
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")

import ilqg_ld  # noqa: E402

# -- project ----------------------------------------------------------------------------
project = "ilqg-ld"
author = "ilqg-ld developers"
copyright = "2026, ilqg-ld developers"
release = ilqg_ld.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

templates_path = ["_templates"]
exclude_patterns = ["_build", "_generated", "**/_*.rst", "Thumbs.db", ".DS_Store"]
default_role = "code"

# -- autodoc / autosummary / numpydoc ---------------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"          # numpydoc sections carry the types
autodoc_class_signature = "mixed"
numpydoc_show_class_members = False  # the class template lists members itself
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_attributes_as_param_list = True

# -- sphinx-gallery ---------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "show_memory": False,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "first_notebook_cell": None,
}

# -- HTML -------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"ilqg-ld {release}"
html_static_path: list[str] = []
html_theme_options = {
    "navigation_depth": 2,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_sidebars = {"index": [], "results": []}
html_show_sourcelink = False


# ======================================================================================
# build-time generation
# ======================================================================================
GENERATED = DOCS / "_generated"
API_OUT = DOCS / "api" / "generated"

# public packages whose ``__all__`` the API reference documents, in page order,
# and the public helper modules documented whole (their module docstring + members)
API_PACKAGES = {
    "ilqg_ld": "Solver, learned-model adapter and the learner protocol.",
    "ilqg_ld.learners": "Online regressors usable as learned internal models.",
    "arm_models": "Muscle-actuated arm plants, their parameters and force fields.",
    "scenarios": "Studies as data, their runners and result files.",
    "scenarios.plotting": "Figures of arms and studies (matplotlib, imported lazily).",
}
API_MODULES = {
    "ilqg_ld.validation": "Boundary validation helpers shared by the packages.",
    "ilqg_ld.lazy": "Lazy re-exports used by the package ``__init__`` modules.",
    "ilqg_ld.io": "Atomic, versioned files and the output-folder lock.",
}


def _write(path: Path, text: str) -> None:
    """Write only when the content changed (keeps Sphinx's incremental rebuilds)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def _heading(text: str, char: str = "=") -> str:
    return f"{text}\n{char * len(text)}\n"


def _home_package(obj, fallback: str) -> str:
    """The documented package an object belongs to: the longest one prefixing its module."""
    module = getattr(obj, "__module__", None)
    if not isinstance(module, str) or not (inspect.isclass(obj) or inspect.isroutine(obj)):
        return fallback
    best = fallback
    for pkg in API_PACKAGES:
        if (module == pkg or module.startswith(pkg + ".")) and len(pkg) > len(best) \
                and pkg.startswith(fallback.split(".")[0]):
            best = pkg
    return best


def _kind(obj) -> str:
    if inspect.isclass(obj):
        return "Classes"
    if inspect.isroutine(obj):
        return "Functions"
    return "Constants"


def _constant_entry(mod, pkg: str, name: str) -> list[str]:
    """A ``py:data`` entry: the value, and the ``#:`` (or plain ``#``) comment above its
    assignment in the defining module (autodata would show the value type's docstring)."""
    import pprint
    from sphinx.pycode import ModuleAnalyzer

    private = getattr(mod, "_EXPORTS", {}).get(name, "")
    doc = ""
    if private:
        defining = importlib.util.resolve_name(private, pkg)
        analyzer = ModuleAnalyzer.for_module(defining)
        docs = analyzer.find_attr_docs()
        if ("", name) in docs:
            doc = " ".join(line.strip() for line in docs[("", name)] if line.strip())
        else:
            src = analyzer.code.splitlines()
            for i, line in enumerate(src):
                if line.startswith(f"{name} =") or line.startswith(f"{name}:"):
                    block = []
                    j = i - 1
                    while j >= 0 and src[j].startswith("#"):
                        block.insert(0, src[j].lstrip("#").strip())
                        j -= 1
                    doc = " ".join(block)
                    break
    value = getattr(mod, name)
    text = pprint.pformat(value.tolist() if hasattr(value, "tolist") else value, width=84,
                          sort_dicts=False)
    out = [f".. py:data:: {name}", ""]
    if doc:
        out += [f"   {doc}", ""]
    out += ["   Value::", ""] + [f"      {line}" for line in text.splitlines()] + [""]
    return out


def generate_api_pages() -> None:
    """One page per package of API_PACKAGES listing its ``__all__`` for autosummary."""
    import shutil

    shutil.rmtree(API_OUT, ignore_errors=True)    # no stale stubs of removed names
    names_of = {}
    for pkg in API_PACKAGES:
        mod = importlib.import_module(pkg)
        names_of[pkg] = [n for n in mod.__all__ if not n.startswith("__")]
    for pkg, blurb in API_PACKAGES.items():
        mod = importlib.import_module(pkg)
        groups: dict[str, list[str]] = {"Classes": [], "Functions": [], "Constants": []}
        elsewhere: list[tuple[str, str]] = []
        for name in names_of[pkg]:
            obj = getattr(mod, name)
            home = _home_package(obj, pkg)
            if home != pkg and name in names_of.get(home, ()):
                elsewhere.append((name, home))      # documented once, on its home page
            else:
                groups[_kind(obj)].append(name)
        lines = [_heading(f"``{pkg}``"), "", blurb, "",
                 f".. automodule:: {pkg}", "   :no-members:", "", f".. currentmodule:: {pkg}", ""]
        for title, names in groups.items():
            if not names:
                continue
            if title == "Constants":
                lines += [_heading(title, "-")]
                for name in names:
                    lines += _constant_entry(mod, pkg, name)
                continue
            lines += [_heading(title, "-"), ".. autosummary::", "   :toctree: .",
                      "   :nosignatures:", ""]
            lines += [f"   {n}" for n in names] + [""]
        if elsewhere:
            lines += [_heading("Re-exported", "-"),
                      f"Also importable from ``{pkg}``; documented on their home package's page.",
                      ""]
            lines += [f"- ``{pkg}.{n}``: :py:obj:`{home}.{n}`" for n, home in elsewhere] + [""]
        _write(API_OUT / f"{pkg}.rst", "\n".join(lines))
    for modname, blurb in API_MODULES.items():
        lines = [_heading(f"``{modname}``"), "", blurb, "", f".. automodule:: {modname}",
                 "   :members:", ""]
        _write(API_OUT / f"{modname}.rst", "\n".join(lines))
    toc = ["", ".. toctree::", "   :maxdepth: 1", ""]
    toc += [f"   generated/{p}" for p in list(API_PACKAGES) + list(API_MODULES)] + [""]
    _write(GENERATED / "api_toc.rst", "\n".join(toc))


# -- results page: the claims benchmark --------------------------------------------------
CLAIM_ROWS = [
    # (figure key, criterion, unit scale, unit, holds key); the criteria of
    # scenarios.CLAIM_CRITERIA, judged on blocks of 5 trials
    ("r1_endpoint_m", "R1 baseline block: mean endpoint <= 1 cm", 1e3, "mm", "r1_endpoint"),
    ("r1_cost_ratio", "R1 baseline block: median cost ratio to analytic <= 1.05", 1, "x",
     "r1_cost"),
    ("r3_first_gap_m", "R3 field trial 1: oracle gap >= 1 cm", 1e3, "mm", "r3_first_trial"),
    ("r3_last_endpoint_m", "R3 last field block: mean endpoint <= 5 mm", 1e3, "mm",
     "r3_last_endpoint"),
    ("r3_last_cost_over_oracle", "R3 last field block: median cost ratio to oracle <= 1.1", 1,
     "x", "r3_last_cost"),
    ("r3_last_gap_over_first", "R3 last field block: gap <= 25 % (LWPR-only 40 %) of trial 1",
     1e2, "%", "r3_last_gap"),
    ("r4_first_washout_prediction_error_m",
     "R4 washout 1 prediction error opposite to field 1's, >= 1 cm", 1e3, "mm", "r4_sign"),
    ("r4_last_over_first_washout", "R4 last washout block <= 30 % of washout 1", 1e2, "%",
     "r4_decay"),
]


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _claims_tables(data: dict) -> str:
    out = [f"Figures dated {data['date']} ({data['machine']}), code of commit ``{data['commit']}``.", ""]
    if data.get("note"):
        out += [data["note"], ""]
    for study in data["studies"]:
        res = study["output"]
        n = res["n_runs"]
        out += [_heading(study["title"], "-"), study.get("description", ""), "",
                f"Command: ``{study['command']}``", "",
                ".. list-table::", "   :header-rows: 1", "   :widths: 40 25 15", "",
                "   * - criterion", f"     - range over the {n} runs", "     - holds in"]
        for key, label, scale, unit, hold in CLAIM_ROWS:
            if key not in res["range"]:  # an output of an earlier version of the criteria
                out += [f"   * - {label}", "     - not in this output (earlier criteria)",
                        f"     - {res['holds_in_runs'].get(hold, '-')} of {n} (earlier "
                        "criterion)"]
                continue
            lo, hi = res["range"][key]
            held = res["holds_in_runs"][hold]
            fmt = (lambda v: f"{v:.4f}") if unit == "x" and hi < 10 else _fmt
            rng = f"{fmt(lo * scale)} ... {fmt(hi * scale)} {unit}"
            mark = f"{held} of {n}" + ("" if held == n else " (**not met**)")
            out += [f"   * - {label}", f"     - {rng}", f"     - {mark}"]
        if res.get("per_field"):
            holds = [h for *_, h in CLAIM_ROWS]
            holds = list(dict.fromkeys(holds))
            out += ["", ".. list-table:: Pass counts per field (runs passing / runs)",
                    "   :header-rows: 1", "", "   * - field"]
            out += [f"     - {h}" for h in holds]
            for field, pf in res["per_field"].items():
                out += [f"   * - {field}"]
                out += [f"     - {pf['holds'][h]} / {pf['n_runs']}" for h in holds]
        if not res.get("runs"):
            out += [""]
            continue
        out += ["", ".. list-table:: Runs", "   :header-rows: 1", "",
                "   * - seed", "     - field", "     - R3 last block gap [%]",
                "     - R4 decay [%]", "     - every claim"]
        for run in res["runs"]:
            every = "yes" if all(run["holds"].values()) else \
                "no: " + ", ".join(k for k, v in run["holds"].items() if not v)
            out += [f"   * - {run['seed']}", f"     - {run['field']}",
                    f"     - {_fmt(run['r3_last_gap_over_first'] * 100)}",
                    f"     - {_fmt(run['r4_last_over_first_washout'] * 100)}",
                    f"     - {every}"]
        out += [""]
    return "\n".join(out)


def generate_results_page() -> None:
    """Render ``docs/results/claims.json`` to ``_generated/claims.rst``.

    The file is ``{"date", "machine", "commit", "note" (optional), "studies": [...]}``;
    each study is ``{"title", "command", "description", "output"}`` where ``output`` is
    what ``benchmarks/adaptation_claims.py`` prints (``range``, ``holds_in_runs``,
    ``n_runs`` and, optionally, ``runs``).
    """
    data = json.loads((DOCS / "results" / "claims.json").read_text(encoding="utf-8"))
    _write(GENERATED / "claims.rst", _claims_tables(data))


# -- results schema: per-trial records ---------------------------------------------------
def _cell(text: str) -> str:
    """A list-table cell: continuation lines indented under the bullet."""
    text = " ".join(text.split()) or " "
    return text


def generate_trial_record_schema() -> None:
    """Table of ``scenarios.TrialRecord``'s fields (names, types and documented meaning)."""
    from numpydoc.docscrape import ClassDoc

    import scenarios

    cls = scenarios.TrialRecord

    doc = ClassDoc(cls, config={"show_class_members": False})
    described = {p.name.strip(): p for p in doc["Attributes"]}
    lines = [f"Generated from :class:`scenarios.TrialRecord` (its fields and their documented "
             "meaning).", "", ".. list-table::", "   :header-rows: 1", "   :widths: 25 20 55", "",
             "   * - key", "     - type", "     - meaning"]
    for f in dataclasses.fields(cls):
        p = described.get(f.name)
        ftype = p.type if p is not None and p.type else (
            f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type)))
        desc = " ".join(p.desc) if p is not None else ""
        ftype = _cell(str(ftype))
        ftype = f"``{ftype}``" if "`" not in ftype and ftype.strip() else ftype
        lines += [f"   * - ``{f.name}``", f"     - {ftype}", f"     - {_cell(desc)}"]
    _write(GENERATED / "trial_record.rst", "\n".join(lines) + "\n")


def generate_sweep_table_schema() -> None:
    """Columns of a sweep's table (``scenarios.sweep_table``): its own columns, the axes, and
    every ``scenarios.TrialRecord`` field (tuples split), from the dataclass."""
    import scenarios
    from scenarios._sweep_report import SWEEP_TABLE_COLUMNS

    lines = ["Generated from ``scenarios.sweep_table``'s own columns and the fields of "
             ":class:`scenarios.TrialRecord` (meanings in :doc:`results_schema`); a "
             "column exists if some record sets it.", "",
             ".. list-table::", "   :header-rows: 1", "   :widths: 30 70", "",
             "   * - column", "     - content"]
    for name, meaning in SWEEP_TABLE_COLUMNS.items():
        lines += [f"   * - ``{name}``", f"     - {meaning}"]
    lines += ["   * - one per axis", "     - the point's value of that axis, named by its "
              "dotted study key (``seed``, ``field``, ``learner.kind``, ...); lists and tables "
              "as JSON text"]
    for f in dataclasses.fields(scenarios.TrialRecord):
        t = f.type if isinstance(f.type, str) else str(f.type)
        if t.startswith("tuple["):
            names = f"``{f.name}_0``, ``{f.name}_1``, ..."
            what = "one column per entry of the record's tuple"
        else:
            names = f"``{f.name}``"
            what = "the record's value"
        lines += [f"   * - {names}", f"     - {what} (``{_cell(t)}``; empty where None)"]
    _write(GENERATED / "sweep_table.rst", "\n".join(lines) + "\n")


def extract_readme_example() -> None:
    """The README's solver example (the block tests/test_readme_example.py runs), for the
    solver page to include verbatim."""
    import re

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = re.search(r"<!-- section:solver -->(.*?)<!-- /section:solver -->", text, re.S)
    block = re.findall(r"```python\n(.*?)```", section.group(1), re.S)[0] if section else \
        "# (the README has no solver example)\n"
    _write(GENERATED / "readme_solver_example.py", block)


generate_api_pages()
generate_results_page()
generate_trial_record_schema()
generate_sweep_table_schema()
extract_readme_example()
