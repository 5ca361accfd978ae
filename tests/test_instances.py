"""Instances: generation, the JSON format and its errors, .graph maps, networkx."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest
from support import SHARED

from patrolrl.errors import InstanceError
from patrolrl.instances import (
    example_maps,
    from_networkx,
    generate_instance,
    load_graph_map,
    load_instance,
    load_instance_json,
    to_networkx,
)
from patrolrl.instances.graphfile import parse_graph_text


def test_generator_is_deterministic_and_follows_the_rules():
    a, b = generate_instance(10, 3), generate_instance(10, 3)
    assert a == b and a != generate_instance(10, 4)
    assert a.num_vertices == 10
    assert len({tuple(c) for c in a.coords}) == 10
    assert np.all((a.coords >= 0) & (a.coords <= 49)) and np.all(a.coords == np.round(a.coords))
    assert np.all((a.values >= 1) & (a.values <= 2))
    m = a.mean_distance
    assert np.all(a.attack_times >= 1.2 * (m - m / 2)) and np.all(
        a.attack_times <= 1.2 * (m + m / 2)
    )
    assert a.subset.size == 5 and len(set(a.subset.tolist())) == 5
    assert a.preference.max() == pytest.approx(0.86) and a.preference.sum() == pytest.approx(1)
    assert np.sum(np.isclose(a.preference, 0.86)) == 1
    assert a.deadlines.tolist() == [100, 150, 200, 300]
    # Edge weights are Euclidean, the closure is the shortest-path metric.
    for i, j, w in a.edges.tolist():
        assert w == pytest.approx(np.hypot(*(a.coords[int(i)] - a.coords[int(j)])))
    d = a.dist
    assert np.allclose(d, d.T) and np.all(np.diag(d) == 0)
    assert np.all(d[:, :, None] <= d[:, None, :] + d[None, :, :].transpose(0, 2, 1) + 1e-9)


def test_complete_topology_and_degenerate_inputs():
    c = generate_instance(6, 1, "complete")
    assert c.edges.shape[0] == 15
    assert generate_instance(2, 0).edges.shape[0] == 1
    assert generate_instance(3, 5).num_vertices == 3


def test_json_round_trip_is_exact(tmp_path):
    for inst in (generate_instance(10, 0), load_instance("grid", seed=2)):
        path = inst.save(tmp_path / "inst.json")
        again = load_instance_json(path)
        assert again == inst
        assert np.array_equal(again.dist, inst.dist)
        assert again.save(tmp_path / "again.json").read_text() == path.read_text()


def _write(tmp_path, data, name="bad.json"):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return p


def _good():
    return generate_instance(4, 0).to_dict()


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: "{not json", "not valid JSON"),
        (lambda d: {k: v for k, v in d.items() if k != "values"}, "missing field 'values'"),
        (lambda d: d | {"edges": d["edges"] + [[0, 9, 1.0]]}, "unknown vertex 9"),
        (lambda d: d | {"edges": [[0, 1, 0.0]] + d["edges"][1:]}, "weight 0"),
        (lambda d: d | {"edges": [[0, 1, -2.0]] + d["edges"][1:]}, "weights must be > 0"),
        (lambda d: d | {"edges": [[0, 1, 1.0], [2, 3, 1.0]]}, "not connected"),
        (
            lambda d: (
                d
                | {
                    "values": [1.0],
                    "attack_times": [1.0],
                    "preference": [1.0],
                    "edges": [],
                    "subset": [],
                }
            ),
            "at least 2 vertices",
        ),
        (lambda d: d | {"preference": [0.5, 0.2, 0.2, 0.2]}, "preference sums to 1.1"),
        (lambda d: d | {"attack_times": [1.0, 2.0]}, "attack_times has 2 entries but values has 4"),
        (lambda d: d | {"subset": [7]}, "subset names vertex 7"),
        (lambda d: d | {"values": "abc"}, "values"),
        (lambda d: [1, 2], "expected a JSON object"),
    ],
)
def test_bad_files_get_one_clear_error(tmp_path, mutate, message):
    p = _write(tmp_path, mutate(_good()))
    with pytest.raises(InstanceError) as err:
        load_instance_json(p)
    text = str(err.value)
    assert str(p) in text and message in text and "\n" not in text


def test_missing_file_and_unknown_map():
    with pytest.raises(InstanceError, match="no such file"):
        load_instance("does/not/exist.json")
    with pytest.raises(InstanceError, match="not an example map"):
        load_instance("atlantis")


def test_bundled_maps_match_the_shared_ones():
    assert set(example_maps()) == {p.stem for p in (SHARED / "maps").glob("*.graph")}
    sizes = {
        "1r5": 12,
        "move_base_arena": 14,
        "grid": 25,
        "DIAG_labs": 27,
        "example": 29,
        "cumberland": 40,
    }
    for name, k in sizes.items():
        inst = load_instance(name, seed=0)
        assert inst.num_vertices == k
        assert inst == load_graph_map(
            SHARED / "maps" / f"{name}.graph", seed=0, name=f"{name}-seed0"
        )


def test_graph_format_details():
    text = "3 100 100 0.5 1.0 -1.0\n0 2 4 1 1 E 7\n1 4 4 2 0 W 7 2 N 9\n2 4 8 1 1 S 11\n"
    coords, edges = parse_graph_text(text, "t.graph")
    assert coords.tolist() == [[2.0, 1.0], [3.0, 1.0], [3.0, 3.0]]
    assert edges.tolist() == [[0, 1, 7], [1, 2, 9]]  # asymmetric 9/11: min by default
    assert parse_graph_text(text, "t.graph", asymmetric="max")[1].tolist()[1] == [1, 2, 11]
    with pytest.raises(InstanceError, match="t.graph: vertex 0 has an edge to unknown vertex 5"):
        parse_graph_text("2 1 1 1 0 0\n0 0 0 1 5 E 3\n1 0 0 0\n", "t.graph")
    with pytest.raises(InstanceError, match="unexpected end of file"):
        parse_graph_text("3 1 1 1 0 0\n0 0 0 1", "t.graph")


def test_disconnected_graph_file(tmp_path):
    p = _write(
        tmp_path,
        "4 1 1 1 0 0\n0 0 0 1 1 E 1\n1 0 0 1 0 W 1\n2 0 0 1 3 E 1\n3 0 0 1 2 W 1\n",
        "split.graph",
    )
    with pytest.raises(InstanceError, match="split.graph: the graph is not connected"):
        load_instance(p)


def test_networkx_round_trip_and_drawing():
    inst = generate_instance(7, 2)
    g = to_networkx(inst)
    assert from_networkx(g) == inst
    grid = nx.grid_2d_graph(3, 3)
    nx.set_edge_attributes(grid, 2.0, "weight")
    drawn = from_networkx(grid, seed=1)
    assert drawn.num_vertices == 9 and drawn.dist.max() == 8.0
    with pytest.raises(InstanceError, match="give a seed"):
        from_networkx(grid)
    g2 = nx.Graph()
    g2.add_edge(0, 1, weight=1.0)
    g2.add_node(2)
    with pytest.raises(InstanceError, match="not connected"):
        from_networkx(g2, seed=0)
