"""The game's index helpers: a uniform draw's index, a categorical draw that never picks a
zero-probability entry, and a team's occupied vertices (SPEC section 7)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


def playing(params: Any) -> Any:
    """``(N,)`` True on the patrollers of a team that play: the first ``params.team_size``
    of a padded team (games of several team sizes stacked), or True when all N play."""
    if params.team_size is None:
        return True
    return jnp.arange(params.patrollers) < params.team_size


def occupied_by(positions: jax.Array, num_vertices: int, plays: Any = True) -> jax.Array:
    """``(K,)`` True on every vertex in ``positions`` of a patroller that ``plays`` (a team's
    occupied set, SPEC section 7)."""
    kept = jnp.where(plays, positions, num_vertices)  # a padded team's others drop out
    return jnp.zeros(num_vertices, bool).at[kept].set(True, mode="drop")


def index_from_uniform(u: jax.Array, count: jax.Array) -> jax.Array:
    """``floor(u * count)``, clipped to ``count - 1``: a uniform index in ``0..count-1``."""
    return jnp.minimum(jnp.floor(u * count).astype(jnp.int32), count - 1)


def categorical_from_uniform(u: jax.Array, probs: jax.Array) -> jax.Array:
    """The smallest i with ``cumsum(probs)[i] > u * sum(probs)``, never a zero-probability entry."""
    c = jnp.cumsum(probs)
    idx = jnp.sum(c <= u * c[-1]).astype(jnp.int32)
    last_positive = probs.shape[-1] - 1 - jnp.argmax((probs > 0)[::-1]).astype(jnp.int32)
    return jnp.minimum(idx, last_positive)
