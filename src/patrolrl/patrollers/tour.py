"""The Cyclic team's tour: a shortest closed tour of every vertex (a travelling-salesman
tour on the shortest-path distances, SPEC section 7).

Up to :data:`EXACT_LIMIT` vertices the tour is optimal: the symmetric TSP as an integer
program (one 0/1 variable per pair of vertices, two chosen pairs at every vertex), solved
by scipy's HiGHS (``scipy.optimize.milp``, with no optimality gap), with a
subtour-elimination cut added for every subtour of a solution until the solution is one
tour (the classical Dantzig-Fulkerson-Johnson scheme). The solve is bounded by work, not
time (:data:`NODE_LIMIT` branch-and-bound nodes per round, :data:`MAX_ROUNDS` rounds), so the
same instance gets the same tour on any machine. Larger instances, or a solve that reaches
those bounds, take networkx's Christofides tour refined by its threshold-accepting search
(seed 0), with a warning: it is often longer (``benchmarks/tour_lengths.py``: 1.02x to 1.23x
the shortest on four of the six bundled maps). Either way the tour starts at vertex 0.
"""

from __future__ import annotations

import warnings

import networkx as nx
import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

EXACT_LIMIT = 100  # vertices up to which the tour is proven shortest
NODE_LIMIT = 100_000  # branch-and-bound nodes of one round of the exact solve
MAX_ROUNDS = 200  # rounds of subtour cuts


def tour_length(d: np.ndarray, tour: list[int]) -> float:
    """The length of the closed tour ``tour`` on distances ``d``."""
    return float(sum(d[a, b] for a, b in zip(tour, tour[1:] + tour[:1], strict=True)))


def _from_vertex_0(tour: list[int]) -> list[int]:
    start = tour.index(0)
    return tour[start:] + tour[:start]


def shortest_tour(
    d: np.ndarray, node_limit: int = NODE_LIMIT, max_rounds: int = MAX_ROUNDS
) -> list[int] | None:
    """The shortest closed tour on the symmetric distances ``d`` (``n >= 3`` vertices), from
    vertex 0; None if HiGHS does not prove one within the bounds (module docstring)."""
    n = len(d)
    rows, cols = np.triu_indices(n, 1)
    pairs = len(rows)
    ends = np.concatenate([rows, cols])
    degree = coo_matrix((np.ones(2 * pairs), (ends, np.tile(np.arange(pairs), 2))), (n, pairs))
    constraints = [LinearConstraint(degree.tocsr(), 2, 2)]
    for _ in range(max_rounds):
        res = milp(
            d[rows, cols],
            constraints=constraints,
            integrality=np.ones(pairs),
            bounds=Bounds(0, 1),
            options={"node_limit": node_limit, "mip_rel_gap": 0.0},
        )
        if res.status != 0 or res.x is None:  # not proven optimal
            return None
        chosen = res.x > 0.5
        graph = coo_matrix((np.ones(chosen.sum()), (rows[chosen], cols[chosen])), (n, n))
        count, label = connected_components(graph, directed=False)
        if count == 1:
            return _walk(rows[chosen], cols[chosen], n)
        for c in range(count):  # at most |S| - 1 chosen pairs inside each subtour S
            inside = ((label[rows] == c) & (label[cols] == c)).astype(float)
            constraints.append(LinearConstraint(inside, 0, int((label == c).sum()) - 1))
    return None


def _walk(a: np.ndarray, b: np.ndarray, n: int) -> list[int]:
    """The tour through the ``n`` chosen pairs ``(a[i], b[i])``, from vertex 0."""
    nbrs: list[list[int]] = [[] for _ in range(n)]
    for i, j in zip(a.tolist(), b.tolist(), strict=True):
        nbrs[i].append(j)
        nbrs[j].append(i)
    tour, prev = [0], -1
    while len(tour) < n:
        here = tour[-1]
        step = nbrs[here][0] if nbrs[here][0] != prev else nbrs[here][1]
        prev = here
        tour.append(step)
    return tour


def heuristic_tour(d: np.ndarray) -> list[int]:
    """networkx's Christofides tour on ``d`` (``n >= 3`` vertices), refined by threshold
    accepting (seed 0), from vertex 0."""
    n = len(d)
    graph = nx.Graph()
    graph.add_nodes_from(range(n))
    graph.add_weighted_edges_from((i, j, float(d[i, j])) for i in range(n) for j in range(i + 1, n))
    cycle = nx.approximation.christofides(graph)
    cycle = nx.approximation.threshold_accepting_tsp(graph, cycle, seed=0)
    return _from_vertex_0(cycle[:-1])


def cyclic_tour(d: np.ndarray) -> list[int]:
    """The Cyclic team's tour of the vertices of ``d`` (module docstring), from vertex 0."""
    n = len(d)
    if n <= 3:  # one tour only (up to its direction)
        return list(range(n))
    exact = shortest_tour(d) if n <= EXACT_LIMIT else None
    if exact is not None:
        return exact
    why = f"over {EXACT_LIMIT} vertices" if n > EXACT_LIMIT else "no proof within its bounds"
    warnings.warn(f"Cyclic: {why}, so the tour is networkx's Christofides tour", stacklevel=2)
    return heuristic_tour(d)
