"""Many games in one jitted call: a Gymnasium ``VectorEnv`` and the batch behind it.

``gymnasium.make_vec("patrolrl/Patrol-v0", num_envs=N, vectorization_mode="vector_entry_point",
...)`` returns a :class:`PatrolVectorEnv`: all N games step in one jitted call and one
device-to-host transfer, following Gymnasium 1.x's default autoreset convention
(``AutoresetMode.NEXT_STEP``: the step after a game ends resets it, ignoring its action, with
reward 0). :class:`GameBatch` is the shared core; the Stable-Baselines3 adapter
(:mod:`patrolrl.integrations.sb3`) steps the same batch with SB3's same-step autoreset.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from patrolrl.game.env import (
    AttackerSpec,
    make_params,
    observation,
    reset_from_draws,
    transition,
)
from patrolrl.game.family import PRIOR_DRAWS
from patrolrl.game.types import EnvParams, ObsConfig, ResetDraws, StepDraws
from patrolrl.gym_env import env_instance, env_obs_config
from patrolrl.instances import Instance

INFO_KEYS = ("captured", "attack_succeeded", "captures", "length", "attacker")


def _pack(obs, reward, term, trunc, info):
    scalars = jnp.stack(
        [reward, term, trunc] + [info[k].astype(reward.dtype) for k in INFO_KEYS], axis=-1
    )
    return jnp.concatenate([obs, scalars.astype(jnp.float32)], axis=-1)


@jax.jit
def _reset_all(u: jax.Array, params: EnvParams):
    state = jax.vmap(reset_from_draws, in_axes=(0, None))(_reset_draws(u, 0), params)
    return state, _v_obs(state, params)


def _reset_draws(u: jax.Array, at: int) -> ResetDraws:
    """A reset's draws from columns ``at, at + 1, at + 2`` of ``u``, and the member of the
    scoring family's from the columns past ``FAMILY_AT[at]`` when ``u`` has them."""
    extra = FAMILY_AT[at]
    member = u[:, extra : extra + PRIOR_DRAWS] if u.shape[1] > extra else None
    return ResetDraws(u[:, at], u[:, at + 1], u[:, at + 2], member)


# Where a reset's family draws start in the host's block of uniforms: after the reset's
# three (a reset alone) or the step's seven (a step with its fresh game).
FAMILY_AT = {0: 3, 4: 7}


def _transitions(u, state, actions, params):
    """Every game's transition and a fresh game for each, from an (n, 7) block of uniforms
    drawn on the host (numpy's generator is cheaper here than a JAX key per step)."""
    v_transition = jax.vmap(transition, in_axes=(0, 0, 0, None))
    new, reward, term, trunc, info = v_transition(
        state, actions, StepDraws(u[:, 0], u[:, 1], u[:, 2], u[:, 3]), params
    )
    fresh = jax.vmap(reset_from_draws, in_axes=(0, None))(_reset_draws(u, 4), params)
    return new, fresh, reward, term, trunc, info


def _where(mask, a, b):
    return jax.tree.map(
        lambda x, y: jnp.where(mask.reshape((-1,) + (1,) * (x.ndim - 1)), x, y), a, b
    )


_v_obs = jax.vmap(observation, in_axes=(0, None))


@jax.jit
def _step_next(u, state, actions, needs_reset, params):
    """Next-step autoreset: games that ended last step restart now and ignore the action."""
    new, fresh, reward, term, trunc, info = _transitions(u, state, actions, params)
    state = _where(needs_reset, fresh, new)
    obs = _v_obs(state, params)
    reward = jnp.where(needs_reset, 0.0, reward)
    term, trunc = term & ~needs_reset, trunc & ~needs_reset
    info = _where(needs_reset, jax.tree.map(jnp.zeros_like, info), info)  # (K,) entries too
    info["attacker"] = state.attacker
    return state, _pack(obs, reward, term, trunc, info), term | trunc


@jax.jit
def _step_same(u, state, actions, params):
    """Same-step autoreset (SB3's): the returned obs of an ended game is its next game's."""
    new, fresh, reward, term, trunc, info = _transitions(u, state, actions, params)
    final_obs = _v_obs(new, params)
    info = dict(info, attacker=state.attacker)
    done = term | trunc
    state = _where(done, fresh, new)
    obs = jnp.where(done[:, None], _v_obs(fresh, params), final_obs)
    return state, _pack(obs, reward, term, trunc, info), final_obs


def _actions(actions: Any) -> np.ndarray:
    # A numpy argument goes to the jitted call as it is: several times cheaper than making
    # a device array first with jnp.asarray.
    return np.asarray(actions, dtype=np.int32)


class GameBatch:
    """``num_envs`` games of one instance and attacker setting, on the JAX engine."""

    def __init__(
        self,
        num_envs: int,
        instance: Instance | str | os.PathLike[str] | None = None,
        attacker: AttackerSpec = "dr",
        *,
        instance_seed: int = 0,
        deadlines: str = "scaled",
        obs: ObsConfig | dict[str, Any] | None = None,
        **game_options: Any,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = num_envs
        self.instance = env_instance(instance, instance_seed, deadlines)
        self.params = make_params(self.instance, attacker, obs=env_obs_config(obs), **game_options)
        self.obs_size = self.params.observation_size
        self.names = list(self.params.models.names)
        self.rng = np.random.default_rng()
        self.state = None
        self._needs_reset: jax.Array | None = None
        self.render_mode = None

    def _uniforms(self, width: int) -> np.ndarray:
        if self.params.models.draws_members:  # and the family's member of each fresh game
            width += PRIOR_DRAWS
        return self.rng.random((self.num_envs, width), dtype=np.float32)

    def reset(self, seed: int | None = None) -> np.ndarray:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.state, obs = _reset_all(self._uniforms(3), self.params)
        self._needs_reset = None
        return np.array(obs)  # a writable copy

    def unpack(self, packed: jax.Array) -> tuple[np.ndarray, ...]:
        out = np.array(packed)  # one transfer, a writable copy
        obs, rest = out[:, : self.obs_size], out[:, self.obs_size :]
        return obs, rest[:, 0], rest[:, 1] > 0, rest[:, 2] > 0, rest[:, 3:]

    def step_next(self, actions: np.ndarray):
        """Next-step autoreset; which games restart is kept on the device between steps."""
        if self._needs_reset is None:
            self._needs_reset = jnp.zeros(self.num_envs, bool)
        self.state, packed, self._needs_reset = _step_next(
            self._uniforms(7), self.state, _actions(actions), self._needs_reset, self.params
        )
        return self.unpack(packed)

    def step_same(self, actions: np.ndarray):
        self.state, packed, final_obs = _step_same(
            self._uniforms(7), self.state, _actions(actions), self.params
        )
        return (*self.unpack(packed), final_obs)


class PatrolVectorEnv(VectorEnv):
    """``num_envs`` patrolling games stepped together (Gymnasium 1.x, next-step autoreset).

    Keywords are those of :class:`patrolrl.gym_env.PatrolEnv` (instance, attacker, obs and
    the game options). ``infos`` holds ``captured``, ``attack_succeeded``, ``captures``,
    ``length`` and ``attacker`` (the model's index; names in ``attacker_names``) for every
    game, each with its ``_``-prefixed mask.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        kwargs.pop("render_mode", None)
        kwargs.pop("backend", None)
        self.batch = GameBatch(num_envs, **kwargs)
        self.num_envs = num_envs
        k = self.batch.instance.num_vertices
        self.single_observation_space = gym.spaces.Box(
            low=0.0, high=np.inf, shape=(self.batch.obs_size,), dtype=np.float32
        )
        self.single_action_space = gym.spaces.Discrete(k)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.attacker_names = self.batch.names
        self._all = np.ones(num_envs, dtype=bool)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None and self.batch.state is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        if seed is not None:
            self._np_random, _ = gym.utils.seeding.np_random(seed)
        return self.batch.reset(seed), {}

    def step(self, actions: Any):
        if self.batch.state is None:
            raise RuntimeError("call reset() before step()")
        obs, reward, term, trunc, extra = self.batch.step_next(np.asarray(actions))
        infos: dict[str, Any] = {}
        for i, key in enumerate(INFO_KEYS):  # captured and attack_succeeded are flags
            infos[key] = extra[:, i].astype(bool if i < 2 else np.int64)
            infos[f"_{key}"] = self._all
        return obs, reward, term, trunc, infos
