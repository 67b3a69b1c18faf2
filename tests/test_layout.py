"""The floors of CONTRIBUTING.md hold: imports point down only, no import circle between modules or between
packages, and no module outgrows 400 lines."""
import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "madrep"
# package -> packages it must never import (directly, at any depth of the module)
FORBIDDEN = {
    "train": ("madrep.eval", "madrep.cli", "madrep.experiments"),
    "eval": ("madrep.train", "madrep.cli", "madrep.experiments", "madrep.collect"),
    "models": ("madrep.data", "madrep.envs", "madrep.train", "madrep.eval", "madrep.cli"),
    "data": ("madrep.models", "madrep.train", "madrep.eval", "madrep.cli", "madrep.load", "madrep.envs"),
    "envs": ("madrep.models", "madrep.train", "madrep.eval", "madrep.cli", "madrep.load"),
    "algorithms": ("madrep.train", "madrep.eval", "madrep.cli"),
    "agents": ("madrep.train", "madrep.eval", "madrep.cli", "madrep.experiments"),
}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _import_nodes(tree: ast.AST):
    """Every import statement that can run: module level, in functions and classes, in try / if blocks;
    not those under ``if TYPE_CHECKING:`` (they never run, they only name types)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            yield from (n for child in node.orelse for n in _import_nodes(ast.Module(body=[child], type_ignores=[])))
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        yield from _import_nodes(node)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in ROOT.rglob("*.py")}


def _imports(path: Path) -> set[str]:
    """Absolute names of the modules ``path`` imports, relative imports resolved. ``from pkg import mod``
    names the module ``pkg.mod``, ``from pkg import name`` the package ``pkg`` (its ``__init__``), as
    ``import pkg.mod`` names only ``pkg.mod``."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in _import_nodes(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
            continue
        base = node.module or ""
        if node.level:
            up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
            base = ".".join(up + ([node.module] if node.module else []))
        subs = {f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in MODULES}
        out |= subs if len(subs) == len(node.names) else subs | {base}
    return {m for m in out if m}


def _owner(name: str) -> str | None:
    """The madrep module a dotted import name lands in (its longest prefix that is a module)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def module_graph() -> dict[str, set[str]]:
    """madrep module -> the madrep modules it imports. ``from madrep.data import Dataset`` is an edge to the
    package ``madrep.data`` (its ``__init__``), ``from madrep.data.dataset import Dataset`` one to the module."""
    graph = {}
    for name, path in MODULES.items():
        graph[name] = {o for m in _imports(path) if m.startswith("madrep") and (o := _owner(m)) and o != name}
    return graph


def package_of(module: str) -> str:
    """The unit a module belongs to for the package rule: its package (``madrep.agents.hrl`` for
    ``madrep/agents/hrl/workers.py``, the package itself for an ``__init__``); a top-level module
    (``madrep.load``, ``madrep.runs``, ...) is a unit of its own."""
    if MODULES[module].name == "__init__.py" or module.count(".") == 1:
        return module
    return module.rpartition(".")[0]


def package_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for a, targets in graph.items():
        out.setdefault(package_of(a), set()).update(package_of(b) for b in targets if package_of(b) != package_of(a))
    return out


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan, iterative), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def _edges(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    return [f"{a} -> {b}" for a in comp for b in sorted(graph[a]) if b in comp]


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_point_down(package):
    bad = [(p.name, m) for p in (ROOT / package).rglob("*.py") for m in _imports(p)
           if any(m == f or m.startswith(f + ".") for f in FORBIDDEN[package])]
    assert not bad, bad


def test_no_import_circle_between_modules():
    graph = module_graph()
    assert len(graph) == len(MODULES) > 100 and "madrep.load" in graph["madrep.algorithms.plan_dist"]  # the graph sees imports
    found = circles(graph)
    assert not found, [_edges(graph, c) for c in found]


def test_no_import_circle_between_packages():
    graph = package_graph(module_graph())
    assert {"madrep.data", "madrep.runs"} <= graph["madrep.load"]
    found = circles(graph)
    assert not found, [_edges(graph, c) for c in found]


def test_the_circle_check_sees_function_local_relative_and_package_imports(tmp_path, monkeypatch):
    """A circle made of a function-local import, a relative import and an import through a package's
    ``__init__`` is found; an import under ``if TYPE_CHECKING:`` is not an edge."""
    pkg = tmp_path / "madrep"
    (pkg / "a").mkdir(parents=True)
    (pkg / "b").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "__init__.py").write_text("from madrep.a.one import f\n")
    (pkg / "a" / "one.py").write_text("def f():\n    from madrep.b.two import g\n    return g\n")
    (pkg / "a" / "three.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from madrep.b import two\n")
    (pkg / "b" / "__init__.py").write_text("")
    (pkg / "b" / "two.py").write_text("from madrep import a\nfrom . import four\n")
    (pkg / "b" / "four.py").write_text("")
    here = sys.modules[__name__]
    monkeypatch.setattr(here, "ROOT", pkg)
    monkeypatch.setattr(here, "MODULES", {_module_name(p): p for p in pkg.rglob("*.py")})
    graph = module_graph()
    assert graph["madrep.b.two"] == {"madrep.a", "madrep.b.four"} and graph["madrep.a.three"] == set()
    assert circles(graph) == [["madrep.a", "madrep.a.one", "madrep.b.two"]]
    assert circles(package_graph(graph)) == [["madrep.a", "madrep.b"]]


def test_no_module_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in ROOT.rglob("*.py") if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long


def test_building_the_command_line_imports_no_torch():
    import subprocess
    import sys

    code = "import sys, madrep.cli; madrep.cli._register(); print(int('torch' in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "0"
