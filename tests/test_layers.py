"""The import graph of src/radioguide, read from the code: no cycle, the phantom apart.

Module-level and function-level imports alike (a lazy import is a dependency all the same).
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
# Packages that are not the product: the simulator, the phantom's sessions and studies, the CLI.
NOT_PRODUCT = {"sim", "phantom", "cli"}


def _modules() -> dict[str, Path]:
    files = {}
    for path in sorted((SRC / "radioguide").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return files


def import_graph() -> dict[str, set[str]]:
    """Module -> the radioguide modules (packages included) it imports anywhere in its code."""
    files = _modules()
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                # `from pkg import name`: the submodule pkg.name where there is one, else pkg
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base
                           for a in node.names]
            for target in targets:
                while target and target not in files:  # `import a.b.c` names a, a.b, a.b.c
                    target = target.rpartition(".")[0]
                if target and target != module:
                    graph[module].add(target)
    return graph


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one member (the cycles).

    Tarjan, R. (1972). Depth-first search and linear graph algorithms. SIAM J. Comput. 1(2).
    """
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_the_graph_is_read_from_the_code():
    graph = import_graph()  # known edges, so that an empty graph cannot pass the tests below
    assert "radioguide.runtime.frame" in graph["radioguide.runtime.pipeline"]
    assert "radioguide.sim" in graph["radioguide.phantom.demo"]
    assert "radioguide.learn.registry" in graph["radioguide.learn.checkpoint"]


def test_cycle_finder_finds_a_cycle():
    cycles = strongly_connected({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}})
    assert cycles == [["a", "b", "c"]]


def test_no_import_cycle_between_modules():
    assert strongly_connected(import_graph()) == []


def test_no_import_cycle_between_packages():
    graph = import_graph()
    packages: dict[str, set[str]] = {}
    for module, targets in graph.items():
        packages.setdefault(_package(module), set()).update(
            _package(t) for t in targets if _package(t) != _package(module))
    assert strongly_connected(packages) == []


def test_product_never_imports_the_phantom():
    offending = sorted(f"{m} -> {t}" for m, targets in import_graph().items()
                       if _package(m) not in NOT_PRODUCT
                       for t in targets if _package(t) in {"sim", "phantom"})
    assert offending == []
