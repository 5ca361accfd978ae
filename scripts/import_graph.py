"""The import graph of patrolrl: every arrow that runs up the layers, and every cycle.

The layers, from the bottom: instances, game, training, patrollers, adversaries,
experiments, integrations, cli (docs/architecture.md). Imports inside functions count too.
Prints what it finds and exits 1 if there is any; ``--quiet`` prints only that.
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

LAYERS = (
    "instances",
    "game",
    "training",
    "patrollers",
    "adversaries",
    "experiments",
    "integrations",
    "cli",
)
ROOT = Path(__file__).resolve().parents[1] / "src" / "patrolrl"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    name = ".".join(("patrolrl", *parts))
    return name.removesuffix(".__init__")


def imports(root: Path = ROOT) -> dict[str, set[str]]:
    """Each module's imports of other patrolrl modules."""
    graph: dict[str, set[str]] = defaultdict(set)
    for path in sorted(root.rglob("*.py")):
        mod = module_name(path)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                if node.module.startswith("patrolrl"):
                    graph[mod].add(node.module)
            elif isinstance(node, ast.Import):
                graph[mod].update(a.name for a in node.names if a.name.startswith("patrolrl"))
    return graph


def layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else None


def upward(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """Imports of a higher layer."""
    out = []
    for mod, deps in graph.items():
        for dep in deps:
            lm, ld = layer(mod), layer(dep)
            if lm is not None and ld is not None and ld > lm:
                out.append((mod, dep))
    return sorted(out)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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
                found.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in sorted(set(graph) | {d for deps in graph.values() for d in deps}):
        if v not in index:
            visit(v)
    return found


def main() -> int:
    graph = imports()
    up, loops = upward(graph), cycles(graph)
    for a, b in up:
        print(f"up: {a} -> {b}")
    for loop in loops:
        print("cycle: " + " <-> ".join(loop))
    if "--quiet" not in sys.argv:
        print(f"{len(graph)} modules, {len(up)} arrows up, {len(loops)} cycles")
    return 1 if up or loops else 0


if __name__ == "__main__":
    sys.exit(main())
