"""Stable-Baselines3 on the batched JAX game: ``PPO("MlpPolicy", make_vec_env(32))``.

:func:`make_vec_env` returns a :class:`PatrolVecEnv`, an SB3 ``VecEnv`` whose ``num_envs``
games step in one jitted call (:class:`patrolrl.vector_env.GameBatch`) with SB3's own
conventions: an ended game is reset in the same step, the returned observation is the next
game's, and ``infos[i]["terminal_observation"]`` holds the last one (with
``"TimeLimit.truncated"`` for games cut by the horizon, and the ended game's ``captures``,
``length``, ``attacker``, ``captured`` and ``attack_succeeded``); other steps' infos are
empty, which keeps the per-step Python work small.

:func:`make_vec_env` wraps it in SB3's own ``VecMonitor`` (``monitor=False`` leaves it bare),
as SB3's ``make_vec_env`` wraps each env in a ``Monitor``: an ended game's info then also
holds ``info["episode"] = {"r", "l", "t"}`` (return, length, seconds since the start), so
``model.learn`` logs ``rollout/ep_rew_mean`` and ``rollout/ep_len_mean`` and
``evaluate_policy`` counts whole games. Attributes of the batch (``venv.batch``) reach
through the wrapper. Needs ``pip install "patrolrl[bench]"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from patrolrl.vector_env import INFO_KEYS, GameBatch


class PatrolVecEnv(VecEnv):
    """``num_envs`` patrolling games for SB3; keywords as for the Gymnasium env."""

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        self.batch = GameBatch(num_envs, **kwargs)
        k = self.batch.instance.num_vertices
        obs_space = gym.spaces.Box(0.0, np.inf, shape=(self.batch.obs_size,), dtype=np.float32)
        super().__init__(num_envs, obs_space, gym.spaces.Discrete(k))
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def reset(self) -> np.ndarray:
        seed = self._seed if self._seed is not None else int(np.random.randint(2**31 - 1))
        self._seed = None
        return self.batch.reset(seed)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs)

    def step_wait(self):
        if self.batch.state is None:
            self.batch.reset(int(np.random.randint(2**31 - 1)))
        obs, reward, term, trunc, extra, final_obs = self.batch.step_same(self._actions)
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():  # the ended games' last observation and their summary
            final = np.asarray(final_obs)
            for i in np.flatnonzero(dones):
                info = infos[i]
                info["terminal_observation"] = final[i]
                info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                for j, key in enumerate(INFO_KEYS):
                    info[key] = bool(extra[i, j]) if j < 2 else int(extra[i, j])
        return obs, reward.astype(np.float32), dones, infos

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        self._seed = seed
        return [seed] * self.num_envs

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.batch, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.batch, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any):
        fn = getattr(self.batch, method_name)
        return [fn(*args, **kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


def make_vec_env(num_envs: int = 32, *, monitor: bool = True, **kwargs: Any) -> VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` games (keywords as for ``patrolrl/Patrol-v0``).

    With ``monitor`` (the default) the :class:`PatrolVecEnv` is wrapped in SB3's
    ``VecMonitor``, which adds ``info["episode"]`` where a game ends, so that SB3 logs
    ``rollout/ep_rew_mean``; ``monitor=False`` returns the bare :class:`PatrolVecEnv`.
    """
    venv = PatrolVecEnv(num_envs, **kwargs)
    return VecMonitor(venv) if monitor else venv
