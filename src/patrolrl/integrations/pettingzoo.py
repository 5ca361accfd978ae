"""The two-sided game as a PettingZoo ``ParallelEnv``: a patroller and an attacker that learn.

:class:`PatrolParallelEnv` has the agents ``patroller`` and ``attacker``. Both act at every
step; the attacker is asked only where SPEC section 3 asks a learned attacker (no attack
under way and ``t >= deadline``), and its observation is a dict with the ``observation`` a
watching intruder sees and an ``action_mask`` that is all zeros where it is not asked (its
action is then ignored) and otherwise allows every vertex but the patroller's.

A target the mask forbids never raises, so a plain ``env.action_space(a).sample()`` loop
runs: where the attacker is not asked its action is ignored, and where it is asked and names
a forbidden vertex (the patroller's) the attack starts at the nearest allowed vertex by
index, ties to the lower index. The attacker may not wait (SPEC section 3), so a forbidden
target is not a lost turn; ``infos["attacker"]["target"]`` is the vertex attacked. Only an
action outside the action space (not a vertex ``0..K-1``) raises: the patroller's, or the
attacker's where it is asked.

One step is one transition of the JAX engine (:func:`patrolrl.game.env.transition`): the
attacker's answer to the last state starts its attack (as step 4 of the transition that led
to that state would have), then the patroller moves. The game is the engine's, on the same
random draws: a test plays both with the same policies and compares them. Rewards are zero-sum:
the patroller gets ``r`` per capture, the attacker ``-r``.

``state()`` is the global state for centralized critics (:attr:`~PatrolParallelEnv.state_space`):
the patroller's observation, the attacker's observation, the one-hot of the vertex under
attack and the attack's time left (both zero where none is under way). The engine's own
state is ``env.game_state``. ``render_mode="rgb_array"`` makes ``render()`` return the
picture of :func:`patrolrl.game.viewer.render_state`, as the Gymnasium env does.
"""

from __future__ import annotations

import functools
import os
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from pettingzoo import ParallelEnv

from patrolrl.adversaries.env import attacker_view
from patrolrl.game.env import attack_pending, make_params, reset, start_attack, step
from patrolrl.game.learned_attackers import attacker_observation_size
from patrolrl.game.types import EnvParams, EnvState
from patrolrl.gym_env import env_instance, env_obs_config
from patrolrl.instances import Instance

PATROLLER, ATTACKER = "patroller", "attacker"


@functools.cache
def _programs() -> tuple[Any, Any, Any]:
    """The jitted reset, step and attacker view, shared by every env (params are data)."""
    return jax.jit(reset), jax.jit(_step), jax.jit(attacker_view)


def _step(key: jax.Array, state: EnvState, action: jax.Array, target: jax.Array, params: EnvParams):
    """Start the attacker's attack if it was asked, then one transition."""
    asked = attack_pending(state)
    state = jax.tree.map(
        lambda a, s: jnp.where(asked, a, s), start_attack(state, target, params), state
    )
    return step(key, state, action, params)


class PatrolParallelEnv(ParallelEnv):
    """The patrolling game between a patroller and an attacker, both learning.

    Args:
        instance: an :class:`Instance`, a path or a bundled map name (by default the
            generated 10-vertex instance of seed 0).
        instance_seed, deadlines, obs: as for ``gym.make("patrolrl/Patrol-v0")``.
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns an RGB frame).
        Other keywords are the game options of :func:`patrolrl.game.make_params`.
    """

    metadata = {"name": "patrolrl_patrol_v0", "render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        instance: Instance | str | os.PathLike[str] | None = None,
        *,
        instance_seed: int = 0,
        deadlines: str = "scaled",
        obs: Any = None,
        render_mode: str | None = None,
        **game_options: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.instance = env_instance(instance, instance_seed, deadlines)
        self.params = make_params(self.instance, "dr", obs=env_obs_config(obs), **game_options)
        k = self.params.num_vertices
        self.possible_agents = [PATROLLER, ATTACKER]
        self.agents: list[str] = []
        self._spaces = {
            PATROLLER: gym.spaces.Box(-np.inf, np.inf, (self.params.observation_size,), np.float32),
            ATTACKER: gym.spaces.Dict(
                {
                    "observation": gym.spaces.Box(
                        -np.inf, np.inf, (attacker_observation_size(k),), np.float32
                    ),
                    "action_mask": gym.spaces.Box(0, 1, (k,), np.int8),
                }
            ),
        }
        self._actions = {a: gym.spaces.Discrete(k) for a in self.possible_agents}
        size = self.params.observation_size + attacker_observation_size(k) + k + 1
        self.state_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        self._slot = self.params.num_models
        self._key: jax.Array | None = None
        self.game_state: EnvState | None = None
        self._obs: dict[str, Any] | None = None
        self._allowed: np.ndarray | None = None

    def observation_space(self, agent: str) -> gym.Space:
        return self._spaces[agent]

    def action_space(self, agent: str) -> gym.Space:
        return self._actions[agent]

    def _observe(self, obs: jax.Array) -> dict[str, Any]:
        _, _, view = _programs()
        a_obs, allowed = view(self.game_state, self.params)
        self._allowed = np.asarray(allowed, bool)
        asked = bool(attack_pending(self.game_state))
        mask = self._allowed.astype(np.int8) * np.int8(asked)
        self._obs = {
            PATROLLER: np.asarray(obs, np.float32),
            ATTACKER: {"observation": np.asarray(a_obs, np.float32), "action_mask": mask},
        }
        return self._obs

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        if seed is not None or self._key is None:
            self._key = jax.random.key(0 if seed is None else seed)
        self._key, k = jax.random.split(self._key)
        reset_j, _, _ = _programs()
        obs, state = reset_j(k, self.params)
        self.game_state = state.replace(attacker=jnp.asarray(self._slot, jnp.int32))
        self.agents = list(self.possible_agents)
        return self._observe(obs), {a: {} for a in self.agents}

    def _target(self, target: int) -> int:
        """``target``, or the allowed vertex nearest to it by index (ties to the lower)."""
        assert self._allowed is not None
        if self._allowed[target]:
            return target
        allowed = np.flatnonzero(self._allowed)
        return int(allowed[np.argmin(np.abs(allowed - target))])

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, Any], ...]:
        if not self.agents:
            raise RuntimeError("step() after the game ended: call reset()")
        assert self.game_state is not None and self._key is not None
        k = self.params.num_vertices
        move = int(actions[PATROLLER])
        if not 0 <= move < k:
            raise ValueError(f"patroller: action {move} is not a vertex (0..{k - 1})")
        asked = bool(attack_pending(self.game_state))
        target = -1
        if asked:
            target = int(actions.get(ATTACKER, 0))
            if not 0 <= target < k:
                raise ValueError(f"attacker: action {target} is not a vertex (0..{k - 1})")
            target = self._target(target)
        self._key, key = jax.random.split(self._key)
        _, step_j, _ = _programs()
        obs, self.game_state, reward, term, trunc, info = step_j(
            key, self.game_state, move, max(target, 0), self.params
        )
        r = float(reward)
        done_term, done_trunc = bool(term), bool(trunc)
        observations = self._observe(obs)
        rewards = {PATROLLER: r, ATTACKER: -r}
        terminations = {a: done_term for a in self.agents}
        truncations = {a: done_trunc for a in self.agents}
        infos = {a: {"captured": bool(info["captured"]), "attacked": asked} for a in self.agents}
        if asked:
            infos[ATTACKER]["target"] = target
        if done_term or done_trunc:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state (``state_space``): both agents' observations, then the one-hot
        of the vertex under attack and the attack's time left (zeros where none is)."""
        if self.game_state is None or self._obs is None:
            raise RuntimeError("state() before reset()")
        s = self.game_state
        k = self.params.num_vertices
        target = int(s.target)
        attack = np.zeros(k + 1, np.float32)
        if target >= 0:
            attack[target] = 1.0
            attack[k] = max(float(s.end) - float(s.t), 0.0)
        return np.concatenate(
            [self._obs[PATROLLER], self._obs[ATTACKER]["observation"], attack]
        ).astype(np.float32)

    def render(self) -> np.ndarray | None:
        """An RGB frame (H, W, 3, uint8) of the game where ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: pass render_mode='rgb_array'")
            return None
        if self.game_state is None:
            return None
        from patrolrl.game.viewer import render_state

        s = jax.device_get(self.game_state)
        return render_state(
            self.instance,
            pos=int(s.pos),
            history=np.asarray(s.history),
            idleness=np.asarray(s.t - s.last)[: self.instance.num_vertices],
            target=int(s.target),
            end=float(s.end),
            t=float(s.t),
            captures=int(s.captures),
            attacker="learned",
        )


def parallel_env(**kwargs: Any) -> PatrolParallelEnv:
    """PettingZoo's conventional constructor name."""
    return PatrolParallelEnv(**kwargs)
