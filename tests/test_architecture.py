"""The package's shape: imports run one way, with no cycles (``docs/architecture.md``).

Every import between the package's own modules counts, at the top of a module or inside a
function (a deferred import is still a dependency). The layers, from the bottom:

errors and input checks -> descriptions -> models -> controllers, result -> references,
simulation -> plots, viz -> scenario -> experiments, sweep -> cli

(see :data:`LAYERS`). A deferred import inside a function is still a dependency and is checked
the same way; so is an import under ``if TYPE_CHECKING:``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "tsmc_pin"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """module -> the package modules it imports (anywhere in its body)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    stem = ".".join(base + ([node.module] if node.module else []))
                else:
                    stem = node.module or ""
                targets = [stem] + [f"{stem}.{alias.name}" for alias in node.names]
            for target in targets:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target != name and target.startswith("tsmc_pin"):
                    graph[name].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in graph[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def _edges(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    return sorted((a, b) for a, targets in graph.items() for b in targets)


def test_no_import_cycles():
    graph = _imports()
    # A package's __init__ re-exports its modules, and its modules may import the package's
    # siblings through it: that is not a cycle of concepts. Fold each package into itself.
    folded: dict[str, set[str]] = {}
    for name, targets in graph.items():
        folded.setdefault(name, set())
        for target in targets:
            if not (target.startswith(name + ".") or name.startswith(target + ".")):
                folded[name].add(target)
    assert _cycles(folded) == []


#: The layers, bottom first: a part may import its own layer and the layers below it.
LAYERS = [
    # Errors and the checks every untrusted input goes through.
    {
        "_registry",
        "_text",
        "_types",
        "_version",
        "errors",
        "_validation",
        "_jit",
        "_jit_kernels",
        "bounds",
        "fileio",
        "outputs",
        "schema",
    },
    {"descriptions"},  # files -> a checked description
    {"models", "inspection", "testing"},  # a description -> dynamics
    {"controllers", "metrics", "result"},  # laws on a model; what a run records
    {"references", "simulation"},  # what to track; the closed loop
    {"plots", "viz"},  # showing a result
    {"scenario"},  # one run, assembled
    {"experiments", "sweep"},  # many runs
    {"cli"},
]


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


@pytest.mark.parametrize("level", range(len(LAYERS)))
def test_layers_import_only_downwards(level):
    below = set().union(*LAYERS[: level + 1])
    graph = _imports()
    wrong = [
        (a, b)
        for a, b in _edges(graph)
        if _part(a) in LAYERS[level] and _part(b) and _part(b) not in below
    ]
    assert wrong == []


def test_nothing_but_the_entry_points_imports_the_cli():
    graph = _imports()
    users = sorted(a for a, b in _edges(graph) if _part(b) == "cli" and _part(a) != "cli")
    assert users == ["tsmc_pin.__main__"]


def test_every_part_of_the_package_has_a_layer():
    parts = {_part(module) for module in _imports()} - {"", "__main__"}
    placed = set().union(*LAYERS)
    assert sorted(parts - placed) == []
    assert sorted(placed - parts) == []
