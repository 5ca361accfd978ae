"""The learner's batch of games: one instance, or a set of instances that each game draws.

:class:`Games` wraps game params that are either one instance's (``values`` of shape
``(K,)``) or a stack of instances padded to one size (``(I, K)``, from
:func:`stack_instances`). With a stack, each game draws its instance uniformly at reset and
keeps it to its end; the next game in that slot draws again. Both kinds reset and step a
batch of games in one vmapped call; a game's instance index travels beside its state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from patrolrl.errors import PatrolError
from patrolrl.game.env import reset, stack_params, step_autoreset
from patrolrl.game.types import EnvParams, EnvState


def stack_instances(params: Sequence[EnvParams]) -> EnvParams:
    """Params of several instances, already padded to one size, stacked for :class:`Games`."""
    shapes = {tuple(jax.tree.map(jnp.shape, jax.tree.leaves(p))) for p in params}
    if len(shapes) != 1:
        sizes = sorted({p.num_vertices for p in params})
        raise PatrolError(
            f"instances must be padded to one shape to train together (sizes {sizes}, "
            "deadline sets of several lengths?)"
        )
    return stack_params(list(params))


def _where(done: jax.Array, new: Any, old: Any) -> Any:
    def pick(a: jax.Array, b: jax.Array) -> jax.Array:
        return jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)), a, b)

    return jax.tree.map(pick, new, old)


@dataclass(frozen=True)
class Games:
    """Reset and step ``num_envs`` games on ``params`` (one instance or a stack)."""

    params: EnvParams

    @property
    def multi(self) -> bool:
        return self.params.values.ndim == 2

    @property
    def num_instances(self) -> int:
        return self.params.values.shape[0] if self.multi else 1

    @property
    def template(self) -> EnvParams:
        """One game's params (the first instance's): shapes and layout."""
        return jax.tree.map(lambda x: x[0], self.params) if self.multi else self.params

    @property
    def action_mask(self) -> jax.Array:
        """The mask a network is given: the instance's, or all vertices for a stack (whose
        networks mask each game's padding from its own observation)."""
        if self.multi:
            return jnp.ones(self.template.num_vertices, bool)
        return self.params.vertex_mask

    def _each(self, weights: jax.Array, idx: jax.Array) -> EnvParams:
        p = self.params
        if not self.multi:
            return p.replace(attacker_weights=weights)
        p = p.replace(attacker_weights=jnp.broadcast_to(weights, p.attacker_weights.shape))
        return jax.tree.map(lambda x: x[idx], p)

    def _draw(self, key: jax.Array, n: int) -> jax.Array:
        if not self.multi:
            return jnp.zeros(n, jnp.int32)
        return jax.random.randint(key, (n,), 0, self.num_instances, jnp.int32)

    def reset(
        self, key: jax.Array, n: int, weights: jax.Array
    ) -> tuple[jax.Array, EnvState, jax.Array]:
        """``(obs, state, instance index)`` of ``n`` fresh games."""
        k_idx, k_reset = jax.random.split(key)
        idx = self._draw(k_idx, n)
        keys = jax.random.split(k_reset, n)
        if self.multi:
            obs, state = jax.vmap(reset)(keys, self._each(weights, idx))
        else:
            obs, state = jax.vmap(reset, in_axes=(0, None))(keys, self._each(weights, idx))
        return obs, state, idx

    def step(
        self,
        key: jax.Array,
        state: EnvState,
        idx: jax.Array,
        action: jax.Array,
        weights: jax.Array,
    ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, jax.Array, dict]:
        """:func:`~patrolrl.game.env.step_autoreset` on every game: ``(obs, state, instance
        index, reward, terminated, truncated, info)``; a game that ended is replaced by a
        fresh one on a freshly drawn instance."""
        n = action.shape[0]
        k_step, k_new = jax.random.split(key)
        keys = jax.random.split(k_step, n)
        if not self.multi:
            out = jax.vmap(step_autoreset, in_axes=(0, 0, 0, None))(
                keys, state, action, self._each(weights, idx)
            )
            return out[0], out[1], idx, *out[2:]
        obs, state, reward, term, trunc, info = jax.vmap(step_autoreset)(
            keys, state, action, self._each(weights, idx)
        )
        done = term | trunc
        fresh_obs, fresh_state, fresh_idx = self.reset(k_new, n, weights)
        idx = jnp.where(done, fresh_idx, idx)
        return (
            _where(done, fresh_obs, obs),
            _where(done, fresh_state, state),
            idx,
            reward,
            term,
            trunc,
            info,
        )
