"""The house rules of docs/architecture.md: every import points down the layers, no two
modules import each other round a loop, and no module of the package passes 400 lines."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _checker():
    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "scripts/import_graph.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_import_points_down_and_none_loops():
    graph = _checker()
    imports = graph.imports()
    assert "patrolrl.game.env" in imports and len(imports) > 50  # it read the package
    assert graph.upward(imports) == []
    assert graph.cycles(imports) == []


def test_the_checker_finds_an_arrow_up_and_a_cycle():
    graph = _checker()
    made = {
        "patrolrl.game.a": {"patrolrl.training.b"},
        "patrolrl.training.b": {"patrolrl.game.a"},
    }
    assert graph.upward(made) == [("patrolrl.game.a", "patrolrl.training.b")]
    assert graph.cycles(made) == [["patrolrl.game.a", "patrolrl.training.b"]]


def test_no_module_passes_400_lines():
    long = {
        str(p.relative_to(ROOT)): n
        for p in (ROOT / "src").rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 400
    }
    assert long == {}
