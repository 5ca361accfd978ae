"""Instance generation (SPEC section 1): random points on a grid, a topology, and the attributes.

Everything here uses numpy's ``Generator`` only, so the same ``(K, seed, options)`` gives the
same instance on every machine. :func:`draw_attributes` is shared by the generator, the
``.graph`` map loader and the networkx converter: given a connected graph it draws values,
attack times, MISA's subset and PA's preference, in that order, from one generator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.spatial import Delaunay, QhullError

from patrolrl.errors import PatrolError
from patrolrl.instances.instance import (
    DEFAULT_DEADLINES,
    Instance,
    _closure,
    _weight_matrix,
    make_instance,
    mean_pairwise_distance,
)

Topology = Literal["delaunay", "complete"]
DeadlineMode = Literal["scaled", "absolute"]
DEADLINE_MODES: tuple[str, ...] = ("scaled", "absolute")
GRID_SIZE = 50
# Mean of m over generated 10-vertex instances (SPEC section 1: sd 3.5 over 200 seeds). Maps
# scale the deadline set by m / REFERENCE_MEAN_DISTANCE, so that the first attack comes after
# as many moves as on the paper's instances.
REFERENCE_MEAN_DISTANCE = 27.3


@dataclass(frozen=True)
class AttributeOptions:
    """How attributes are drawn for a graph.

    ``attack_factor`` (k) and ``attack_spread`` (L) give attack times
    ``a_i = k * U(m - m/L, m + m/L)`` with ``m`` the mean pairwise distance.
    ``preferred_mass`` is the probability PA puts on its preferred vertex.
    """

    attack_factor: float = 1.2
    attack_spread: float = 2.0
    value_low: float = 1.0
    value_high: float = 2.0
    preferred_mass: float = 0.86
    deadlines: tuple[float, ...] = DEFAULT_DEADLINES


def check_deadline_mode(mode: str, option: str = "--deadlines") -> DeadlineMode:
    """``mode`` if it is ``scaled`` or ``absolute``; a one-line error naming ``option`` if not."""
    if mode not in DEADLINE_MODES:
        raise PatrolError(f"{option}: unknown mode {mode!r} (scaled or absolute)")
    return mode  # type: ignore[return-value]


def map_deadlines(
    mean_distance: float,
    mode: DeadlineMode = "scaled",
    base: tuple[float, ...] = DEFAULT_DEADLINES,
) -> np.ndarray:
    """The deadline set of a map or networkx graph whose mean pairwise distance is ``m``.

    ``scaled`` (the SPEC's default for maps) is ``base * m / 27.3``; ``absolute`` is ``base``.
    """
    check_deadline_mode(mode, "deadlines")
    factor = mean_distance / REFERENCE_MEAN_DISTANCE if mode == "scaled" else 1.0
    return np.asarray(base, dtype=np.float64) * factor


def draw_attributes(
    edges: np.ndarray,
    num_vertices: int,
    rng: np.random.Generator,
    options: AttributeOptions = AttributeOptions(),
    deadlines: DeadlineMode = "absolute",
) -> dict[str, np.ndarray]:
    """Draw values, attack times, subset and preference for a connected graph (SPEC 1.4-1.8).

    ``deadlines`` is ``absolute`` for generated instances (``options.deadlines`` as it is) and
    ``scaled`` for maps and networkx graphs (``options.deadlines * m / 27.3``, SPEC section 1).
    """
    k = num_vertices
    dist = _closure(_weight_matrix(k, edges))
    values = rng.uniform(options.value_low, options.value_high, size=k)
    m = mean_pairwise_distance(dist)
    spread = m / options.attack_spread
    attack_times = options.attack_factor * rng.uniform(m - spread, m + spread, size=k)
    subset = np.sort(rng.choice(k, size=k // 2, replace=False))
    preferred = int(rng.integers(k))
    rest = rng.dirichlet(np.ones(k - 1)) * (1.0 - options.preferred_mass)
    preference = np.insert(rest, preferred, options.preferred_mass)
    return {
        "values": values,
        "attack_times": attack_times,
        "subset": subset,
        "preference": preference,
        "deadlines": map_deadlines(m, deadlines, options.deadlines),
    }


def _delaunay_edges(points: np.ndarray) -> set[tuple[int, int]]:
    k = points.shape[0]
    if k == 2:
        return {(0, 1)}
    try:
        tri = Delaunay(points)
    except QhullError:
        # Collinear points: the triangulation degenerates to the path along the line.
        direction = points[-1] - points[0]
        order = np.argsort(points @ direction, kind="stable")
        return {tuple(sorted((int(a), int(b)))) for a, b in zip(order[:-1], order[1:], strict=True)}
    pairs: set[tuple[int, int]] = set()
    for simplex in tri.simplices:
        for a in range(3):
            for b in range(a + 1, 3):
                i, j = int(simplex[a]), int(simplex[b])
                pairs.add((min(i, j), max(i, j)))
    return pairs


def generate_instance(
    num_vertices: int = 10,
    seed: int = 0,
    topology: Topology = "delaunay",
    options: AttributeOptions = AttributeOptions(),
    name: str | None = None,
) -> Instance:
    """Generate the random instance of SPEC section 1 for ``(K, seed, topology, options)``."""
    k = int(num_vertices)
    if k < 2:
        raise PatrolError(f"--vertices: an instance needs at least 2 vertices, got {k}")
    if k > GRID_SIZE * GRID_SIZE:
        raise PatrolError(f"--vertices: at most {GRID_SIZE * GRID_SIZE} vertices fit the grid")
    if topology not in ("delaunay", "complete"):
        raise PatrolError(f"--topology: unknown topology {topology!r} (delaunay or complete)")
    rng = np.random.default_rng(seed)
    cells = rng.choice(GRID_SIZE * GRID_SIZE, size=k, replace=False)
    points = np.stack([cells % GRID_SIZE, cells // GRID_SIZE], axis=1).astype(np.float64)
    if topology == "complete":
        pairs = {(i, j) for i in range(k) for j in range(i + 1, k)}
    else:
        pairs = _delaunay_edges(points)
    edges = np.array(
        [[i, j, float(np.hypot(*(points[i] - points[j])))] for i, j in sorted(pairs)],
        dtype=np.float64,
    )
    attrs = draw_attributes(edges, k, rng, options)
    return make_instance(
        edges=edges,
        coords=points,
        name=name or f"{topology}-{k}-seed{seed}",
        source=f"generated instance (K={k}, seed={seed})",
        **attrs,
    )
