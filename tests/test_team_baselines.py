"""The team baselines (SPEC section 7) and the idleness metrics: exact cases by hand, MI-P of
one the same as MI-P, and the assignment against scipy's."""

from __future__ import annotations

import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from support import jit_reset_from_draws, jit_transition, line

from patrolrl.cli.main import main
from patrolrl.experiments.evaluate import evaluate
from patrolrl.game import ResetDraws, StepDraws, make_params
from patrolrl.instances import generate_instance, make_instance
from patrolrl.patrollers import bind, get_patroller, max_idleness_patroller
from patrolrl.patrollers.team import (
    cyclic_plan,
    hcr_team,
    min_cost_assignment,
    mip_team,
)

jit_mip, jit_hcr = jax.jit(mip_team), jax.jit(hcr_team)


def _square(n_patrollers: int, starts: tuple[float, ...]):
    # The 4-cycle 0 -10- 1 -10- 2 -10- 3 -10- 0 (the closure adds the diagonals, 20).
    inst = make_instance(
        edges=[[0, 1, 10.0], [1, 2, 10.0], [2, 3, 10.0], [3, 0, 10.0]],
        values=(1, 1, 1, 1),
        attack_times=(100, 100, 100, 100),
        deadlines=(500.0,),
        subset=(0,),
        preference=(0.25, 0.25, 0.25, 0.25),
        name="square",
    )
    params = make_params(inst, "MIA", patrollers=n_patrollers)
    draws = ResetDraws(
        jnp.float32(starts[0]), jnp.float32(0), jnp.float32(0), others=jnp.asarray(starts[1:])
    )
    return inst, params, jit_reset_from_draws(draws, params)


def test_mip_team_avoids_teammates_vertices_and_destinations():
    _, params, state = _square(3, (0.0, 0.0, 0.0))  # patrollers at 0, 1, 2
    assert state.positions.tolist() == [0, 1, 2]
    # Patroller 0: vertices 1 and 2 are occupied, so 3 (the only free one) whatever the key.
    for seed in range(5):
        assert int(jit_mip(jax.random.key(seed), None, state, params)) == 3
    state, *_ = jit_transition(state, 3, StepDraws(*(jnp.float32(0.5),) * 4), params)
    # Patroller 1: 0 and 2 are occupied, 3 is patroller 0's destination: none is left, so
    # any vertex but its own of largest idleness (all 0 at t = 0: drawn among 0, 2, 3).
    picks = {int(jit_mip(jax.random.key(s), None, state, params)) for s in range(40)}
    assert picks == {0, 2, 3}


def test_hcr_scores_idleness_over_distance():
    inst = line(
        weights=(10.0, 30.0),
        values=(1, 1, 1),
        attack_times=(90, 90, 90),
        deadlines=(500.0,),
        subset=(0,),
        preference=(0.3, 0.3, 0.4),
    )
    params = make_params(inst, "MIA")
    state = jit_reset_from_draws(
        ResetDraws(jnp.float32(0.5), jnp.float32(0), jnp.float32(0)), params
    )
    assert int(state.pos) == 1
    # Idleness 40 at 0 (10 away) and 41 at 2 (30 away): MI-P takes 2, HCR 0 (4 > 1.37).
    state = state.replace(t=jnp.float32(41.0), last=jnp.asarray([1.0, 41.0, 0.0]))
    key = jax.random.key(0)
    assert int(jit_mip(key, None, state, params)) == 2
    assert int(jit_hcr(key, None, state, params)) == 0


@pytest.mark.slow
def test_mip_of_one_is_mip():
    params = make_params(generate_instance(8, seed=3), "dr")
    a = evaluate(mip_team, params, ["MIA", "PA"], episodes=300, seed=1, show_progress=False)
    b = evaluate(
        max_idleness_patroller, params, ["MIA", "PA"], episodes=300, seed=1, show_progress=False
    )
    assert [c.mean_return for c in a] == [c.mean_return for c in b]
    assert [c.mean_length for c in a] == [c.mean_length for c in b]


def test_min_cost_assignment_matches_scipy():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 5, 7):
        for _ in range(5):
            cost = rng.random((n, n)) * 10
            cols = np.asarray(jax.jit(min_cost_assignment)(jnp.asarray(cost)))
            rows, best = linear_sum_assignment(cost)
            assert sorted(cols.tolist()) == list(range(n))
            assert cost[np.arange(n), cols].sum() == pytest.approx(cost[rows, best].sum())


@pytest.mark.parametrize("vertices", [5, 6, 7, 8])
def test_the_cyclic_tour_is_the_shortest(vertices):
    import itertools

    from patrolrl.patrollers.tour import cyclic_tour, heuristic_tour, tour_length

    for seed in range(4):
        d = np.asarray(make_params(generate_instance(vertices, seed)).dist, np.float64)
        d = d[:vertices, :vertices]
        tour = cyclic_tour(d)
        assert tour[0] == 0 and sorted(tour) == list(range(vertices))
        best = min(tour_length(d, [0, *p]) for p in itertools.permutations(range(1, vertices)))
        assert tour_length(d, tour) == pytest.approx(best, rel=1e-9)
        assert tour_length(d, tour) <= tour_length(d, heuristic_tour(d)) + 1e-9


def test_a_large_or_unproven_tour_falls_back_to_the_heuristic_with_a_warning(monkeypatch):
    from types import SimpleNamespace

    from patrolrl.patrollers import tour as tours

    d = np.asarray(make_params(generate_instance(9, 3)).dist, np.float64)[:9, :9]
    proven = tours.shortest_tour(d)
    assert proven is not None and tours.shortest_tour(d, max_rounds=0) is None
    with monkeypatch.context() as m:  # HiGHS stops at its node limit: no proof
        m.setattr(tours, "milp", lambda *a, **k: SimpleNamespace(status=1, x=np.ones(36)))
        assert tours.shortest_tour(d) is None
        with pytest.warns(UserWarning, match="no proof within its bounds"):
            assert tours.cyclic_tour(d) == tours.heuristic_tour(d)
    monkeypatch.setattr(tours, "EXACT_LIMIT", 8)
    with pytest.warns(UserWarning, match="over 8 vertices"):
        fallback = tours.cyclic_tour(d)
    assert fallback == tours.heuristic_tour(d) and sorted(fallback) == list(range(9))


def test_cyclic_cuts_the_tour_into_equal_arcs_and_walks_it():
    _, params, state = _square(2, (0.25, 0.0))  # patrollers at 1 and 0
    plan = cyclic_plan(params)
    succ = plan["succ"].tolist()
    # The tour is the square (length 40), from vertex 0, one way round.
    assert sorted(succ) == [0, 1, 2, 3] and succ[succ[succ[succ[0]]]] == 0
    assert succ[0] in (1, 3)
    # Two arcs of length 20: they start at vertex 0 and at the vertex opposite it, 2.
    assert plan["starts"].tolist() == [0, 2]
    spec = bind(get_patroller("cyclic"), params)
    act = jax.jit(spec.act)
    # Patroller 0 (at 1) and patroller 1 (at 0): the least total distance sends patroller 1
    # to 0 (it is there: it walks on) and patroller 0 to 2.
    draws = StepDraws(*(jnp.float32(0.5),) * 4)
    key = jax.random.key(0)
    a0 = int(act(key, None, state, params))
    assert a0 == 2
    state, *_ = jit_transition(state, a0, draws, params)
    a1 = int(act(key, None, state, params))
    assert a1 == succ[0]
    state, *_ = jit_transition(state, a1, draws, params)
    # From then on each walks the tour: the next vertex after its own.
    for _ in range(8):
        k = int(state.decider)
        own = int(state.positions[k])
        a = int(act(key, None, state, params))
        assert a == succ[own]
        state, *_ = jit_transition(state, a, draws, params)


def test_idleness_metrics_by_hand():
    # 0 -10- 1, no attacker, 2 transitions: over [0, 10] both idleness grow from 0 to 10
    # (area 50); the arrival resets one, so over [10, 20] the mean goes from 5 to 15 (area
    # 100; in all 150 over 20 time units). After each arrival the largest idleness is 10.
    params = make_params(line(attack_times=(50.0, 50.0)), "NONE", horizon=2)
    (cell,) = evaluate(max_idleness_patroller, params, ["NONE"], episodes=4, show_progress=False)
    assert cell.mean_idleness == pytest.approx(150 / 20)
    assert cell.worst_idleness == pytest.approx(10.0)
    assert (cell.mean_return, cell.mean_length) == (0.0, 2.0)


@pytest.mark.slow
def test_idleness_falls_with_the_team(capsys):
    import json

    worst = []
    for n in (1, 2, 4):
        argv = [
            "evaluate",
            "--patroller",
            "cyclic",
            "--patrollers",
            str(n),
            "--attacker",
            "none",
            "--episodes",
            "8",
            "--vertices",
            "8",
            "--json",
            "--no-progress",
        ]
        assert main(argv) == 0
        (cell,) = json.loads(capsys.readouterr().out)
        assert cell["attacker"] == "NONE" and cell["mean_return"] == 0.0
        worst.append(cell["worst_idleness"])
    assert worst[0] > worst[1] > worst[2]


def test_a_learned_policy_does_not_play_as_a_team(capsys):
    assert main(["evaluate", "--patroller", "pretrained", "--patrollers", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--patrollers" in err[0]


@pytest.mark.slow
def test_reproduce_teams_writes_its_tables_and_resumes(tmp_path, capsys):
    import json

    out = tmp_path / "teams"
    argv = [
        "reproduce",
        "teams",
        "--out",
        str(out),
        "--instances",
        "6:1",
        "--patrollers",
        "1,3",
        "--strategies",
        "mip,cyclic",
        "--episodes",
        "6",
        "--no-progress",
    ]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    cell = summary["delaunay-6-seed1"]["Cyclic"]["3"]
    assert set(cell) == {"mean_return", "worst_return", "mean_idleness", "worst_idleness"}
    assert cell["worst_return"] <= cell["mean_return"]
    lines = (out / "teams.csv").read_text().splitlines()
    assert len(lines) == 1 + 2 * 2 * 7  # strategies x sizes x (six models + none)
    assert (out / "teams.png").stat().st_size > 0
    saved = {p.name: p.stat().st_mtime_ns for p in (out / "cells").iterdir()}
    assert main(argv) == 0  # a rerun reads every cell back
    assert {p.name: p.stat().st_mtime_ns for p in (out / "cells").iterdir()} == saved
    run = json.loads((out / "run.json").read_text())
    assert run["invocations"] == 2
    # A Cyclic cell is keyed by its tour too: cells of another tour (keyed by the name alone,
    # or saved before cells named their policy, as before the tour was the shortest) play
    # again; MI-P's have no plan, and its cells of either kind are read back.
    cyclic, mip = (sorted((out / "cells").glob(f"*{s}*")) for s in ("cyclic", "mip"))
    assert len(cyclic) >= 2 and len(mip) >= 2
    for path, policy in zip([*cyclic[:2], *mip[:2]], ["cyclic", None] * 2, strict=True):
        stored = json.loads(path.read_text())
        assert stored["policy"].startswith("cyclic-") == (path in cyclic)
        stored["cells"][0]["mean_return"] = 123.0
        if policy is None:
            del stored["policy"]
        else:
            stored["policy"] = policy if path in cyclic else stored["policy"]
        path.write_text(json.dumps(stored))
    assert main(argv) == 0
    for path in [*cyclic[:2], *mip[:2]]:
        kept = json.loads(path.read_text())["cells"][0]["mean_return"] == 123.0
        assert kept == (path in mip), path.name
    capsys.readouterr()
    assert main([*argv[:-1], "--strategies", "tsp"]) == 2
    assert "--strategies" in capsys.readouterr().err
    assert main([*argv, "--train-config", str(tmp_path / "tiny.json")]) == 2
    assert "--train-config: give --train-steps too" in capsys.readouterr().err
    missing = ["--train-steps", "64", "--train-config", str(tmp_path / "nowhere.json")]
    assert main([*argv, *missing]) == 2
    assert "--train-config: " in capsys.readouterr().err
    # A horizon per patroller: a team of N plays 30 N arrivals (the games with no attacker
    # run to it), in cells of their own beside the default horizon's.
    assert main([*argv, "--horizon", "30", "--per-patroller"]) == 0
    with (out / "teams.csv").open() as fh:
        alone = [r for r in csv.DictReader(fh) if r["attacker"] == "NONE"]
    assert {(r["patrollers"], float(r["mean_length"])) for r in alone} == {("1", 30), ("3", 90)}
    assert {p.name for p in (out / "cells").iterdir()} >= set(saved)
    assert len(list((out / "cells").glob("*-N3-H90-*"))) == 2
    assert "30 arrivals of each patroller" in (out / "teams.md").read_text()
    assert main([*argv, "--horizon", "0"]) == 2
    assert "--horizon" in capsys.readouterr().err


def test_each_arrival_reports_its_idleness_integral_and_training_can_pay_for_it():
    from patrolrl.errors import PatrolError
    from patrolrl.training.config import TrainConfig

    # 0 -10- 1: from 0 at t = 0 to 1 at t = 10, both idleness grow from 0 to 10 (area 50);
    # then back to 0 at t = 20: the mean goes from 5 to 15 (area 100).
    params = make_params(line(attack_times=(50.0, 50.0)), "NONE")
    state = jit_reset_from_draws(
        ResetDraws(jnp.float32(0.0), jnp.float32(0), jnp.float32(0)), params
    )
    draws = StepDraws(*(jnp.float32(0.5),) * 4)
    state, _, _, _, info = jit_transition(state, 1, draws, params)
    assert float(info["idle_area"]) == pytest.approx(50.0)
    state, _, _, _, info = jit_transition(state, 0, draws, params)
    assert float(info["idle_area"]) == pytest.approx(100.0)
    TrainConfig(idleness_cost=0.1, idleness_limit=50.0).validate()
    for bad in (
        {"idleness_cost": -1.0},
        {"idleness_cost": 0.1, "instances": "8:0-3"},
        {"idleness_limit": -1.0},
        {"idleness_limit": 50.0, "instances": "8:0-3"},
        {"overdue_cost": float("nan")},
    ):
        with pytest.raises(PatrolError, match="idleness_cost, idleness_limit and overdue_cost"):
            TrainConfig(**bad).validate()


def test_the_idleness_beyond_a_limit_is_integrated_exactly_and_the_learner_pays_for_it():
    from patrolrl.game.dynamics import overdue_area, overdue_time
    from patrolrl.game.graph_obs import mean_distance
    from patrolrl.training.games import Games
    from patrolrl.training.rollouts import game_step

    # 0 -10- 1, limit 4: from 0 to 1 in 10, both idleness go from 0 to 10, each 6 over the
    # limit at the end (area 18 each); back to 0, vertex 0's goes from 10 to 20 (its excess
    # from 6 to 16: (16^2 - 6^2) / 2 = 110) and vertex 1's from 0 to 10 (18).
    params = make_params(line(attack_times=(50.0, 50.0)), "NONE")
    start = ResetDraws(jnp.float32(0.0), jnp.float32(0), jnp.float32(0))
    state = jit_reset_from_draws(start, params)
    draws = StepDraws(*(jnp.float32(0.5),) * 4)
    mask = params.vertex_mask
    area_of, time_of = jax.jit(overdue_area), jax.jit(overdue_time)
    # the time overdue: 6 + 6 in the first, (16 - 6) + 6 in the second
    for j, area, late in ((1, 36.0, 12.0), (0, 128.0, 16.0)):
        state, _, _, _, info = jit_transition(state, j, draws, params)
        assert float(info["elapsed"]) == 10.0
        assert float(area_of(info["idle_start"], info["elapsed"], 4.0, mask)) == area
        assert float(time_of(info["idle_start"], info["elapsed"], 4.0, mask)) == late
    assert info["idle_start"].tolist() == [10.0, 0.0]
    # A padding vertex never counts; a vertex already over the limit pays only the new part.
    starts, elapsed = jnp.array([[30.0, 2.0, 99.0]]), jnp.array([5.0])
    real = jnp.array([True, True, False])
    assert area_of(starts, elapsed, 4.0, real).tolist() == [
        0.5 * (31.0**2 - 26.0**2) + 0.5 * 3.0**2
    ]
    assert time_of(starts, elapsed, 4.0, real).tolist() == [5.0 + 3.0]
    # The learner is paid its reward less overdue_cost times that area in units of m^2.
    games = Games(params)
    weights = params.attacker_weights
    _, state, idx = jax.jit(games.reset, static_argnums=1)(jax.random.key(0), 4, weights)
    paid = {}
    for limit, by_time in ((0.0, False), (4.0, False), (4.0, True)):
        step = game_step(
            games,
            weights,
            params,
            None,
            "after-first-capture",
            idleness_limit=limit,
            overdue_cost=2.0,
            overdue_time=by_time,
        )
        _, _, _, out = jax.jit(step)(jax.random.key(1), state, idx, 1 - state.pos)
        paid[limit, by_time] = np.asarray(out["reward"])
    assert np.all(paid[0.0, False] == 0.0)
    m = float(mean_distance(params))
    np.testing.assert_allclose(paid[4.0, False], -2.0 * 36.0 / m**2)
    np.testing.assert_allclose(paid[4.0, True], -2.0 * 12.0 / m)  # overdue_time: in units of m


def test_with_idleness_games_only_that_models_games_pay_the_costs():
    """``idleness_games = "NONE"``: a game with an intruder pays no idleness cost (it could
    stop paying by letting an attack succeed, which ends it); a game with none pays it all."""
    from patrolrl.errors import PatrolError
    from patrolrl.game.graph_obs import mean_distance
    from patrolrl.training.config import TrainConfig
    from patrolrl.training.games import Games
    from patrolrl.training.rollouts import game_step

    params = make_params(line(attack_times=(50.0, 50.0)), "dr", models=("MIA", "NONE"))
    games = Games(params)
    weights = params.attacker_weights
    _, state, idx = jax.jit(games.reset, static_argnums=1)(jax.random.key(0), 4, weights)
    state = state.replace(attacker=jnp.array([0, 1, 0, 1], jnp.int32))  # MIA, NONE, ...
    paid = {}
    for paying in (-1, 1):
        step = game_step(
            games, weights, params, None, "after-first-capture", idleness_limit=4.0,
            overdue_cost=2.0, paying_model=paying,
        )  # fmt: skip
        _, _, _, out = jax.jit(step)(jax.random.key(1), state, idx, 1 - state.pos)
        paid[paying] = np.asarray(out["reward"])
    cost = 2.0 * 36.0 / float(mean_distance(params)) ** 2  # as in the test above
    np.testing.assert_allclose(paid[1] - paid[-1], [cost, 0.0, cost, 0.0], rtol=1e-6)
    assert paid[1][1] == paid[1][3] == pytest.approx(-cost)
    # The setting names the model by its name; a name the game lacks is refused.
    cfg = TrainConfig(attacker="MIA,NONE", idleness_limit=4.0, idleness_games="NONE")
    assert cfg.validate().model_names[-1] == "NONE"  # the index the trainer pays in
    with pytest.raises(PatrolError, match="config: idleness_games is 'all' or a model's"):
        TrainConfig(idleness_games="NOBODY").validate()


def test_a_run_can_train_against_no_attacker_too():
    """A held-out model named among the attackers (NONE: games with no intruder, where only
    the idleness costs pay) joins the run's models, and its belief weighs it."""
    from patrolrl.game.attackers import attacker_names
    from patrolrl.training.config import TrainConfig

    cfg = TrainConfig(attacker="MIA,NONE")
    assert cfg.model_names == [*attacker_names(), "NONE"] == list(cfg.with_models().models)
    assert "NONE" in cfg.known_models
    assert "NONE" not in TrainConfig().model_names  # the default set leaves it out


@pytest.mark.parametrize("name", ["mip", "hcr", "cyclic"])
def test_a_baseline_on_a_padded_team_plays_as_the_smaller_team(name):
    """Four patrollers of which two play (``team_size``): each baseline picks, step for step,
    what it picks for a team of two (the others are no teammates, occupy nothing and take
    no arc of Cyclic's tour)."""
    inst = generate_instance(8, seed=4)
    small = make_params(inst, "dr", patrollers=2)
    padded = make_params(inst, "dr", patrollers=4, team_size=2)
    acts = [jax.jit(bind(get_patroller(name), p).act) for p in (small, padded)]
    rng = np.random.default_rng(2)
    for game in range(3):
        u = jnp.asarray(rng.random(6), jnp.float32)
        s2 = jit_reset_from_draws(ResetDraws(u[0], u[1], u[2], others=u[3:4]), small)
        s4 = jit_reset_from_draws(ResetDraws(u[0], u[1], u[2], others=u[3:6]), padded)
        for i in range(200):
            key = jax.random.key(100 * game + i)
            a2, a4 = int(acts[0](key, None, s2, small)), int(acts[1](key, None, s4, padded))
            assert a2 == a4, (game, i)
            d = StepDraws(*jnp.asarray(rng.random(4), jnp.float32))
            s2, _, te, tr, _ = jit_transition(s2, a2, d, small)
            s4, *_ = jit_transition(s4, a4, d, padded)
            if te or tr:
                break


def test_the_trained_teams_settings_are_the_recommended_ones_for_each_size():
    from patrolrl.experiments.tables import MODELS
    from patrolrl.experiments.teams import team_config
    from patrolrl.training.config import TrainConfig

    alone, team = team_config(1, 4096, 3), team_config(4, 4096, 3)
    assert (alone.patrollers, alone.attacker, alone.total_steps, alone.seed) == (1, "dr", 4096, 3)
    assert (team.patrollers, team.attacker) == (4, ",".join(MODELS))
    # the rest is TrainConfig()'s, the recommended DR patroller, or a settings file's
    assert (
        team.replace(patrollers=1, attacker="dr", total_steps=24_000_000, seed=0) == TrainConfig()
    )
    wide = team_config(2, 4096, 0, TrainConfig(idleness_limit=950.0))
    assert wide.idleness_limit == 950.0 and wide.patrollers == 2
    assert wide.horizon == 1000 and team_config(2, 4096, 0, wide, horizon=2000).horizon == 2000
