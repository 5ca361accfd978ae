"""Generalized advantage estimation that tells truncation from termination.

At a truncated step the return is bootstrapped with the critic's value of the final
observation; only a termination (an attack that succeeded) cuts it. ``next_values[t]`` is
the value of the observation that followed step ``t`` in the same game (its final
observation where the game ended there).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def compute_gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminated: jax.Array,
    done: jax.Array,
    gamma: float,
    lam: float,
) -> tuple[jax.Array, jax.Array]:
    """``(advantages, returns)`` for time-major arrays ``(T, ...)``.

    ``delta_t = r_t + gamma * (1 - terminated_t) * next_values_t - values_t`` and
    ``A_t = delta_t + gamma * lam * (1 - done_t) * A_{t+1}``, where ``done`` is
    termination or truncation.
    """
    term = terminated.astype(rewards.dtype)
    cont = 1.0 - done.astype(rewards.dtype)
    deltas = rewards + gamma * (1.0 - term) * next_values - values

    def body(carry, x):
        delta, c = x
        adv = delta + gamma * lam * c * carry
        return adv, adv

    _, adv = jax.lax.scan(body, jnp.zeros_like(values[0]), (deltas, cont), reverse=True)
    return adv, adv + values
