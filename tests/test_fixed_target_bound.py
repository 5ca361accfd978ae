"""``scripts/fixed_target_bound.py``: its covered sets and both bounds on hand-made
distances, where they can be counted."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("bound", ROOT / "scripts/fixed_target_bound.py")
bound = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bound)

# A line 0 -1- 1 -1- 2 -1- 3 (closure distances |i - j|), attack time 1.5 everywhere: a path
# from p reaches only a neighbour in time (the second vertex is 2 away).
LINE = np.abs(np.subtract.outer(np.arange(4), np.arange(4))).astype(float)


def test_covered_sets_on_a_line():
    sets = bound.covered_sets(LINE, np.full(4, 1.5), 1)
    assert sets == {frozenset({1}), frozenset({0, 1}), frozenset({1, 2})}
    # With more time the path 1 -> 0 -> 2 (times 1, 3) covers three of them.
    assert frozenset({0, 1, 2}) in bound.covered_sets(LINE, np.full(4, 3.0), 1)


def test_both_bounds_on_a_line():
    b = bound.bounds(LINE, np.full(4, 1.5))
    # At most two vertices of four per path; the worst target: pairs {0,1} and {2,3}
    # half the time each cover every vertex half the time.
    assert b["uniform_target"] == 0.5
    assert b["worst_target"] == pytest.approx(0.5)
    # Vertex 3 moved 10 away: a path covers it only from 3 itself, alone. So the patroller
    # gives {3} a share z, and {0, 1} and {1, 2} must each get z too (for 0 and for 2):
    # 3 z <= 1.
    far = LINE.copy()
    far[3, :3] = far[:3, 3] = 10.0
    tight = bound.bounds(far, np.full(4, 1.5))
    assert tight["worst_target"] == pytest.approx(1 / 3)
    assert tight["uniform_target"] == 0.5
