"""Exact outcomes on hand-made 2-4 vertex instances, worked out on paper, and the shared traces."""

from __future__ import annotations

import json
import math

import jax.numpy as jnp
import pytest
from support import TRACES, Game, jit_transition, line, triangle

from patrolrl.game import ResetDraws, StepDraws, make_params, reset_from_draws
from patrolrl.instances import instance_from_dict


def test_capture_exactly_at_end():
    # 0 -10- 1. Start at 0, deadline 5. Move to 1: t=10, MIA attacks 0 (idle 10), end=10+10=20.
    g = Game(line(attack_times=(10.0, 10.0)), "MIA")
    assert g.move(1)[:3] == (0.0, False, False)
    assert (g.t, g.target, g.end) == (10.0, 0, 20.0)
    # Back to 0: t=20 == end, a capture.
    reward, term, trunc, info = g.move(0)
    assert (reward, term, trunc, bool(info["captured"])) == (5.0, False, False, True)
    assert g.target == -1 and math.isinf(g.end)


def test_failure_just_after_end():
    # Same, with attack time 9.75: end=19.75 and the patroller arrives at 20 > end.
    g = Game(line(attack_times=(9.75, 9.75)), "MIA")
    g.move(1)
    assert g.end == 19.75
    reward, term, trunc, info = g.move(0)
    assert (reward, term, trunc) == (0.0, True, False)
    assert bool(info["attack_succeeded"]) and not bool(info["captured"])


def test_failure_penalty_is_charged():
    g = Game(line(attack_times=(9.75, 9.75)), "MIA", failure_penalty=3.0)
    g.move(1)
    assert g.move(0)[:2] == (-3.0, True)


def test_stay_goes_out_and_back():
    # A stay at 0 of the path 0 -10- 1 -20- 2: its only neighbour is 1 (w=10), dt = 2*x*10.
    inst = line(
        weights=(10.0, 20.0),
        values=(1, 2, 3),
        attack_times=(50, 50, 50),
        subset=(1,),
        preference=(0.2, 0.3, 0.5),
    )
    g = Game(inst, "MIA")
    g.move(0, stay=0.25)
    assert g.t == 5.0 and int(g.state.pos) == 0 and int(g.state.n) == 1
    # At vertex 1 the neighbours are 0 (w=10) and 2 (w=20): u=0.75 picks the second.
    g.move(1)
    t0 = g.t
    g.move(1, neighbour=0.75, stay=0.5)
    assert g.t == t0 + 20.0
    g.move(1, neighbour=0.25, stay=0.5)
    assert g.t == t0 + 30.0
    assert float(g.state.last[1]) == g.t


def test_mva_waits_while_patroller_holds_the_most_valuable_vertex():
    # Vertex 1 has the largest value. The patroller starts there and stays past the deadline.
    g = Game(line(), "MVA", start=1)
    for _ in range(3):
        g.move(1, stay=0.5)  # each stay: 2 * 0.5 * 10 = 10
        assert g.target == -1
    assert g.t == 30.0
    g.move(0)  # t=40: now it attacks vertex 1, end = 40 + 15
    assert (g.target, g.end) == (1, 55.0)


def test_pa_waits_and_redraws_when_its_draw_is_occupied():
    # Preference (0.2, 0.8): a draw u < 0.2 is vertex 0, otherwise vertex 1.
    g = Game(line(preference=(0.2, 0.8)), "PA", start=1)
    g.move(1, target=0.9)  # draws vertex 1, the occupied one: waits
    assert g.target == -1
    g.move(1, target=0.5)  # again vertex 1
    assert g.target == -1
    g.move(1, target=0.1)  # draws vertex 0
    assert (g.target, g.end) == (0, 30.0 + 15.0)


def test_misa_never_leaves_its_subset():
    # Subset {2}. While the patroller sits on 2, MISA cannot pick and waits, even though 0 and 1
    # are idle; once the patroller leaves, it attacks 2.
    g = Game(triangle(subset=(2,)), "MISA", start=2)
    g.move(2, stay=0.5)  # t=10
    g.move(2, stay=0.5)  # t=20
    assert g.target == -1
    g.move(0)  # t=30: vertex 2 idle 10, vertices 1 idle 30; MISA still takes 2
    assert (g.target, g.end) == (2, 60.0)


def test_ties_go_to_the_lowest_index():
    # Equilateral triangle, start 0, a stay: vertices 1 and 2 are both unvisited, equally idle.
    for model in ("MIA", "AIA", "SIA"):
        g = Game(triangle(), model, start=0)
        g.move(0, stay=0.25)  # t=5, both 1 and 2 have idle 5, avg equal
        assert g.target == 1, model
    # MVA with equal values picks vertex 0 (the lowest); here the patroller is on 2.
    g = Game(triangle(), "MVA", start=2)
    g.move(2, stay=0.25)
    assert g.target == 0


def test_aia_reads_the_running_mean():
    # Path 0 -10- 1 -10- 2, start 1, deadline 25 (set by hand below).
    inst = line(
        weights=(10.0, 10.0),
        values=(1, 1, 1),
        attack_times=(50, 50, 50),
        subset=(0,),
        preference=(0.2, 0.3, 0.5),
        deadlines=(25.0,),
    )
    g = Game(inst, "AIA", start=1)
    g.move(0)  # t=10, n=1: idle (0, 10, 10); avg = (0, 5, 5)
    assert [float(x) for x in g.state.avg] == [0.0, 5.0, 5.0]
    g.move(1)  # t=20, n=2: idle (10, 0, 20); avg = (10/3, 10/3, 10)
    assert [float(x) for x in g.state.avg] == pytest.approx([10 / 3, 10 / 3, 10.0])
    g.move(0)  # t=30 >= 25: idle (0, 10, 30); avg = (2.5, 5, 15): AIA picks 2 (MIA would too)
    assert g.target == 2


def test_respawn_deadline_after_capture():
    # Deadlines {5, 50}; the first one is 5 (u=0). After the capture at t=20 the attacker
    # waits a new deadline drawn from D: u=0.75 -> index 1 -> 50, so the next attack is at 70.
    g = Game(line(attack_times=(10.0, 10.0), deadlines=(5.0, 50.0)), "MIA")
    g.move(1)
    reward, *_ = g.move(0, deadline=0.75)
    assert reward == 5.0 and float(g.state.deadline) == 70.0
    for _ in range(4):  # t = 30, 40, 50, 60: no attack yet
        g.move(1 - int(g.state.pos))
        assert g.target == -1
    g.move(1 - int(g.state.pos))  # t=70
    assert g.target == 0 and g.t == 70.0


def test_truncation_at_horizon_versus_termination():
    # Horizon 2: the second transition truncates a game that is still on.
    g = Game(line(attack_times=(50.0, 50.0)), "MIA", horizon=2)
    assert g.move(1)[1:3] == (False, False)
    assert g.move(0)[1:3] == (False, True)
    # Horizon 2 again, but the attack expires on the second transition: terminated, not truncated.
    g = Game(line(attack_times=(9.75, 9.75)), "MIA", horizon=2)
    g.move(1)
    assert g.move(0)[1:3] == (True, False)


def test_observation_layout():
    g = Game(
        line(
            weights=(10.0, 20.0),
            values=(1, 2, 3),
            attack_times=(50, 50, 50),
            subset=(1,),
            preference=(0.2, 0.3, 0.5),
        ),
        "MIA",
        start=0,
    )
    from patrolrl.game import observation

    obs = observation(g.state, g.params)
    assert obs.tolist() == [0.0, 0, 0, 0, 0, 0, 0]  # t, history of 3 (start vertex), idleness
    g.move(1)
    g.move(2)
    assert observation(g.state, g.params).tolist() == [30.0, 0, 1, 2, 30.0, 20.0, 0.0]


@pytest.mark.parametrize("path", TRACES, ids=[p.stem for p in TRACES])
def test_shared_traces(path):
    data = json.loads(path.read_text())
    inst = instance_from_dict(data["instance"], str(path))
    params = make_params(inst, data["attacker"], horizon=data["horizon"])
    k = inst.num_vertices
    state = reset_from_draws(
        ResetDraws(jnp.float32((data["start"] + 0.5) / k), jnp.float32(0), jnp.float32(0)), params
    )
    assert int(state.pos) == data["start"]
    draws = StepDraws(*(jnp.float32(0.5),) * 4)
    for action, expected in zip(data["actions"], data["steps"], strict=True):
        state, reward, term, trunc, _ = jit_transition(state, action, draws, params)
        assert float(state.t) == pytest.approx(expected["t"], abs=1e-6)
        assert float(reward) == expected["reward"]
        assert bool(term) == expected["terminated"]
        assert bool(trunc) == expected["truncated"]
        assert int(state.target) == expected["target"]
        if expected["end"] is None:
            assert math.isinf(float(state.end))
        else:
            assert float(state.end) == pytest.approx(expected["end"], abs=1e-6)


def test_pass_through_option_visits_the_vertices_on_the_way():
    inst = line(
        weights=(10.0, 10.0),
        values=(1, 1, 1),
        attack_times=(50, 50, 50),
        subset=(0,),
        preference=(0.2, 0.3, 0.5),
    )
    direct = Game(inst, "MIA")
    direct.move(2)
    assert [float(x) for x in direct.state.last] == [0.0, 0.0, 20.0]  # the default, SPEC 2.1
    passing = Game(inst, "MIA", pass_through=True)
    passing.move(2)
    assert [float(x) for x in passing.state.last] == [0.0, 10.0, 20.0]
    assert passing.t == direct.t == 20.0
