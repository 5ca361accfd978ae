"""Learned attackers in the game (SPEC section 3): what a watching intruder observes when it
is asked, and its pick from a policy's logits.

A learned attacker is a policy ``logits(policy, obs, allowed) -> (K,)`` over targets, asked
only when an attack would start. The game holds it in its params
(``EnvParams.attacker_policy``) and never imports the code that trained it
(:mod:`patrolrl.adversaries`).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from patrolrl.game.attackers import AttackerView
from patrolrl.game.indices import categorical_from_uniform

AttackerPolicy = Callable[[object, jax.Array, jax.Array], jax.Array]


def attacker_observation_size(num_vertices: int) -> int:
    """Length of :func:`attacker_observation` for ``num_vertices`` (padded) vertices."""
    return 1 + 7 * num_vertices


def attacker_observation(
    waited: jax.Array, view: AttackerView, attack_times: jax.Array
) -> jax.Array:
    """What a watching intruder sees when it is asked (SPEC section 3), as float32:
    ``[t - deadline] + occupied + idle + avg + values + attack_times + subset +
    preference``, each per-vertex block zero on padding vertices; ``occupied`` is the
    one-hot of ``pos`` in a one-patroller game, every patroller's vertex in a team's."""
    mask = view.vertex_mask
    dtype = view.idle.dtype
    blocks = [
        view.occupied_mask.astype(dtype),
        view.idle,
        view.avg,
        view.values,
        attack_times,
        view.subset_mask.astype(dtype),
        view.preference,
    ]
    per_vertex = [jnp.where(mask, b, 0.0) for b in blocks]
    return jnp.concatenate([jnp.asarray(waited, dtype)[None], *per_vertex]).astype(jnp.float32)


def learned_pick(
    policy: AttackerPolicy, policy_params: object, obs: jax.Array, view: AttackerView
) -> jax.Array:
    """A learned attacker's target: a draw (``view.draw``) from its softmax over the
    allowed vertices."""
    logits = policy(policy_params, obs, view.allowed)
    probs = jax.nn.softmax(jnp.where(view.allowed, logits, -jnp.inf))
    return categorical_from_uniform(view.draw, jnp.where(view.allowed, probs, 0.0))
