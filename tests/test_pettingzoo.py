"""The two-sided PettingZoo game: PettingZoo's API test, the attacker's mask, and the same game
as the JAX engine under the same policies and draws."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from patrolrl.game import make_params
from patrolrl.game.env import reset, step
from patrolrl.instances import generate_instance
from patrolrl.integrations.pettingzoo import ATTACKER, PATROLLER, PatrolParallelEnv


def test_parallel_api_test():
    parallel_api_test(PatrolParallelEnv(horizon=200), num_cycles=400)


def greedy_patroller(obs: np.ndarray, k: int) -> int:
    """Go to the idlest vertex (lowest index among ties), read from the observation."""
    return int(np.argmax(obs[-k:]))


def mia_attacker(a_obs: np.ndarray, mask: np.ndarray, k: int) -> int:
    idle = a_obs[1 + k : 1 + 2 * k]
    return int(np.argmax(np.where(mask > 0, idle, -np.inf)))


@pytest.mark.parametrize("seed", [0, 1])
def test_same_game_as_the_engine_against_mia(seed):
    inst = generate_instance(7, 2)
    k = inst.num_vertices
    env = PatrolParallelEnv(inst, horizon=300)
    obs, _ = env.reset(seed=seed)
    pz_rewards, pz_positions, asked = [], [], 0
    while env.agents:
        mask = obs[ATTACKER]["action_mask"]
        asked += int(mask.any())
        target = mia_attacker(obs[ATTACKER]["observation"], mask, k) if mask.any() else 0
        move = greedy_patroller(obs[PATROLLER], k)
        obs, rew, term, trunc, _ = env.step({PATROLLER: move, ATTACKER: target})
        assert rew[ATTACKER] == -rew[PATROLLER]
        pz_rewards.append(rew[PATROLLER])
        pz_positions.append(int(env.state.pos))

    # The engine, facing MIA itself, on the same keys.
    params = make_params(inst, "MIA", horizon=300)
    key = jax.random.key(seed)
    key, k_reset = jax.random.split(key)
    o, state = reset(k_reset, params)
    state = state.replace(attacker=0)
    rewards, positions = [], []
    done = False
    while not done:
        key, k_step = jax.random.split(key)
        move = greedy_patroller(np.asarray(o), k)
        o, state, r, term, trunc, _ = step(k_step, state, move, params)
        rewards.append(float(r))
        positions.append(int(state.pos))
        done = bool(term) or bool(trunc)
    assert positions == pz_positions
    assert rewards == pz_rewards
    assert asked >= 1


def test_the_attacker_is_masked_where_it_is_not_asked():
    env = PatrolParallelEnv(horizon=50)
    obs, _ = env.reset(seed=3)
    assert not obs[ATTACKER]["action_mask"].any()  # t = 0 < deadline
    seen_asked = False
    while env.agents:
        mask = obs[ATTACKER]["action_mask"]
        if mask.any():
            seen_asked = True
            pos = int(env.state.pos)
            assert mask[pos] == 0 and mask.sum() == env.params.num_vertices - 1
            with pytest.raises(ValueError, match="action_mask"):
                env.step({PATROLLER: 0, ATTACKER: pos})
            target = int(np.flatnonzero(mask)[0])
        else:
            target = 12345  # ignored where it is not asked
        obs, *_ = env.step({PATROLLER: int(np.argmax(obs[PATROLLER][-10:])), ATTACKER: target})
    assert seen_asked
