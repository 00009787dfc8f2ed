"""The package's import graph: no circles between modules, and the layers import one way.

Every import counts, the lazy ones inside functions too (a lazy import only hides a circle). Read from the
source with ``ast`` (nothing is imported), so the test is fast and checks what the code says.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jaxsoft"

#: Layers from the bottom up: a module may import its own layer and the layers below it.
LAYERS = [
    {"_errors", "_types", "_io", "_values", "_resources", "_plots", "_parallel", "_early_signals"},
    {"plants"},
    {"controllers"},
    {"loop"},
    {"learn", "recordings"},
    {"identify"},
    {"studies", "bench"},
    {"cli", "__init__", "__main__"},
]


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


@functools.lru_cache(maxsize=1)
def _modules() -> dict[str, set[str]]:
    """``module -> modules of jaxsoft it imports`` (``from pkg import name`` counts as ``pkg.name`` when
    that is a module, else ``pkg``)."""
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        deps: set[str] = set()
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(name, path.name == "__init__.py", node)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in files:
                    t = t.rpartition(".")[0]
                if t and t.startswith("jaxsoft") and t != name:
                    deps.add(t)
        graph[name] = deps
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _is_package_init(graph_key: str) -> bool:
    return (PACKAGE.parent / Path(*graph_key.split(".")) / "__init__.py").exists()


def _layer(module: str) -> int:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else "__init__"
    for i, layer in enumerate(LAYERS):
        if top in layer:
            return i
    raise AssertionError(f"module {module} is in no layer: add its folder to LAYERS")


def test_reader_finds_the_known_edges():
    graph = _modules()
    assert "jaxsoft.controllers._lstm_cell" in graph["jaxsoft.controllers._lstm_stream"]
    assert "jaxsoft.loop._closed_loop" in graph["jaxsoft.loop._engine"]
    # a lazy import inside a function is an edge too
    assert "jaxsoft.controllers._lstm_stream" in graph["jaxsoft.controllers._lstm"]


def test_cycle_finder_finds_a_planted_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circles_between_modules():
    graph = _modules()
    # A package's __init__ re-exports its modules (an edge down into its own folder); a module that imports
    # through its package's __init__ would loop back, so such re-export edges are left out of the search.
    pruned = {m: {d for d in deps if not (_is_package_init(d) and m.startswith(d + "."))}
              for m, deps in graph.items()}
    assert _cycles(pruned) == []


@pytest.mark.parametrize("module", sorted(_modules()))
def test_layers_import_one_way(module):
    graph = _modules()
    up = sorted(d for d in graph[module] if _layer(d) > _layer(module))
    assert up == [], f"{module} imports from a layer above it: {up}"
