"""The critic's block (``critic_state``): the game's hidden state at the end of a training
observation, read by the critic and never by the actor, and left out when a policy plays."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support import jit_observation, jit_reset, line

from patrolrl.cli.main import main
from patrolrl.errors import PatrolError
from patrolrl.game import make_params
from patrolrl.game.env import start_attack
from patrolrl.game.graph_obs import mean_distance
from patrolrl.game.hidden_state import hidden_state
from patrolrl.game.numpy_engine import NumpyGame
from patrolrl.game.types import ObsConfig
from patrolrl.gym_env import PatrolEnv
from patrolrl.training.networks import GRUActorCritic, unroll

MODELS = ["MIA", "AIA", "PA"]


def _line():
    """0 -10- 1 -10- 2: m = (10 + 10 + 20) / 3."""
    return line((10.0, 10.0), (1, 2, 3), (15, 25, 35), subset=(1,), preference=(0.2, 0.3, 0.5))


def _game(patrollers=1, team_size=None, **obs):
    cfg = ObsConfig(critic_state=True, **obs)
    return make_params(
        _line(), "AIA", obs=cfg, models=MODELS, patrollers=patrollers, team_size=team_size
    )


def test_the_block_holds_the_model_the_attack_and_the_deadline_exactly():
    params = _game()
    m = 40.0 / 3.0
    assert float(mean_distance(params)) == pytest.approx(m)
    _, state = jit_reset(jax.random.key(0), params)
    state = state.replace(pos=jnp.int32(0), t=jnp.float32(5.0), deadline=jnp.float32(12.0))
    expected = [0, 1, 0, 0, 0, 0, 0, 7.0 / m]  # AIA; no attack; its next chance in 7
    np.testing.assert_allclose(hidden_state(state, params), expected, rtol=1e-6)
    attacked = start_attack(state, 2, params)  # ends at 5 + 35; 20 away from vertex 0
    expected = [0, 1, 0, 1, 35.0 / m, 20.0 / m, 20.0 / m, 0]
    np.testing.assert_allclose(hidden_state(attacked, params), expected, rtol=1e-6)
    # Last of the observation, after everything the patroller sees, whose length counts it.
    obs = jit_observation(attacked, params)
    plain = jit_observation(attacked, params.replace(obs=params.obs.played()))
    assert obs.shape == (params.observation_size,) == (plain.shape[0] + len(MODELS) + 5,)
    np.testing.assert_array_equal(obs[: plain.shape[0]], plain)
    np.testing.assert_array_equal(obs[plain.shape[0] :], hidden_state(attacked, params))


@pytest.mark.parametrize("team_size", [None, 1])
def test_a_team_block_has_the_least_distance_of_the_patrollers_that_play(team_size):
    params = _game(patrollers=2, team_size=team_size)
    _, state = jit_reset(jax.random.key(1), params)
    state = state.replace(pos=jnp.int32(0), positions=jnp.array([0, 1], jnp.int32))
    block = hidden_state(start_attack(state, 2, params), params)
    m = 40.0 / 3.0
    team = 20.0 if team_size == 1 else 10.0  # the second patroller, 10 away, plays or not
    np.testing.assert_allclose(block[-3:-1], [20.0 / m, team / m], rtol=1e-6)


def _perturbed(obs, tail):
    return obs.at[..., obs.shape[-1] - tail :].add(3.0)


def test_the_gru_actor_never_reads_the_block_one_step_or_unrolled():
    params = _game()
    tail = params.obs.critic_size(params.num_models)
    obs = jnp.stack([jit_reset(jax.random.key(s), params)[0] for s in range(6)]).reshape(3, 2, -1)
    net = GRUActorCritic(params.num_vertices, (16, 8), memory_size=4, critic_inputs=tail)
    memory, start = jnp.zeros((2, 4)), jnp.array([[True, True], [False, True], [False, False]])
    weights = net.init(jax.random.key(3), memory, obs[0], start[0])
    _, logits, value = unroll(net, weights, memory, obs, start)
    _, logits2, value2 = unroll(net, weights, memory, _perturbed(obs, tail), start)
    np.testing.assert_array_equal(logits, logits2)
    assert not np.allclose(value, value2)
    h = memory  # the unrolled values are the step-by-step ones
    for i in range(3):
        h, step_logits, step_value = net.apply(weights, h, obs[i], start[i])
        np.testing.assert_allclose(step_value, value[i], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(step_logits, logits[i], rtol=1e-5, atol=1e-6)


def test_an_env_and_the_numpy_engine_refuse_the_block():
    with pytest.raises(PatrolError, match="critic_state"):
        PatrolEnv(obs={"critic_state": True})
    with pytest.raises(PatrolError, match="critic's block"):
        NumpyGame(_game())


@pytest.mark.parametrize(("policy", "team"), [("mlp", 2), ("gnn", 2), ("gru", 1)])
def test_a_policy_plays_without_the_block_as_its_network_reads_it_in_training(policy, team):
    from patrolrl.training.config import TrainConfig
    from patrolrl.training.factories import (
        env_params_for,
        memory_logits,
        network_logits,
        obs_normalizer,
        policy_network,
        with_critic_zeros,
    )

    config = TrainConfig(policy=policy, patrollers=team, critic_state=True, hidden=(16, 8))
    config = config.with_models()
    trained_on = env_params_for(config, _line())
    played_on = trained_on.replace(obs=trained_on.obs.played())
    net, norm = policy_network(config, trained_on.num_vertices), obs_normalizer(config)
    mask, memory, start = trained_on.vertex_mask, jnp.zeros(config.memory_size), jnp.array(True)
    full0, _ = jit_reset(jax.random.key(0), trained_on)
    weights = (
        net.init(jax.random.key(1), memory, full0, start)
        if policy == "gru"
        else net.init(jax.random.key(1), full0)
    )
    stats = norm.create(full0.shape[0])
    for seed in range(3):
        _, state = jit_reset(jax.random.key(seed), trained_on)
        state = start_attack(state, 1, trained_on)
        full = jit_observation(state, trained_on)
        played = jit_observation(state, played_on)
        assert played.shape[0] == played_on.observation_size < full.shape[0]
        x = norm.normalize(stats, full)
        zeroed = norm.normalize(stats, with_critic_zeros(net, played))
        if policy == "gru":
            expected, value = net.apply(weights, memory, x, start, mask)[1:]
            got = memory_logits(net, norm)(weights, stats, memory, played, start, mask)[1]
            blind = net.apply(weights, memory, zeroed, start, mask)[2]
        else:
            expected, value = net.apply(weights, x, mask)
            got = network_logits(net, norm)(weights, stats, played, mask)
            blind = net.apply(weights, zeroed, mask)[1]
        # The actor: the same logits with the block's numbers or zeros; the critic reads them.
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
        assert not np.isclose(value, blind)


@pytest.mark.slow
def test_a_run_trains_with_the_block_and_plays_without_it(tmp_path):
    from patrolrl.patrollers.learned import load_patroller
    from patrolrl.training.policy import load_trained

    settings = tmp_path / "tiny.json"
    settings.write_text(json.dumps({"num_envs": 8, "num_steps": 16, "num_minibatches": 2}))
    run = tmp_path / "team"
    argv = ["train", "--critic-state", "--patrollers", "2", "--vertices", "6", "--steps"]
    argv += ["2048", "--out", str(run), "--no-progress", "--config", str(settings)]
    assert main(argv) == 0
    assert json.loads((run / "config.json").read_text())["config"]["critic_state"] is True
    trained = load_trained(run)
    assert not trained.env_params.obs.critic_state
    assert not load_patroller(run).obs.critic_state
    argv = ["evaluate", "--patroller", str(run), "--patrollers", "2", "--attacker", "MIA"]
    assert main([*argv, "--episodes", "4", "--json", "--no-progress"]) == 0
