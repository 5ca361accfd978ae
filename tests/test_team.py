"""The team game (SPEC section 7): exact cases by hand, N = 1 against the one-patroller game
draw for draw (the shared traces included), and the JAX team against the plain reference."""

from __future__ import annotations

import json
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support import (
    TRACES,
    jit_observation,
    jit_posterior,
    jit_reset,
    jit_reset_from_draws,
    jit_step,
    jit_transition,
    line,
)

from patrolrl.errors import PatrolError
from patrolrl.game import (
    ObsConfig,
    ResetDraws,
    StepDraws,
    make_params,
    reset_from_draws,
)
from patrolrl.game.env import observation, reset
from patrolrl.game.team import team_reset, team_transition
from patrolrl.game.team_reference import ref_start_vertices, ref_team_reset, ref_team_step
from patrolrl.instances import generate_instance, instance_from_dict

# One compiled team transition for every test here (the params are an argument).
jit_team_transition = jax.jit(team_transition)


def _draws(u=(0.0, 0.5, 0.0, 0.0)):
    return StepDraws(*(jnp.float32(x) for x in u))


def test_every_patroller_chooses_at_time_zero_then_time_moves_to_the_next_arrival():
    # The path 0 -10- 1, attack times 50: patroller 0 starts at 0, patroller 1 at 1.
    params = make_params(line(attack_times=(50.0, 50.0)), "MIA", patrollers=2)
    state = reset_from_draws(
        ResetDraws(jnp.float32(0.25), jnp.float32(0), jnp.float32(0), others=jnp.array([0.0])),
        params,
    )
    assert state.positions.tolist() == [0, 1] and int(state.decider) == 0
    # Patroller 0 heads to 1 (arrives at 10): time stays at 0, patroller 1 decides next.
    state, reward, term, trunc, _ = jit_transition(state, 1, _draws(), params)
    assert (float(state.t), int(state.n), int(state.decider), float(reward)) == (0.0, 0, 1, 0.0)
    assert (bool(term), bool(trunc)) == (False, False)
    # Patroller 1 stays (u = 0.25: 2 * 0.25 * 10 = 5): the next arrival is its own, at 5.
    state, *_ = jit_transition(state, 1, _draws((0.0, 0.25, 0.0, 0.0)), params)
    assert (float(state.t), int(state.n), int(state.decider)) == (5.0, 1, 1)
    assert state.last.tolist() == [0.0, 5.0]
    # Patroller 1 heads to 0 (arrives at 15); patroller 0 arrives at 1 first, at 10.
    state, *_ = jit_transition(state, 0, _draws(), params)
    assert (float(state.t), int(state.decider)) == (10.0, 0)
    assert state.positions.tolist() == [1, 1] and state.dest.tolist() == [1, 0]


def test_ties_in_arrival_go_to_the_lowest_index_and_captures_are_the_teams():
    # Equal moves: both reach the other's vertex at 10; patroller 0 arrives first.
    inst = line(attack_times=(12.0, 12.0), deadlines=(5.0,))
    params = make_params(inst, "MIA", patrollers=2)
    state = reset_from_draws(
        ResetDraws(jnp.float32(0.0), jnp.float32(0), jnp.float32(0), others=jnp.array([0.0])),
        params,
    )
    state, *_ = jit_transition(state, 1, _draws(), params)
    state, *_ = jit_transition(state, 0, _draws(), params)
    assert (float(state.t), int(state.decider), state.positions.tolist()) == (10.0, 0, [1, 1])
    # t = 10 >= 5: patroller 1 is still at vertex 1 until it arrives, so only vertex 0 is
    # free: MIA attacks it, until 10 + 12.
    assert (int(state.target), float(state.end)) == (0, 22.0)
    # Patroller 0 stays (back at 20); patroller 1 reaches vertex 0 at 10: the team's capture.
    state, reward, *_ = jit_transition(state, 1, _draws(), params)
    assert (float(state.t), int(state.decider), state.positions.tolist()) == (10.0, 1, [1, 0])
    assert float(reward) == 5.0 and int(state.target) == -1 and int(state.captures) == 1


def test_mva_waits_while_any_patroller_holds_its_vertex():
    # Values (1, 2): MVA wants vertex 1. Patroller 1 sits on it, patroller 0 moves about.
    inst = line(attack_times=(50.0, 50.0), deadlines=(5.0,))
    params = make_params(inst, "MVA", patrollers=2)
    state = reset_from_draws(
        ResetDraws(jnp.float32(0.0), jnp.float32(0), jnp.float32(0), others=jnp.array([0.0])),
        params,
    )
    assert state.positions.tolist() == [0, 1]
    state, *_ = jit_transition(state, 0, _draws((0.0, 0.9, 0.0, 0.0)), params)  # stay, 18
    state, *_ = jit_transition(state, 1, _draws((0.0, 0.5, 0.0, 0.0)), params)  # stay, 10
    for _ in range(4):  # patroller 1 keeps staying on vertex 1: no attack
        assert int(state.target) == -1
        k = int(state.decider)
        state, *_ = jit_transition(state, int(state.positions[k]), _draws(), params)
    assert float(state.t) >= 5.0 and int(state.target) == -1


def test_start_vertices_without_and_with_replacement():
    assert ref_start_vertices(4, 0.0, [0.0, 0.0, 0.99]) == [0, 1, 2, 3]
    assert ref_start_vertices(4, 0.5, [0.5, 0.5]) == [2, 1, 3]
    assert ref_start_vertices(2, 0.6, [0.6, 0.1]) == [1, 1, 0]  # N > K: with replacement
    params = make_params(generate_instance(4, seed=1), "MIA", patrollers=3)
    for u in ([0.5, 0.5, 0.5], [0.0, 0.0, 0.99], [0.9, 0.3, 0.7]):
        draws = ResetDraws(
            jnp.float32(u[0]),
            jnp.float32(0),
            jnp.float32(0),
            others=jnp.asarray(u[1:], jnp.float32),
        )
        state = reset_from_draws(draws, params)
        assert state.positions.tolist() == ref_start_vertices(4, u[0], u[1:])


@pytest.mark.parametrize("attacker", ["dr", "PA", "score:idle=1,value=-1,beta=2,occupied=wait"])
def test_one_patroller_is_the_single_game_draw_for_draw(attacker):
    inst = generate_instance(8, seed=4)
    params = make_params(inst, attacker)
    rng = np.random.default_rng(0)
    for game in range(4):
        key = jax.random.key(game)
        _, s = reset(key, params)
        ts = team_reset(s, ResetDraws.sample(key), params)
        for _ in range(400):
            a = int(rng.integers(8))
            d = StepDraws(*jnp.asarray(rng.random(4), jnp.float32))
            s, r, te, tr, _ = jit_transition(s, a, d, params)
            ts, r2, te2, tr2, _ = jit_team_transition(ts, a, d, params)
            for f in ("t", "last", "avg", "target", "end", "deadline", "captures", "pos"):
                np.testing.assert_array_equal(np.asarray(getattr(s, f)), np.asarray(getattr(ts, f)))
            assert (float(r), bool(te), bool(tr)) == (float(r2), bool(te2), bool(tr2))
            if te or tr:
                break


@pytest.mark.parametrize("path", TRACES, ids=[p.stem for p in TRACES])
def test_the_shared_traces_replay_through_the_team_code(path):
    data = json.loads(path.read_text())
    inst = instance_from_dict(data["instance"], str(path))
    params = make_params(inst, data["attacker"], horizon=data["horizon"])
    k = inst.num_vertices
    draws = ResetDraws(jnp.float32((data["start"] + 0.5) / k), jnp.float32(0), jnp.float32(0))
    state = team_reset(reset_from_draws(draws, params), draws, params)
    for action, expected in zip(data["actions"], data["steps"], strict=True):
        state, reward, term, trunc, _ = jit_team_transition(
            state, action, _draws((0.5,) * 4), params
        )
        assert float(state.t) == pytest.approx(expected["t"], abs=1e-6)
        assert (float(reward), bool(term), bool(trunc)) == (
            expected["reward"],
            expected["terminated"],
            expected["truncated"],
        )
        assert int(state.target) == expected["target"]


def _compare_with_reference(inst, attacker, patrollers, seed, steps):
    with jax.enable_x64(True):
        params = make_params(inst, attacker, patrollers=patrollers, horizon=200)
        weights = [float(w) for w in params.attacker_weights]
        step_fn = partial(jit_transition, params=params)
        reset_fn = partial(jit_reset_from_draws, params=params)
        rng = np.random.default_rng(seed)
        k = inst.num_vertices
        ref = None
        checked = 0
        for _ in range(steps):
            if ref is None or ref.done:
                u = rng.random(3 + patrollers - 1)
                rd = ResetDraws(*(jnp.float64(x) for x in u[:3]), others=jnp.asarray(u[3:]))
                state = reset_fn(rd)
                ref = ref_team_reset(
                    inst, weights, u[0], list(u[3:]), u[1], u[2], models=params.models.names
                )
                assert state.positions.tolist() == ref.pos
            me = ref.pos[ref.decider]
            a = me if rng.random() < 0.2 else int(rng.integers(k))
            u = rng.random(4)
            state, reward, term, trunc, _ = step_fn(
                state, a, StepDraws(*(jnp.float64(x) for x in u))
            )
            r_ref, term_ref, trunc_ref = ref_team_step(ref, inst, a, tuple(u), horizon=200)
            assert float(state.t) == pytest.approx(ref.game.t, rel=1e-12)
            assert (float(reward), bool(term), bool(trunc)) == (r_ref, term_ref, trunc_ref)
            assert state.positions.tolist() == ref.pos and int(state.decider) == ref.decider
            assert int(state.target) == ref.game.target and int(state.n) == ref.game.n
            np.testing.assert_allclose(np.asarray(state.avg), ref.game.avg, rtol=1e-12)
            checked += 1
        return checked


@pytest.mark.parametrize(
    "patrollers",
    [2, pytest.param(3, marks=pytest.mark.slow), pytest.param(5, marks=pytest.mark.slow)],
)
def test_the_jax_team_against_the_plain_reference(patrollers):
    inst = generate_instance(6, seed=7)
    for attacker in ("MIA", "MISA", "MVA", "PA"):
        assert _compare_with_reference(inst, attacker, patrollers, seed=patrollers, steps=300)
    # N > K: start vertices with replacement.
    assert _compare_with_reference(generate_instance(3, seed=2), "SIA", 5, seed=1, steps=200)


@pytest.mark.parametrize("layout", ["flat", "graph"])
def test_a_padded_team_plays_as_the_smaller_team_draw_for_draw(layout):
    """Four patrollers of which two play (``team_size``, how games of several team sizes
    stack): the other two never decide, arrive, occupy a vertex (MVA waits on any that
    is) or show in the view, so the game and the observation are the team of two's."""
    inst = generate_instance(7, seed=3)
    obs = ObsConfig(layout=layout, teammates=layout == "graph")
    small = make_params(inst, "dr", obs=obs, patrollers=2)
    padded = make_params(inst, "dr", obs=obs, patrollers=4, team_size=2)
    rng = np.random.default_rng(1)
    fields = ("t", "last", "avg", "target", "end", "deadline", "captures", "pos", "decider")
    for _ in range(6):
        u = jnp.asarray(rng.random(6), jnp.float32)
        s2 = jit_reset_from_draws(ResetDraws(u[0], u[1], u[2], others=u[3:4]), small)
        s4 = jit_reset_from_draws(ResetDraws(u[0], u[1], u[2], others=u[3:6]), padded)
        for _ in range(300):
            a = int(rng.integers(7))
            d = StepDraws(*jnp.asarray(rng.random(4), jnp.float32))
            s2, r2, te2, tr2, _ = jit_transition(s2, a, d, small)
            s4, r4, te4, tr4, _ = jit_transition(s4, a, d, padded)
            for f in fields:
                np.testing.assert_array_equal(getattr(s2, f), getattr(s4, f), err_msg=f)
            np.testing.assert_array_equal(s2.positions, s4.positions[:2])
            np.testing.assert_array_equal(jit_observation(s2, small), jit_observation(s4, padded))
            assert (float(r2), bool(te2), bool(tr2)) == (float(r4), bool(te4), bool(tr4))
            if te2 or tr2:
                break
    with pytest.raises(PatrolError, match="team_size: 1 to patrollers"):
        make_params(inst, patrollers=2, team_size=3)


def test_team_observation_is_the_deciders_view():
    params = make_params(line(attack_times=(50.0, 50.0)), "MIA", patrollers=2)
    obs, state = jit_reset(jax.random.key(0), params)
    assert obs.shape == (params.observation_size,) == (1 + 5 * 2,)
    state, *_ = jit_transition(state, int(1 - state.positions[0]), _draws(), params)
    obs = observation(state, params)
    k = 2
    me = int(state.positions[1])
    other = int(state.positions[0])
    assert obs[1 + k + me] == 1.0 and obs[1 + 2 * k + other] == 1.0  # own vertex; teammate at
    assert obs[1 + 3 * k + (1 - other)] == 1.0  # the teammate heads to the other vertex
    assert obs[1 + 4 * k + (1 - other)] == pytest.approx(10.0)  # and gets there in 10


def test_a_team_refuses_the_graph_layout_and_a_team_of_none():
    with pytest.raises(PatrolError, match="patrollers"):
        make_params(line(), "MIA", patrollers=2, obs=ObsConfig(layout="graph"))
    with pytest.raises(PatrolError, match="patrollers"):
        make_params(line(), "MIA", patrollers=0)


@pytest.mark.parametrize("model", ["MIA", "AIA", "MISA", "SIA", "MVA", "PA"])
def test_the_belief_of_a_team_never_rules_out_the_true_model(model):
    inst = generate_instance(7, seed=5)
    obs = ObsConfig(belief=True, last_capture=True)
    params = make_params(inst, model, patrollers=3, obs=obs, horizon=150)
    k = inst.num_vertices
    assert params.observation_size == 1 + 5 * k + (k + 2) + (6 + k)
    rng = np.random.default_rng(0)
    truth = params.known.index(model)
    captures = 0
    for game in range(3):
        obs_v, state = jit_reset(jax.random.key(game), params)
        for i in range(150):
            a = int(rng.integers(k))
            key = jax.random.key(1000 * game + i)
            obs_v, state, reward, term, trunc, _ = jit_step(key, state, a, params)
            assert obs_v.shape == (params.observation_size,)
            posterior, threat = jit_posterior(state.belief, params)
            assert float(posterior[truth]) > 0 and abs(float(posterior.sum()) - 1) < 1e-4
            captures += int(reward > 0)
            if term or trunc:
                break
    assert captures > 0 or model == "MVA"
