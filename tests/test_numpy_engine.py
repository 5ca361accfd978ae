"""The plain-numpy engine against the JAX engine: the same transitions on the same draws, the
shared traces, and the same distribution of returns on every attacker."""

from __future__ import annotations

import json
from functools import partial

import gymnasium as gym
import jax
import numpy as np
import pytest
from support import TRACES, jit_observation, jit_reset_from_draws, jit_transition

from patrolrl.experiments.evaluate import evaluate
from patrolrl.game import (
    ObsConfig,
    ResetDraws,
    StepDraws,
    make_params,
)
from patrolrl.game.attackers import attacker_names
from patrolrl.game.numpy_engine import NumpyGame
from patrolrl.game.numpy_team import NumpyTeam
from patrolrl.instances import generate_instance, instance_from_dict, load_instance
from patrolrl.patrollers import max_idleness_patroller

BLOCKS = ObsConfig(last_capture=True, mean_idleness=True)


@pytest.mark.parametrize("attacker", [*attacker_names(), "dr"])
@pytest.mark.parametrize("pass_through", [False, True], ids=["direct", "pass-through"])
def test_same_transitions_as_jax_on_the_same_draws(attacker, pass_through):
    inst = generate_instance(7, 4) if not pass_through else load_instance("1r5", seed=2)
    with jax.enable_x64(True):
        params = make_params(inst, attacker, obs=BLOCKS, horizon=150, pass_through=pass_through)
        step_fn = partial(jit_transition, params=params)
        obs_fn = partial(jit_observation, params=params)
        game = NumpyGame(params)
        rng = np.random.default_rng(11)
        state = None
        for i in range(400):
            if state is None:
                u = rng.random(3)
                state = jit_reset_from_draws(ResetDraws(*u), params)
                obs = game.reset(*u)
                np.testing.assert_allclose(obs, obs_fn(state), rtol=1e-6)
            k = inst.num_vertices
            action = game.pos if rng.random() < 0.2 else int(rng.integers(k))
            u = rng.random(4)
            state, reward, term, trunc, info = step_fn(state, action, StepDraws(*u))
            got = game.step(action, *u)
            ctx = f"step {i}"
            assert got[:3] == (float(reward), bool(term), bool(trunc)), ctx
            assert got[3] == bool(info["captured"]), ctx
            assert game.t == pytest.approx(float(state.t), rel=1e-12), ctx
            assert (game.target, game.captures) == (int(state.target), int(state.captures)), ctx
            np.testing.assert_allclose(game.last, state.last, rtol=1e-12, err_msg=ctx)
            np.testing.assert_allclose(game.avg, state.avg, rtol=1e-9, atol=1e-9, err_msg=ctx)
            np.testing.assert_allclose(game.observation(), obs_fn(state), rtol=1e-6, err_msg=ctx)
            if term or trunc:
                state = None


@pytest.mark.parametrize(
    ("attacker", "patrollers", "pass_through"),
    [("MIA", 2, False), ("MVA", 3, False), ("PA", 3, True), ("dr", 2, True), ("MISA", 8, False)],
)
def test_the_team_game_as_jax_plays_it_on_the_same_draws(attacker, patrollers, pass_through):
    # 8 patrollers on 7 vertices start with replacement; MVA and PA wait while a teammate
    # holds their vertex; pass-through marks the vertices each patroller's path crosses.
    inst = generate_instance(7, 4) if not pass_through else load_instance("1r5", seed=2)
    with jax.enable_x64(True):
        params = make_params(
            inst, attacker, obs=BLOCKS, horizon=120, pass_through=pass_through,
            patrollers=patrollers,
        )  # fmt: skip
        step_fn = partial(jit_transition, params=params)
        obs_fn = partial(jit_observation, params=params)
        game = NumpyTeam(params)
        rng = np.random.default_rng(5)
        state, games, captures = None, 0, 0
        for i in range(600):
            if state is None:
                u = rng.random(3 + patrollers - 1)
                draws = ResetDraws(*u[:3], None, np.asarray(u[3:]))
                state = jit_reset_from_draws(draws, params)
                obs = game.reset(*u)
                np.testing.assert_array_equal(game.positions, state.positions)
                np.testing.assert_allclose(obs, obs_fn(state), rtol=1e-6)
                games += 1
            here = int(game.positions[game.decider])
            k = inst.num_vertices
            action = here if rng.random() < 0.2 else int(rng.integers(k))
            u = rng.random(4)
            state, reward, term, trunc, info = step_fn(state, action, StepDraws(*u))
            got = game.step(action, *u)
            ctx = f"step {i}"
            assert got[:4] == (float(reward), bool(term), bool(trunc), bool(info["captured"])), ctx
            assert (game.decider, game.chosen, game.n) == (
                int(state.decider), int(state.chosen), int(state.n)
            ), ctx  # fmt: skip
            assert game.t == pytest.approx(float(state.t), rel=1e-12), ctx
            assert (game.target, game.captures) == (int(state.target), int(state.captures)), ctx
            np.testing.assert_array_equal(game.positions, state.positions, err_msg=ctx)
            np.testing.assert_array_equal(game.dest, state.dest, err_msg=ctx)
            np.testing.assert_allclose(game.arrive_at, state.arrive, rtol=1e-12, err_msg=ctx)
            np.testing.assert_allclose(game.last, state.last, rtol=1e-12, err_msg=ctx)
            np.testing.assert_allclose(game.observation(), obs_fn(state), rtol=1e-6, err_msg=ctx)
            if term or trunc:
                captures += game.captures
                state = None
    assert games > 3 and captures > 0  # several games, and some captures in them


@pytest.mark.parametrize("path", TRACES, ids=[p.stem for p in TRACES])
def test_shared_traces_replay_through_numpy(path):
    data = json.loads(path.read_text())
    inst = instance_from_dict(data["instance"], str(path))
    game = NumpyGame(make_params(inst, data["attacker"], horizon=data["horizon"]))
    game.reset(0.0, 0.0, 0.0)
    game.place(data["start"])
    for action, expected in zip(data["actions"], data["steps"], strict=True):
        reward, term, trunc, *_ = game.step(action, 0.5, 0.5, 0.5, 0.5)
        assert game.t == pytest.approx(expected["t"], abs=1e-6)
        assert (reward, term, trunc) == (
            expected["reward"],
            expected["terminated"],
            expected["truncated"],
        )
        assert game.target == expected["target"]
        if expected["end"] is not None:
            assert game.end == pytest.approx(expected["end"], abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("attacker", attacker_names())
def test_same_distribution_of_returns_as_jax(attacker):
    # MI-P on the Gymnasium env (numpy engine) and in the JAX evaluator, 400 games each.
    inst = generate_instance(8, 1)
    env = gym.make("patrolrl/Patrol-v0", instance=inst, attacker=attacker).unwrapped
    assert env.backend == "numpy"
    rng = np.random.default_rng(0)
    returns = []
    for g in range(400):
        env.reset(seed=g)
        total, done = 0.0, False
        while not done:
            s = env._game
            idle = np.where(np.arange(8) == s.pos, -1.0, s.t - s.last)
            best = np.flatnonzero(idle == idle.max())
            _, r, term, trunc, _ = env.step(int(rng.choice(best)))
            total += r
            done = term or trunc
        returns.append(total)
    (cell,) = evaluate(
        max_idleness_patroller, make_params(inst, attacker), [attacker], 400, show_progress=False
    )
    se = np.hypot(np.std(returns, ddof=1) / np.sqrt(400), cell.stderr)
    assert abs(np.mean(returns) - cell.mean_return) <= 4 * se + 1e-9, (np.mean(returns), cell)


def test_backends_and_the_belief_block():
    env = gym.make("patrolrl/Patrol-v0", obs={"belief": True}, backend="auto").unwrapped
    assert env.backend == "jax"
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    with pytest.raises(Exception, match="belief block needs the JAX engine"):
        gym.make("patrolrl/Patrol-v0", obs={"belief": True}, backend="numpy")
    with pytest.raises(ValueError, match="backend"):
        gym.make("patrolrl/Patrol-v0", backend="torch")
    # The graph layout too: a clear line on numpy (it once stepped the vector layout's code
    # into the graph's observation space and failed deep inside), the JAX engine on auto.
    with pytest.raises(Exception, match="graph layout needs the JAX engine"):
        gym.make("patrolrl/Patrol-v0", obs={"layout": "graph"}, backend="numpy")
    env = gym.make("patrolrl/Patrol-v0", obs={"layout": "graph"}, backend="auto").unwrapped
    assert env.backend == "jax" and env.reset(seed=0)[0].shape == env.observation_space.shape
