"""Conversion between :class:`Instance` and ``networkx`` graphs.

:func:`to_networkx` writes the instance onto a ``networkx.Graph``: edge attribute ``weight``,
node attributes ``value``, ``attack_time``, ``preference``, ``in_subset`` and ``pos``, graph
attribute ``deadlines``. :func:`from_networkx` reads such a graph back exactly; given any other
connected weighted graph and a ``seed``, it draws the attributes by the SPEC's rules instead.
A graph without a ``deadlines`` attribute gets the map rule: ``{100, 150, 200, 300} * m / 27.3``
(``deadlines="scaled"``), or the set as it is (``"absolute"``).
"""

from __future__ import annotations

import networkx as nx
import numpy as np

from patrolrl.errors import InstanceError
from patrolrl.instances.generator import (
    AttributeOptions,
    DeadlineMode,
    draw_attributes,
    map_deadlines,
)
from patrolrl.instances.instance import (
    Instance,
    _closure,
    _weight_matrix,
    check_graph,
    make_instance,
    mean_pairwise_distance,
)

_NODE_ATTRS = ("value", "attack_time", "preference")


def to_networkx(instance: Instance) -> nx.Graph:
    """The instance as an undirected weighted ``networkx.Graph`` with nodes ``0..K-1``."""
    g = nx.Graph(name=instance.name, deadlines=[float(d) for d in instance.deadlines])
    subset = set(int(i) for i in instance.subset)
    for i in range(instance.num_vertices):
        attrs = {
            "value": float(instance.values[i]),
            "attack_time": float(instance.attack_times[i]),
            "preference": float(instance.preference[i]),
            "in_subset": i in subset,
        }
        if instance.coords is not None:
            attrs["pos"] = tuple(float(c) for c in instance.coords[i])
        g.add_node(i, **attrs)
    for i, j, w in instance.edges.tolist():
        g.add_edge(int(i), int(j), weight=float(w))
    return g


def from_networkx(
    graph: nx.Graph,
    seed: int | None = None,
    options: AttributeOptions = AttributeOptions(),
    weight: str = "weight",
    name: str | None = None,
    deadlines: DeadlineMode = "scaled",
) -> Instance:
    """Build an instance from a connected undirected graph.

    Nodes are numbered in ``graph.nodes`` order. If every node carries ``value``,
    ``attack_time`` and ``preference`` (as :func:`to_networkx` writes them) and ``seed`` is
    None, the attributes are read; otherwise they are drawn from ``seed``. The graph attribute
    ``deadlines`` is the deadline set when present; without it, ``deadlines`` chooses between
    the scaled and the absolute set (SPEC section 1).
    """
    source = f"networkx graph {graph.name!r}" if graph.name else "networkx graph"
    if graph.is_directed():
        raise InstanceError(source, "the graph must be undirected")
    nodes = list(graph.nodes)
    index = {v: i for i, v in enumerate(nodes)}
    k = len(nodes)
    rows = []
    for u, v, data in graph.edges(data=True):
        if weight not in data:
            raise InstanceError(source, f"edge ({u!r}, {v!r}) has no {weight!r} attribute")
        rows.append([index[u], index[v], float(data[weight])])
    edges = np.array(rows, dtype=np.float64).reshape(-1, 3)
    if k < 2:
        raise InstanceError(source, f"an instance needs at least 2 vertices, got {k}")
    check_graph(k, edges, source)
    coords = None
    if all("pos" in graph.nodes[v] for v in nodes):
        coords = np.array([graph.nodes[v]["pos"] for v in nodes], dtype=np.float64)
    has_attrs = all(all(a in graph.nodes[v] for a in _NODE_ATTRS) for v in nodes)
    if seed is None and has_attrs:
        attrs = {
            "values": [graph.nodes[v]["value"] for v in nodes],
            "attack_times": [graph.nodes[v]["attack_time"] for v in nodes],
            "preference": [graph.nodes[v]["preference"] for v in nodes],
            "subset": [i for i, v in enumerate(nodes) if graph.nodes[v].get("in_subset", False)],
        }
    else:
        if seed is None:
            raise InstanceError(source, "the nodes carry no attributes; give a seed to draw them")
        attrs = draw_attributes(edges, k, np.random.default_rng(seed), options)
    if "deadlines" in graph.graph:
        attrs["deadlines"] = graph.graph["deadlines"]
    else:
        m = mean_pairwise_distance(_closure(_weight_matrix(k, edges)))
        attrs["deadlines"] = map_deadlines(m, deadlines, options.deadlines)
    return make_instance(
        edges=edges, coords=coords, name=name or graph.name or "graph", source=source, **attrs
    )
