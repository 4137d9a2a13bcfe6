"""The package layers, read from the import graph of the source (every import, also
those inside functions): scenarios -> arm_models -> ilqg_ld, no import of another
package's private module, and no import cycle between modules."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ilqg_ld", "arm_models", "scenarios")  # lowest layer first
RANK = {name: i for i, name in enumerate(PACKAGES)}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(f): f for top in PACKAGES for f in sorted((ROOT / top).rglob("*.py"))}


def _resolve(module: str, is_package: bool, level: int, target: str | None) -> str:
    base = module.split(".") if is_package else module.split(".")[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def _lazy_exports(mods: dict[str, Path]) -> dict[str, str]:
    """``package.Name -> defining module`` from the packages' ``_EXPORTS`` tables."""
    out = {}
    for mod, path in mods.items():
        if path.name != "__init__.py":
            continue
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict)
                    and any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets)):
                for key, value in zip(node.value.keys, node.value.values):
                    out[f"{mod}.{key.value}"] = _resolve(mod, True, 1, value.value.lstrip("."))
    return out


def _imports(module: str, path: Path):
    """(imported module, line) for every import in ``path`` that names one of ours."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_package = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            target = (_resolve(module, is_package, node.level, node.module) if node.level
                      else node.module)
            for alias in node.names:
                yield f"{target}.{alias.name}", node.lineno


def _graph() -> tuple[dict[str, set[str]], list[tuple[str, str, str]]]:
    """Module -> modules it runs on import (lazy re-exports resolved to their defining
    module), and (module, imported module or public name, location) for every import."""
    mods = _modules()
    known = set(mods)
    lazy = _lazy_exports(mods)
    edges: dict[str, set[str]] = {m: set() for m in mods}
    where = []
    for mod, path in mods.items():
        for written, line in _imports(mod, path):
            if written.split(".")[0] not in RANK:
                continue
            target = written
            # an import of a.b.c also runs a and a.b: the edge goes to the deepest module we have
            while target not in known and target not in lazy and "." in target:
                target = target.rsplit(".", 1)[0]
            edges[mod].add(lazy.get(target, target))
            where.append((mod, target, f"{path.relative_to(ROOT)}:{line}"))
    return edges, where


def test_imports_run_downward_only():
    _, where = _graph()
    upward = [f"{loc} imports {tgt}" for mod, tgt, loc in where
              if RANK[tgt.split(".")[0]] > RANK[mod.split(".")[0]]]
    assert not upward, "\n".join(upward)


def test_no_package_imports_another_packages_private_module():
    _, where = _graph()
    private = [f"{loc} imports {tgt}" for mod, tgt, loc in where
               if tgt.split(".")[0] != mod.split(".")[0]
               and any(part.startswith("_") for part in tgt.split(".")[1:])]
    assert not private, "\n".join(private)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module, or a self-import (Tarjan)."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in edges.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    edges, _ = _graph()
    assert _cycles(edges) == []


@pytest.mark.parametrize("edges, expected", [
    ({"a": {"b"}, "b": {"a"}}, [["a", "b"]]),
    ({"a": {"b"}, "b": {"c"}, "c": set()}, []),
    ({"a": {"a"}}, [["a"]]),
])
def test_the_cycle_finder_finds_cycles(edges, expected):
    assert _cycles(edges) == expected


def test_the_graph_sees_function_level_and_relative_imports():
    edges, _ = _graph()
    # learners import siblings relatively; scenarios._setup imports arm_models' public
    # ReachCost inside a function, resolved through the lazy export to its module
    assert "ilqg_ld.learners._lwpr_state" in edges["ilqg_ld.learners._lwpr"]
    assert "arm_models._cost" in edges["scenarios._setup"]
