"""A team of patrollers as a PettingZoo ``AECEnv`` (SPEC section 7).

:class:`PatrolTeamEnv` has the agents ``patroller_0`` ... ``patroller_{N-1}``. The game
decides who moves: ``agent_selection`` is the next decider (every patroller in index order
at ``t = 0``, then whoever arrives next), so each ``step`` is one transition of the JAX team
game (:mod:`patrolrl.game.team`) on the engine's own draws. Each agent observes the team
layout from its own place: its vertex, its teammates' vertices and destinations and when
they arrive (:func:`patrolrl.game.team.team_observation`). The reward is the team's: every
agent gets ``r`` per capture. When the game ends every agent is terminated (or truncated)
at once, and PettingZoo's dead-agent steps remove them.
"""

from __future__ import annotations

import functools
import os
from typing import Any

import gymnasium as gym
import jax
import numpy as np
from pettingzoo import AECEnv

from patrolrl.game.env import make_params, observation, reset, step
from patrolrl.gym_env import env_instance
from patrolrl.instances import Instance


@functools.cache
def _programs() -> tuple[Any, Any, Any]:
    """The jitted reset, step and observation, shared by every env (params are data)."""
    return jax.jit(reset), jax.jit(step), jax.jit(observation)


class PatrolTeamEnv(AECEnv):
    """The team game, one decision per step.

    Args:
        patrollers: N, the team's size (default 2).
        attacker: the attacker setting, as for ``gym.make("patrolrl/Patrol-v0")`` (default
            ``"dr"``).
        instance, instance_seed, deadlines: the instance, as for the Gymnasium env.
        horizon: H, arrivals before truncation.
    """

    metadata = {"name": "patrolrl_team_v0", "render_modes": [], "is_parallelizable": False}

    def __init__(
        self,
        patrollers: int = 2,
        attacker: Any = "dr",
        instance: Instance | str | os.PathLike[str] | None = None,
        instance_seed: int = 0,
        deadlines: str = "scaled",
        horizon: int = 1000,
    ) -> None:
        super().__init__()
        self.instance = env_instance(instance, instance_seed, deadlines)
        self.params = make_params(self.instance, attacker, horizon=horizon, patrollers=patrollers)
        self.possible_agents = [f"patroller_{i}" for i in range(int(patrollers))]
        k = self.instance.num_vertices
        size = self.params.observation_size
        self._obs_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        self._act_space = gym.spaces.Discrete(k)
        self._key: jax.Array | None = None
        self.game_state: Any = None

    def observation_space(self, agent: str) -> gym.Space:
        return self._obs_space

    def action_space(self, agent: str) -> gym.Space:
        return self._act_space

    def _decider(self) -> str:
        decider = getattr(self.game_state, "decider", None)
        return self.possible_agents[0 if decider is None else int(decider)]

    def observe(self, agent: str) -> np.ndarray:
        """``agent``'s view: the team observation as if it were deciding now."""
        state = self.game_state
        index = self.possible_agents.index(agent)
        if getattr(state, "positions", None) is not None:
            state = state.replace(decider=np.int32(index), pos=state.positions[index])
        return np.asarray(_programs()[2](state, self.params))

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        if seed is not None or self._key is None:
            self._key = jax.random.key(0 if seed is None else seed)
        self._key, sub = jax.random.split(self._key)
        _, self.game_state = _programs()[0](sub, self.params)
        self.agents = list(self.possible_agents)
        self.rewards = {a: 0.0 for a in self.agents}
        self._cumulative_rewards = {a: 0.0 for a in self.agents}
        self.terminations = {a: False for a in self.agents}
        self.truncations = {a: False for a in self.agents}
        self.infos = {a: {} for a in self.agents}
        self.agent_selection = self._decider()

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        if not self._act_space.contains(np.int64(action)):
            raise ValueError(
                f"{agent}: action {action!r} is not a vertex 0..{self._act_space.n - 1}"
            )
        self._cumulative_rewards[agent] = 0.0
        self._key, sub = jax.random.split(self._key)
        _, self.game_state, reward, term, trunc, info = _programs()[1](
            sub, self.game_state, int(action), self.params
        )
        r = float(reward)
        for a in self.agents:
            self.rewards[a] = r
            self.terminations[a] = bool(term)
            self.truncations[a] = bool(trunc)
            self.infos[a] = {"captured": bool(info["captured"]), "t": float(self.game_state.t)}
        self._accumulate_rewards()
        self.agent_selection = self._decider()


def team_env(**kwargs: Any) -> PatrolTeamEnv:
    """A :class:`PatrolTeamEnv` (PettingZoo's ``env()`` convention)."""
    return PatrolTeamEnv(**kwargs)
