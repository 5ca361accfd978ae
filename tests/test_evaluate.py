"""The batched evaluator on games whose outcome is worked out on paper."""

from __future__ import annotations

import pytest
from support import line

from patrolrl.experiments.evaluate import evaluate
from patrolrl.game import make_params
from patrolrl.patrollers import max_idleness_patroller, random_patroller


def test_mip_on_two_vertices_captures_every_other_transition():
    # MI-P alternates 0,1,0,... Against MIA each attack is on the vertex just left (end =
    # t + 15) and the patroller is back 10 later: captures at transitions 2, 4, ..., 10.
    params = make_params(line(attack_times=(15.0, 15.0)), "MIA", horizon=10)
    (cell,) = evaluate(
        max_idleness_patroller, params, ["MIA"], episodes=64, seed=0, show_progress=False
    )
    assert (cell.mean_return, cell.stderr, cell.mean_captures, cell.mean_length) == (25, 0, 5, 10)


def test_mip_loses_when_attacks_are_faster_than_the_way_back():
    params = make_params(line(attack_times=(9.75, 9.75)), "MIA", horizon=10)
    (cell,) = evaluate(max_idleness_patroller, params, ["MIA"], episodes=32, show_progress=False)
    assert (cell.mean_return, cell.mean_length) == (0, 2)


def test_mva_depends_on_the_start_vertex():
    # Start on 1 (the valuable vertex): captures at 2, 4, ..., 10 (25). Start on 0: the attacker
    # waits while the patroller is on 1, captures at 3, 5, 7, 9 (20).
    params = make_params(line(), "MVA", horizon=10)
    (cell,) = evaluate(
        max_idleness_patroller, params, ["MVA"], episodes=2000, seed=1, show_progress=False
    )
    share_on_1 = (cell.mean_return - 20) / 5
    assert 0.45 < share_on_1 < 0.55
    assert cell.mean_length == 10


def test_evaluation_is_reproducible_and_cells_are_independent():
    params = make_params(
        line(
            weights=(10.0, 12.0),
            values=(1, 2, 3),
            attack_times=(25, 25, 25),
            preference=(0.2, 0.3, 0.5),
        ),
        "dr",
        horizon=50,
    )
    a = evaluate(random_patroller, params, ["MIA", "PA"], episodes=300, seed=5, show_progress=False)
    b = evaluate(random_patroller, params, ["PA"], episodes=300, seed=5, show_progress=False)
    assert a[1] == b[0]
    c = evaluate(random_patroller, params, ["PA"], episodes=300, seed=6, show_progress=False)
    assert c[0] != b[0]
    with pytest.raises(ValueError):
        evaluate(random_patroller, params, ["PA"], episodes=0, show_progress=False)
