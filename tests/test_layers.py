"""The layers the tree shows: the library, the application layer (`service`), the tools, the command line.

A module imports only from its own layer or below, and no modules import each other in a circle, counting
imports inside functions and type-only ones (under ``TYPE_CHECKING``). Read from the source with `ast`,
so nothing is imported here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Layer of a package module by its dotted name: 0 the library, 1 the application layer and the tools
#: (neither imports the other), 2 the command line on top.
LAYERS = {"cubefilt_core.service": 1, "cubefilt_core.tools": 1, "cubefilt_core.cli": 2, "cubefilt_core.__main__": 2}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, package: str) -> set[str]:
    """Dotted names of the package's modules that `path` imports (any depth in the file)."""
    name = _module_name(path)
    here = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == package)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != package:
                continue
            # `from pkg import mod` names module pkg.mod (resolved in `_graph`); `from pkg.mod import f`, pkg.mod
            found.update(f"{target}.{a.name}" for a in node.names)
    return found


def _graph(package: str) -> dict[str, set[str]]:
    files = {_module_name(p): p for p in (ROOT / package).rglob("*.py")}
    graph = {}
    for name, path in files.items():
        targets = set()
        for target in _imports(path, package):
            while target and target not in files:  # `pkg.mod.Class` -> pkg.mod
                target = target.rpartition(".")[0]
            if target and target != name:
                targets.add(target)
        graph[name] = targets
    return graph


def _layer(name: str) -> int:
    for prefix, layer in LAYERS.items():
        if name == prefix or name.startswith(prefix + "."):
            return layer
    return 0


def _group(name: str) -> str:
    return next((p for p in LAYERS if name == p or name.startswith(p + ".")), "cubefilt_core")


def test_no_module_imports_from_a_layer_above_its_own():
    wrong = [f"{a} imports {b}" for a, targets in _graph("cubefilt_core").items() for b in targets
             if _layer(b) > _layer(a) or (_layer(b) == _layer(a) == 1 and _group(a) != _group(b))]
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("package", ["cubefilt_core", "addon"])
def test_no_import_circle(package):
    graph = _graph(package)
    state: dict[str, int] = {}
    circles = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                circles.append(" -> ".join(path[path.index(nxt):] + [node, nxt]) if nxt in path else f"{node} -> {nxt}")
            elif nxt not in state:
                visit(nxt, path + [node])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not circles, "\n".join(circles)


def test_the_layers_are_folders():
    assert (ROOT / "cubefilt_core" / "service" / "__init__.py").is_file()
    assert (ROOT / "cubefilt_core" / "tools" / "__init__.py").is_file()
    graph = _graph("cubefilt_core")
    assert "cubefilt_core.service.request" in graph and "cubefilt_core.tools.bench" in graph
