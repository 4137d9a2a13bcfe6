"""Every public name documents itself, and documents every parameter it takes.

Walks the public namespaces (``__all__`` of ``ilqg_ld``, ``scenarios.plotting``,
``arm_models`` and ``scenarios``), resolves each name and, for classes, the
public members defined in the class or one of its project base classes, then
checks that

- each function, class, method, property, classmethod and staticmethod has a
  docstring;
- each callable whose docstring is more than a one-line summary and whose
  signature takes parameters (besides ``self``/``cls``) has a numpydoc
  ``Parameters`` section with an entry for every parameter (``name :``, a
  combined ``a, b :``, ``*args``, ``**kwargs``/``**options``). For classes the
  constructor parameters may instead be listed under ``Attributes`` (the
  dataclasses document their fields there).

The parsing is deliberately simple (section header underlined with dashes,
entries at the section's base indentation); it is a lint, not a numpydoc
validator. Resolving names imports only what the lazy exports import.
"""
from __future__ import annotations

import enum
import importlib
import inspect
import re

import pytest

NAMESPACES = ("ilqg_ld", "scenarios.plotting", "arm_models", "scenarios")
PROJECT_PACKAGES = ("ilqg_ld", "arm_models", "scenarios")

# (qualified name) -> why the Parameters check does not apply. Keep this short;
# it is empty now (the Learner protocol documents its stubs like any method).
PARAMETERS_NOT_APPLICABLE: dict[str, str] = {}

_SECTION = re.compile(r"^(?P<title>[A-Z][A-Za-z ]+)\n(?P<rule>-{3,})\s*$", re.MULTILINE)


def _is_project(obj) -> bool:
    module = getattr(obj, "__module__", None) or ""
    return module.split(".")[0] in PROJECT_PACKAGES


def _members(cls):
    """Public (name, kind, function-or-property) defined in cls or project bases."""
    seen = set()
    for klass in cls.__mro__:
        if not _is_project(klass):
            continue
        for name, raw in vars(klass).items():
            if name.startswith("_") or name in seen:
                continue
            if isinstance(raw, property):
                kind = "property"
            elif isinstance(raw, staticmethod):
                kind = "staticmethod"
            elif isinstance(raw, classmethod):
                kind = "classmethod"
            elif inspect.isfunction(raw):
                kind = "method"
            else:
                continue  # class attributes, dataclass defaults, enum members
            seen.add(name)
            yield f"{klass.__module__}.{klass.__qualname__}.{name}", kind, raw


def _collect():
    """(qualified name, kind, object) for every public documented item."""
    items = {}
    for ns in NAMESPACES:
        module = importlib.import_module(ns)
        for name in module.__all__:
            if name.startswith("_"):
                continue
            obj = getattr(module, name)
            qual = f"{ns}.{name}"
            if inspect.isclass(obj):
                items[qual] = ("class", obj)
                if issubclass(obj, enum.Enum):
                    continue
                for member, kind, raw in _members(obj):
                    items.setdefault(member, (kind, raw))
            elif callable(obj):
                items[qual] = ("function", obj)
            # constants (arrays, dicts, floats) cannot carry their own docstring
    return sorted(items.items())


ITEMS = _collect()


def _doc(kind, obj) -> str | None:
    if kind == "property":
        obj = obj.fget
    elif kind in ("staticmethod", "classmethod"):
        obj = obj.__func__
    doc = obj.__doc__  # not inspect.getdoc: an inherited docstring does not count
    if kind == "class" and doc and doc.startswith(f"{obj.__name__}(") and "\n" not in doc:
        return None  # the signature that dataclass/NamedTuple write when there is none
    return doc and inspect.cleandoc(doc)


def _parameters(kind, obj):
    """Signature parameters that the docstring must list."""
    if kind == "property":
        return []
    if kind == "class":
        if issubclass(obj, enum.Enum) or getattr(obj, "_is_protocol", False):
            return []
        try:
            params = list(inspect.signature(obj).parameters.values())
        except (TypeError, ValueError):
            return []
    else:
        func = obj.__func__ if kind in ("staticmethod", "classmethod") else obj
        params = list(inspect.signature(func).parameters.values())
        if kind in ("method", "classmethod") and params:
            params = params[1:]  # self / cls
    # leading-underscore keywords are private plumbing, not API
    return [p for p in params if not p.name.startswith("_")]


def _section_entries(doc: str, title: str) -> set[str] | None:
    """Names listed in a numpydoc section, or None if the section is absent."""
    headers = list(_SECTION.finditer(doc))
    for i, match in enumerate(headers):
        if match.group("title").strip() != title:
            continue
        end = headers[i + 1].start() if i + 1 < len(headers) else len(doc)
        body = doc[match.end():end].splitlines()
        names = set()
        for line in body:
            if not line.strip() or line[:1].isspace():
                continue  # blank or description line
            head = line.split(" :", 1)[0] if " :" in line else line.rstrip(":")
            for part in head.split(","):
                names.add(part.strip())
        return names
    return None


def _accepted_names(param) -> set[str]:
    if param.kind is inspect.Parameter.VAR_POSITIONAL:
        return {f"*{param.name}", param.name, "*args"}
    if param.kind is inspect.Parameter.VAR_KEYWORD:
        return {f"**{param.name}", param.name, "**kwargs", "**options"}
    return {param.name}


@pytest.mark.parametrize("qualname,entry", ITEMS, ids=[q for q, _ in ITEMS])
def test_has_docstring(qualname, entry):
    kind, obj = entry
    doc = _doc(kind, obj)
    assert doc and doc.strip(), f"{qualname} ({kind}) has no docstring"


def _parameter_problems(qualname, kind, obj) -> list[str]:
    """Why the docstring's Parameters section is incomplete (empty if it is not)."""
    doc = _doc(kind, obj) or ""
    params = _parameters(kind, obj)
    if not params or "\n" not in doc.strip():
        return []  # no parameters, or a one-line summary only
    listed = _section_entries(doc, "Parameters")
    if kind == "class":
        attributes = _section_entries(doc, "Attributes")
        if listed is None and attributes is None:
            return [f"{qualname} documents neither Parameters nor Attributes"]
        listed = (listed or set()) | (attributes or set())
    if listed is None:
        return [f"{qualname} has no numpydoc 'Parameters' section"]
    missing = [p.name for p in params if not (_accepted_names(p) & listed)]
    return [f"{qualname}: parameters not documented: {missing}"] if missing else []


@pytest.mark.parametrize("qualname,entry", ITEMS, ids=[q for q, _ in ITEMS])
def test_parameters_documented(qualname, entry):
    kind, obj = entry
    if qualname in PARAMETERS_NOT_APPLICABLE:
        pytest.skip(PARAMETERS_NOT_APPLICABLE[qualname])
    problems = _parameter_problems(qualname, kind, obj)
    assert not problems, problems[0]


def test_checker_flags_incomplete_docstrings():
    def undocumented(a, b, *args, _private=None, **kwargs):
        """Summary.

        Parameters
        ----------
        a : float
            Documented [m].
        *args
            Documented.
        """

    def no_section(a):
        """Summary.

        More text but no Parameters section.
        """

    def one_liner(a):
        """Only a summary: no section required."""

    def complete(a, b, **options):
        """Summary.

        Parameters
        ----------
        a, b : float
            Lengths [m].
        **options
            Forwarded.
        """

    assert _parameter_problems("f", "function", undocumented) == [
        "f: parameters not documented: ['b', 'kwargs']"]
    assert "no numpydoc 'Parameters'" in _parameter_problems("g", "function", no_section)[0]
    assert _parameter_problems("h", "function", one_liner) == []
    assert _parameter_problems("c", "function", complete) == []


def test_walk_finds_the_public_api():
    # guards the walk itself: if resolution silently dropped names the
    # checks above would pass vacuously
    names = {q for q, _ in ITEMS}
    assert "ilqg_ld.solve" in names
    assert "ilqg_ld.learners._lwpr.LWPR.predict_jacobian" in names
    assert "ilqg_ld.learners._lwpr.LWPR.n_features_in_" in names
    assert "ilqg_ld._learned.Learner.predict" in names
    assert "arm_models._fields.CurlField.is_null" in names
    assert "scenarios.plotting.plot_arm" in names
    assert "scenarios.run_adaptation" in names
    assert len(names) > 80


def test_section_parser():
    doc = inspect.cleandoc(
        """Summary.

        Parameters
        ----------
        a, b : float
            Two numbers [m].
        c
            No type.
        **kwargs
            Forwarded.

        Returns
        -------
        out : float
        """
    )
    assert _section_entries(doc, "Parameters") == {"a", "b", "c", "**kwargs"}
    assert _section_entries(doc, "Returns") == {"out"}
    assert _section_entries(doc, "Raises") is None
