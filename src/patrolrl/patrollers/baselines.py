"""Baseline patrollers (SPEC section 5): MI-P, the Maximum Idleness Patroller, and Random."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from patrolrl.game.indices import index_from_uniform
from patrolrl.game.types import EnvParams, EnvState


def uniform_best(key: jax.Array, scores: jax.Array, allowed: jax.Array) -> jax.Array:
    """One of the ``allowed`` vertices of largest score, drawn uniformly: the n-th of the
    tied vertices, n uniform in 0..ties-1."""
    masked = jnp.where(allowed, scores, -jnp.inf)
    best = allowed & (masked == jnp.max(masked))
    nth = index_from_uniform(jax.random.uniform(key), jnp.sum(best).astype(jnp.int32))
    return jnp.argmax(jnp.cumsum(best) > nth).astype(jnp.int32)


def max_idleness_patroller(
    key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams
) -> jax.Array:
    """Move to the vertex with the largest idleness, never the current one; ties uniformly."""
    allowed = params.vertex_mask & (jnp.arange(params.num_vertices) != state.pos)
    return uniform_best(key, state.t - state.last, allowed)


def random_patroller(
    key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams
) -> jax.Array:
    """A vertex drawn uniformly, the current one included (which means a stay)."""
    num_real = jnp.sum(params.vertex_mask).astype(jnp.int32)
    return index_from_uniform(jax.random.uniform(key), num_real)
