"""The Gymnasium environment: API conformance, seeding, rendering, Stable-Baselines3."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import patrolrl  # noqa: F401  (registers the env)
from patrolrl.instances import generate_instance


def test_check_env_passes():
    env = gym.make("patrolrl/Patrol-v0", instance=generate_instance(6, 1), attacker="MIA")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*maximum value is infinity.*")
        check_env(env.unwrapped)


@pytest.mark.parametrize("instance", [None, "grid"])
def test_seeding_reproduces_games(instance):
    def play(seed):
        env = gym.make("patrolrl/Patrol-v0", instance=instance, attacker="dr")
        obs, info = env.reset(seed=seed)
        out = [obs.tolist(), info["attacker"]]
        rng = np.random.default_rng(0)
        for _ in range(50):
            obs, r, term, trunc, info = env.step(int(rng.integers(env.action_space.n)))
            out.append((obs.tolist(), r, term, trunc))
            if term or trunc:
                obs, info = env.reset()
        return out

    assert play(3) == play(3)
    assert play(3) != play(4)


def test_env_options_and_info():
    env = gym.make(
        "patrolrl/Patrol-v0",
        attacker="MVA",
        horizon=5,
        obs={"include_time": False, "one_hot_history": True},
    )
    obs, info = env.reset(seed=0)
    assert obs.shape == (10 * 10 + 10,) and info["attacker"] == "MVA"
    total = 0
    for i in range(5):
        obs, r, term, trunc, info = env.step(i)
        total += 1
        if term:
            break
    assert term or trunc
    assert set(info) >= {"captured", "attack_succeeded", "captures", "length", "attacker"}
    assert info["length"] == total


def test_rgb_render():
    env = gym.make("patrolrl/Patrol-v0", render_mode="rgb_array", attacker="MIA")
    env.reset(seed=1)
    for a in (1, 2, 3, 4):
        env.step(a)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 0  # not a blank frame


@pytest.mark.slow
def test_stable_baselines3_runs_unchanged():
    import stable_baselines3 as sb3
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("patrolrl/Patrol-v0", n_envs=2, seed=0, env_kwargs={"attacker": "dr"})
    model = sb3.PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (2,)


@pytest.mark.parametrize("name", ["MIA-0", "PA-1"])
def test_shared_traces_replay_through_gymnasium(name):
    import json

    from support import SHARED

    from patrolrl.instances import instance_from_dict

    data = json.loads((SHARED / "traces" / f"{name}.json").read_text())
    env = gym.make(
        "patrolrl/Patrol-v0",
        instance=instance_from_dict(data["instance"]),
        attacker=data["attacker"],
        horizon=data["horizon"],
    )
    obs, _ = env.reset(seed=0, options={"start": data["start"]})
    assert obs[1 : 1 + 5].tolist() == [data["start"]] * 5
    for action, expected in zip(data["actions"], data["steps"], strict=True):
        obs, reward, term, trunc, info = env.step(action)
        assert obs[0] == pytest.approx(expected["t"], abs=1e-4)
        assert (reward, term, trunc) == (
            expected["reward"],
            expected["terminated"],
            expected["truncated"],
        )


@pytest.mark.parametrize("backend", ["numpy", "jax"])
def test_a_team_in_the_gymnasium_env(backend):
    env = gym.make("patrolrl/Patrol-v0", patrollers=3, attacker="MIA", horizon=40, backend=backend)
    assert env.unwrapped.backend == backend
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=2)
    assert obs.shape == (1 + 5 * 10,)
    deciders = []
    for _ in range(200):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        deciders.append(info["decider"])
        if term or trunc:
            break
    # Every patroller chooses at t = 0 in index order: patrollers 1 and 2 decide next.
    assert deciders[:2] == [1, 2] and set(deciders) <= {0, 1, 2}
    with pytest.raises(ValueError, match="team"):
        env.reset(options={"start": 0})
