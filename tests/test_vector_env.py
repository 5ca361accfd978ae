"""The batched Gymnasium VectorEnv and the Stable-Baselines3 VecEnv on the same batch."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import patrolrl  # noqa: F401  (registers the env)
from patrolrl.vector_env import PatrolVectorEnv


def make(n=6, **kw):
    return gym.make_vec(
        "patrolrl/Patrol-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw
    )


def test_make_vec_gives_the_batched_env_with_batched_spaces():
    env = make(6, attacker="MIA", instance="1r5")
    assert isinstance(env.unwrapped, PatrolVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, infos = env.reset(seed=0)
    assert obs.shape == (6, env.single_observation_space.shape[0]) and obs in env.observation_space
    assert env.single_action_space.n == 12 and env.action_space.shape == (6,)
    obs, reward, term, trunc, infos = env.step(env.action_space.sample())
    assert obs in env.observation_space and reward.dtype == np.float32
    assert {"captured", "attack_succeeded", "captures", "length", "attacker"} <= set(infos)
    assert infos["_captured"].all() and (infos["length"] == 1).all()


def test_next_step_autoreset():
    env = make(8, attacker="MIA", horizon=5)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    ended = np.zeros(8, bool)
    for _ in range(40):
        obs, reward, term, trunc, infos = env.step(rng.integers(10, size=8))
        # The step after an end restarts the game: reward 0, no end, a fresh game (t = 0).
        assert np.all(reward[ended] == 0) and not np.any((term | trunc)[ended])
        assert np.all(obs[ended, 0] == 0.0) and np.all(infos["length"][ended] == 0)
        ended = term | trunc
    # With a horizon of 5, every game is truncated or terminated within 5 transitions.
    assert infos["length"].max() <= 5


def test_seeding_is_deterministic_and_wrappers_accept_it():
    def roll(seed):
        env = RecordEpisodeStatistics(make(4, attacker="dr"))
        env.reset(seed=seed)
        out = []
        for t in range(60):
            obs, reward, *_ = env.step(np.arange(4) + t % 10)
            out.append(obs.copy())
        return np.stack(out)

    np.testing.assert_array_equal(roll(3), roll(3))
    assert not np.array_equal(roll(3), roll(4))


@pytest.mark.slow
def test_sb3_adapter_conventions_and_ppo():
    from stable_baselines3 import PPO

    from patrolrl.integrations.sb3 import make_vec_env

    venv = make_vec_env(16, attacker="MIA", horizon=8)
    venv.seed(5)
    obs = venv.reset()
    assert obs.shape == (16, venv.observation_space.shape[0])
    seen_done = False
    for _ in range(30):
        venv.step_async(np.random.default_rng(0).integers(10, size=16))
        obs, rewards, dones, infos = venv.step_wait()
        for i in np.flatnonzero(dones):
            seen_done = True
            final = infos[i]["terminal_observation"]
            assert final.shape == obs[i].shape and final[0] > 0  # the ended game's last obs
            assert obs[i][0] == 0.0  # the next game's first obs
            # Cut by the horizon unless the attack succeeded (termination wins at step H).
            assert infos[i]["TimeLimit.truncated"] == (not infos[i]["attack_succeeded"])
            assert infos[i]["TimeLimit.truncated"] <= (infos[i]["length"] == 8)
    assert seen_done
    model = PPO("MlpPolicy", make_vec_env(32), n_steps=16, batch_size=128, n_epochs=1)
    model.learn(1024)
    assert model.num_timesteps >= 1024


@pytest.mark.slow
def test_sb3_adapter_logs_episode_statistics():
    """SB3's ``rollout/ep_rew_mean``: the adapter's ``VecMonitor`` adds ``info["episode"]``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import KVWriter, Logger
    from stable_baselines3.common.vec_env import VecMonitor

    from patrolrl.integrations.sb3 import PatrolVecEnv, make_vec_env

    class Capture(KVWriter):
        def __init__(self) -> None:
            self.dumps: list[dict] = []

        def write(self, key_values, key_excluded, step=0) -> None:
            self.dumps.append(dict(key_values))

    venv = make_vec_env(8, attacker="MIA", horizon=16)
    assert isinstance(venv, VecMonitor) and isinstance(venv.venv, PatrolVecEnv)
    assert venv.batch.obs_size == venv.observation_space.shape[0]  # reaches the batch
    assert isinstance(make_vec_env(2, monitor=False), PatrolVecEnv)
    venv.seed(0)
    venv.reset()
    episodes = []
    for _ in range(20):
        venv.step_async(np.zeros(8, dtype=np.int64))
        _, rewards, dones, infos = venv.step_wait()
        for i in np.flatnonzero(dones):
            assert "terminal_observation" in infos[i]
            episodes.append(infos[i]["episode"])
    assert episodes and all(set(e) == {"r", "l", "t"} for e in episodes)
    assert all(0 < e["l"] <= 16 for e in episodes)

    capture = Capture()
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[capture]))
    model.learn(256)
    logged = [d for d in capture.dumps if "rollout/ep_rew_mean" in d]
    assert logged and "rollout/ep_len_mean" in logged[-1]
    assert np.isfinite(logged[-1]["rollout/ep_rew_mean"])
