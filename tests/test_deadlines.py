"""Deadlines that scale with a map (SPEC section 1): D = {100, 150, 200, 300} * m / 27.3."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest
from test_cli import run

from patrolrl.errors import PatrolError
from patrolrl.experiments.evaluate import evaluate
from patrolrl.game import make_params
from patrolrl.instances import (
    from_networkx,
    generate_instance,
    load_graph_map,
    load_instance,
    load_instance_json,
    map_deadlines,
    to_networkx,
)
from patrolrl.patrollers import max_idleness_patroller

# A path 0 -10- 1 -20- 2: the pairwise distances are 10, 30 and 20, so m = 20.
PATH_MAP = "3 100 100 1 0 0\n0 0 0 1 1 E 10\n1 10 0 2 0 W 10 2 E 20\n2 30 0 1 1 W 20\n"
SCALED = [100 * 20 / 27.3, 150 * 20 / 27.3, 200 * 20 / 27.3, 300 * 20 / 27.3]


@pytest.fixture
def path_map(tmp_path):
    p = tmp_path / "path.graph"
    p.write_text(PATH_MAP)
    return p


def test_a_map_gets_the_scaled_set_by_default(path_map):
    inst = load_graph_map(path_map, seed=0)
    assert inst.mean_distance == pytest.approx(20.0)
    assert inst.deadlines.tolist() == pytest.approx(SCALED, rel=1e-12)
    assert load_instance(path_map).deadlines.tolist() == pytest.approx(SCALED, rel=1e-12)


def test_the_absolute_option_keeps_the_set(path_map):
    assert load_graph_map(path_map, deadlines="absolute").deadlines.tolist() == [100, 150, 200, 300]
    assert load_instance(path_map, deadlines="absolute").deadlines.tolist() == [
        100,
        150,
        200,
        300,
    ]
    # Only the deadlines change: the attributes come from the same draws.
    a, s = load_graph_map(path_map, deadlines="absolute"), load_graph_map(path_map)
    assert np.array_equal(a.values, s.values) and np.array_equal(a.attack_times, s.attack_times)
    with pytest.raises(PatrolError, match="unknown mode 'relative'"):
        load_instance(path_map, deadlines="relative")  # type: ignore[arg-type]


def test_generated_instances_stay_absolute():
    assert generate_instance(10, 0).deadlines.tolist() == [100, 150, 200, 300]
    assert map_deadlines(27.3).tolist() == pytest.approx([100, 150, 200, 300])


def test_networkx_graph_with_and_without_the_attribute():
    g = nx.Graph()
    g.add_edge("a", "b", weight=10.0)
    g.add_edge("b", "c", weight=20.0)
    assert from_networkx(g, seed=0).deadlines.tolist() == pytest.approx(SCALED, rel=1e-12)
    assert from_networkx(g, seed=0, deadlines="absolute").deadlines.tolist() == [
        100,
        150,
        200,
        300,
    ]
    g.graph["deadlines"] = [7.0, 9.0]
    assert from_networkx(g, seed=0).deadlines.tolist() == [7.0, 9.0]
    assert from_networkx(g, seed=0, deadlines="absolute").deadlines.tolist() == [7.0, 9.0]
    # An instance written to networkx and read back keeps its own deadlines exactly.
    inst = load_instance("1r5")
    assert from_networkx(to_networkx(inst)) == inst


def test_json_files_keep_their_deadlines(tmp_path):
    inst = generate_instance(5, 1)
    data = inst.to_dict()
    data["deadlines"] = [3.0, 4.0]
    p = tmp_path / "i.json"
    p.write_text(json.dumps(data))
    for mode in ("scaled", "absolute"):
        assert load_instance(p, deadlines=mode).deadlines.tolist() == [3.0, 4.0]  # type: ignore[arg-type]


def test_convert_and_show_on_the_command_line(tmp_path, capsys, path_map):
    scaled, absolute = tmp_path / "s.json", tmp_path / "a.json"
    code, _, err = run(capsys, "instance", "convert", str(path_map), "--out", str(scaled))
    assert code == 0 and "m = 20.0" in err
    assert load_instance_json(scaled).deadlines.tolist() == pytest.approx(SCALED, rel=1e-12)
    code, _, _ = run(
        capsys,
        "instance",
        "convert",
        str(path_map),
        "--deadlines",
        "absolute",
        "--out",
        str(absolute),
    )
    assert code == 0 and load_instance_json(absolute).deadlines.tolist() == [100, 150, 200, 300]
    code, out, _ = run(capsys, "instance", "info", "cumberland", "--json")
    info = json.loads(out)
    assert code == 0 and len(info["attack_times"]) == 40
    assert info["deadlines"] == pytest.approx(
        [d * info["mean_distance"] / 27.3 for d in (100, 150, 200, 300)]
    )
    code, out, _ = run(capsys, "instance", "maps")
    assert code == 0 and "cumberland" in out and "409.1" in out
    code, _, err = run(capsys, "evaluate", "--instance", "grid", "--deadlines", "late")
    assert code == 2 and "--deadlines" in err and len(err.strip().splitlines()) == 1


def test_mip_games_on_a_map_last_with_scaled_deadlines():
    lengths = {}
    for mode in ("scaled", "absolute"):
        params = make_params(load_instance("cumberland", deadlines=mode), "MIA")  # type: ignore[arg-type]
        (cell,) = evaluate(max_idleness_patroller, params, ["MIA"], 300, show_progress=False)
        lengths[mode] = cell.mean_length
    assert lengths["scaled"] >= 8 > 4 > lengths["absolute"]
