"""The layering rules of docs/design.md, checked on the source: every module's imports (module
level and inside functions alike) are read with ``ast`` and judged against the layers, and the
import graph among the project's modules must have no cycle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("scenes", "metrics", "realtime", "reference", "groovebench", "reports")

# package -> the packages it must never import (docs/design.md, "Layering rules")
FORBIDDEN = {
    "scenes": {"realtime", "reference", "groovebench", "reports"},
    "metrics": {"realtime", "reference", "groovebench", "reports"},
    "realtime": {"reference", "groovebench", "reports"},
    "reference": {"realtime", "groovebench", "reports"},
    "reports": {"groovebench", "realtime", "reference"},
    "groovebench": set(),
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _dynamic_import(node: ast.AST) -> str | None:
    """The module a call ``importlib.import_module("a.b")`` or ``__import__("a.b")`` names (a
    constant string; a computed name cannot be read and is refused by the test below), else None."""
    if not isinstance(node, ast.Call) or not node.args:
        return None
    func = node.func
    called = (func.attr if isinstance(func, ast.Attribute) and isinstance(func.value, ast.Name)
              and func.value.id == "importlib" else func.id if isinstance(func, ast.Name) else None)
    if called not in ("import_module", "__import__"):
        return None
    first = node.args[0]
    return first.value if isinstance(first, ast.Constant) and isinstance(first.value, str) else "<computed>"


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules ``name`` imports, anywhere in its body, by statement or through
    ``importlib.import_module`` / ``__import__`` (an import the statements alone would hide, as the
    registry once imported the list of techniques that imports it). ``from a import b`` names the
    module ``a.b`` where that is a module, else ``a``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    base = name.split(".") if is_package else name.split(".")[:-1]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                stem = base[: len(base) - node.level + 1] if node.level > 1 else base
                prefix = ".".join(stem + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            targets = [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in known else prefix for a in node.names]
        elif _dynamic_import(node):
            targets = [_dynamic_import(node)]
        else:
            continue
        for target in targets:
            # the innermost project module the import names (a.b.c -> a.b if a.b.c is no module)
            parts = target.split(".")
            while parts and ".".join(parts) not in known:
                parts.pop()
            if parts and ".".join(parts) != name:
                found.add(".".join(parts))
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    known = set(modules)
    return {name: _imports(name, path, known) for name, path in modules.items()}


def test_the_walker_sees_function_level_and_relative_imports(tmp_path):
    # The checker itself: an import inside a function and a relative one both count.
    known = {"pkg", "pkg.a", "pkg.b", "other"}
    source = tmp_path / "a.py"
    source.write_text("from . import b\n\ndef f():\n    import other\n")
    assert _imports("pkg.a", source, known) == {"pkg.b", "other"}


def test_the_walker_sees_imports_through_importlib(tmp_path):
    # A module made by importlib is an import like any other: a cycle through it is a cycle.
    known = {"pkg", "pkg.a", "pkg.b", "pkg.c"}
    source = tmp_path / "a.py"
    source.write_text("import importlib\nfrom importlib import import_module\n\ndef f():\n"
                      "    importlib.import_module('pkg.b')\n    import_module('pkg.c')\n")
    assert _imports("pkg.a", source, known) == {"pkg.b", "pkg.c"}
    assert _cycles({"pkg.a": _imports("pkg.a", source, known), "pkg.b": {"pkg.a"}}) == [["pkg.a", "pkg.b"]]


def test_no_module_imports_a_computed_name():
    # a name built at run time cannot be checked against the layers
    computed = [name for name, path in sorted(_modules().items())
                for node in ast.walk(ast.parse(path.read_text())) if _dynamic_import(node) == "<computed>"]
    assert not computed, f"modules importing a computed name: {computed}"


def test_every_package_keeps_to_its_layer():
    broken = [f"{name} imports {target}"
              for name, targets in sorted(_graph().items())
              for target in sorted(targets)
              if target.split(".")[0] in FORBIDDEN[name.split(".")[0]]]
    assert not broken, "layer rules broken (docs/design.md):\n" + "\n".join(broken)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycle(package):
    # ``from realtime import x`` names the module realtime.x where x is one, so a package's
    # __init__ re-exporting its modules makes no false cycle.
    graph = _graph()
    cycles = [c for c in _cycles(graph) if c[0].split(".")[0] == package]
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_registry_is_reached_through_the_list_of_techniques():
    # realtime.registry is filled by the technique modules that import it; outside realtime/ (the
    # pipeline, the studies, the tests, the scripts) its names come from realtime.techniques,
    # which imports every built-in first, so no caller sees a half-filled registry.
    known = set(_modules())
    callers = {**{n: p for n, p in _modules().items() if not n.startswith("realtime")},
               **{_module_name(p): p for folder in ("tests", "scripts") for p in sorted((ROOT / folder).rglob("*.py"))}}
    broken = sorted(name for name, path in callers.items() if "realtime.registry" in _imports(name, path, known))
    assert not broken, f"import realtime.registry's names from realtime.techniques: {broken}"


def test_the_pipeline_imports_no_study():
    # groovebench/ is the pipeline (compare, judge, baselines, the pytest plugin) with the studies
    # on top in groovebench/studies/; only the CLI, which dispatches to every study, may reach up.
    broken = [f"{name} imports {target}"
              for name, targets in sorted(_graph().items())
              if name.startswith("groovebench") and not name.startswith("groovebench.studies")
              and name != "groovebench.cli"
              for target in sorted(targets) if target.startswith("groovebench.studies")]
    assert not broken, "the pipeline imports a study (docs/design.md):\n" + "\n".join(broken)
