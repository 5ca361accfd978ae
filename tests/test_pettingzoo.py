"""The two-sided PettingZoo game: PettingZoo's API test, the attacker's mask, and the same game
as the JAX engine under the same policies and draws."""

from __future__ import annotations

import re
from pathlib import Path

import jax
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test, state_test
from pettingzoo.utils.conversions import parallel_to_aec
from support import jit_reset, jit_step

from patrolrl.game import make_params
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


@pytest.mark.slow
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
        pz_positions.append(int(env.game_state.pos))

    # The engine, facing MIA itself, on the same keys.
    params = make_params(inst, "MIA", horizon=300)
    key = jax.random.key(seed)
    key, k_reset = jax.random.split(key)
    o, state = jit_reset(k_reset, params)
    state = state.replace(attacker=0)
    rewards, positions = [], []
    done = False
    while not done:
        key, k_step = jax.random.split(key)
        move = greedy_patroller(np.asarray(o), k)
        o, state, r, term, trunc, _ = jit_step(k_step, state, move, params)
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
            pos = int(env.game_state.pos)
            assert mask[pos] == 0 and mask.sum() == env.params.num_vertices - 1
            target = int(np.flatnonzero(mask)[0])
        else:
            target = 12345  # ignored where it is not asked
        obs, *_ = env.step({PATROLLER: int(np.argmax(obs[PATROLLER][-10:])), ATTACKER: target})
    assert seen_asked


def test_plain_sample_loop_never_raises():
    """100 games with ``action_space(a).sample()`` for both agents, masks ignored."""
    env = PatrolParallelEnv()
    for a in env.possible_agents:
        env.action_space(a).seed(0)
    asked = remapped = 0
    for game in range(100):
        env.reset(seed=game)
        while env.agents:
            actions = {a: env.action_space(a).sample() for a in env.agents}
            pos = int(env.game_state.pos)
            _, _, _, _, infos = env.step(actions)
            if infos[ATTACKER]["attacked"]:
                asked += 1
                remapped += int(actions[ATTACKER] == pos)
                assert infos[ATTACKER]["target"] != pos
    assert asked > 0 and remapped > 0  # the loop met forbidden targets


def until_asked(env: PatrolParallelEnv, seed: int) -> None:
    """Reset and play until the attacker is asked."""
    obs, _ = env.reset(seed=seed)
    while not obs[ATTACKER]["action_mask"].any():
        obs, *_ = env.step({PATROLLER: 0, ATTACKER: 0})


def test_a_forbidden_target_attacks_the_nearest_allowed_vertex():
    env = PatrolParallelEnv(horizon=400)
    until_asked(env, 3)
    pos = int(env.game_state.pos)
    _, _, _, _, infos = env.step({PATROLLER: 0, ATTACKER: pos})
    nearest = pos - 1 if pos > 0 else 1  # ties go to the lower index
    assert infos[ATTACKER]["target"] == nearest == int(env.game_state.target)
    until_asked(env, 3)
    with pytest.raises(ValueError, match="not a vertex"):  # outside the action space
        env.step({PATROLLER: 0, ATTACKER: env.params.num_vertices})


def test_parallel_seed_test():
    parallel_seed_test(lambda: PatrolParallelEnv(horizon=200), num_cycles=200)


@pytest.mark.filterwarnings("ignore:.*infinity")  # observations are unbounded too
def test_state_is_the_global_state():
    env = PatrolParallelEnv(horizon=300)
    with pytest.raises(RuntimeError, match="reset"):
        env.state()
    state_test(parallel_to_aec(PatrolParallelEnv(horizon=300)), env, num_cycles=100)
    obs, _ = env.reset(seed=1)
    k = env.params.num_vertices
    seen_attack = False
    while True:
        s = env.state()
        assert env.state_space.contains(s)
        p, a = obs[PATROLLER], obs[ATTACKER]["observation"]
        np.testing.assert_array_equal(s[: p.size], p)
        np.testing.assert_array_equal(s[p.size : p.size + a.size], a)
        attack = s[p.size + a.size :]
        target = int(env.game_state.target)
        if target >= 0:
            seen_attack = True
            assert attack[target] == 1 and attack[:k].sum() == 1
            left = float(env.game_state.end) - float(env.game_state.t)
            assert attack[k] == np.float32(max(left, 0.0))
        else:
            assert not attack.any()
        if not env.agents:
            break
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert seen_attack


def test_render_rgb_array():
    env = PatrolParallelEnv(render_mode="rgb_array", horizon=50)
    env.reset(seed=0)
    env.step({PATROLLER: 1, ATTACKER: 0})
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    plain = PatrolParallelEnv(horizon=50)
    plain.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert plain.render() is None
    with pytest.raises(ValueError, match="render_mode"):
        PatrolParallelEnv(render_mode="human")


def test_the_docs_step_loop_runs():
    """The Python block of the PettingZoo section of docs/exploitability.md, as written."""
    doc = (Path(__file__).parents[1] / "docs" / "exploitability.md").read_text()
    section = doc[doc.index("## The two-sided game for multi-agent libraries") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert "while env.agents" in code and "env.step(" in code
    scope: dict = {}
    exec(compile(code, "docs/exploitability.md", "exec"), scope)
    assert not scope["env"].agents  # the game ran to its end


def test_team_aec_env_passes_the_api_test_and_follows_the_game():
    from pettingzoo.test import api_test

    from patrolrl.integrations.pettingzoo_team import PatrolTeamEnv

    api_test(PatrolTeamEnv(patrollers=3, horizon=30), num_cycles=120, verbose_progress=False)
    env = PatrolTeamEnv(patrollers=2, attacker="MIA", horizon=50)
    env.reset(seed=1)
    # Every patroller chooses at t = 0, in index order; then the next arrival decides.
    assert env.agent_selection == "patroller_0"
    env.step(int(env.game_state.positions[1]))
    assert env.agent_selection == "patroller_1" and float(env.game_state.t) == 0.0
    env.step(int(env.game_state.positions[0]))
    for _ in range(60):
        state = env.game_state
        if not env.agents:
            break
        obs, reward, term, trunc, _ = env.last()
        agent = env.agent_selection
        assert obs.shape == (1 + 5 * 10,)
        if not (term or trunc):  # the game's decider moves (dead agents then leave in turn)
            assert agent == f"patroller_{int(state.decider)}"
        assert len({env.rewards[a] for a in env.agents}) == 1  # the team's reward
        env.step(None if term or trunc else env.action_space(agent).sample())
