"""Reader for the ROS patrolling_sim ``.graph`` map format (SPEC section 1).

A file is whitespace-separated tokens: a header ``N width height resolution offset_x offset_y``,
then per vertex ``id x y num_neigh`` followed by ``num_neigh`` triples
``neighbour direction cost``. The graph is undirected; when the two directions of an edge list
different costs, ``asymmetric`` chooses which one the edge keeps (``min`` by default).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import numpy as np

from patrolrl.errors import InstanceError
from patrolrl.instances.generator import AttributeOptions, DeadlineMode, draw_attributes
from patrolrl.instances.instance import Instance, check_graph, make_instance

Asymmetric = Literal["min", "max", "mean"]


def parse_graph_text(text: str, source: str, asymmetric: Asymmetric = "min"):
    """Parse ``.graph`` text into ``(coords in metres, edges)``."""
    tokens = text.split()
    pos = 0

    def take(what: str, kind=float):
        nonlocal pos
        if pos >= len(tokens):
            raise InstanceError(source, f"unexpected end of file while reading {what}")
        tok = tokens[pos]
        pos += 1
        try:
            return kind(tok)
        except ValueError:
            raise InstanceError(source, f"expected a number for {what}, got {tok!r}") from None

    n = take("the vertex count", int)
    if n < 2:
        raise InstanceError(source, f"an instance needs at least 2 vertices, got {n}")
    _width, _height = take("the map width"), take("the map height")
    resolution, off_x, off_y = take("the resolution"), take("offset_x"), take("offset_y")
    coords = np.zeros((n, 2))
    seen: set[int] = set()
    costs: dict[tuple[int, int], list[float]] = {}
    for _ in range(n):
        vid = take("a vertex id", int)
        if not 0 <= vid < n:
            raise InstanceError(source, f"vertex id {vid} is out of range 0..{n - 1}")
        if vid in seen:
            raise InstanceError(source, f"vertex {vid} is defined twice")
        seen.add(vid)
        x, y = take(f"vertex {vid}'s x"), take(f"vertex {vid}'s y")
        coords[vid] = (x * resolution + off_x, y * resolution + off_y)
        for _ in range(take(f"vertex {vid}'s neighbour count", int)):
            nb = take(f"a neighbour of vertex {vid}", int)
            pos += 1  # the direction letter
            cost = take(f"the cost of edge {vid}-{nb}")
            if not 0 <= nb < n:
                raise InstanceError(source, f"vertex {vid} has an edge to unknown vertex {nb}")
            if nb == vid:
                raise InstanceError(source, f"vertex {vid} has an edge to itself")
            if not cost > 0:
                raise InstanceError(source, f"edge {vid}-{nb} has cost {cost:g}; costs must be > 0")
            costs.setdefault((min(vid, nb), max(vid, nb)), []).append(cost)
    if pos != len(tokens):
        raise InstanceError(source, f"unexpected extra data after the {n} vertices")
    merge = {"min": min, "max": max, "mean": lambda c: sum(c) / len(c)}[asymmetric]
    edges = np.array([[i, j, merge(c)] for (i, j), c in sorted(costs.items())], dtype=np.float64)
    return coords, edges.reshape(-1, 3)


def load_graph_map(
    path: str | os.PathLike[str],
    seed: int = 0,
    options: AttributeOptions = AttributeOptions(),
    asymmetric: Asymmetric = "min",
    name: str | None = None,
    deadlines: DeadlineMode = "scaled",
) -> Instance:
    """Load a ``.graph`` map and draw its attributes from ``seed``.

    ``deadlines="scaled"`` (the default, SPEC section 1) multiplies the deadline set by
    ``m / 27.3``, ``m`` the map's mean pairwise distance; ``"absolute"`` keeps it as it is.
    """
    source = str(path)
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise InstanceError(source, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InstanceError(source, f"cannot read ({exc})") from None
    coords, edges = parse_graph_text(text, source, asymmetric)
    k = coords.shape[0]
    check_graph(k, edges, source)  # before drawing attributes on it
    attrs = draw_attributes(edges, k, np.random.default_rng(seed), options, deadlines)
    return make_instance(
        edges=edges,
        coords=coords,
        name=name or f"{Path(path).stem}-seed{seed}",
        source=source,
        **attrs,
    )
