"""Generalized advantage estimation that tells truncation from termination.

At a truncated step the return is bootstrapped with the critic's value of the final
observation; only a termination (an attack that succeeded) cuts it. ``next_values[t]`` is
the value of the observation that followed step ``t`` in the same game (its final
observation where the game ended there). :func:`rollout_gae` reads a trainer's rollout
(a dict of ``reward``, ``value``, ``terminated`` and ``done``, the patroller's and the
attacker's alike).
"""

from __future__ import annotations

from typing import Any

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


def rollout_gae(
    traj: dict[str, jax.Array],
    next_values: jax.Array,
    config: Any,
    rewards: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """:func:`compute_gae` of a rollout ``traj``, with ``config.gamma`` and
    ``config.gae_lambda``; ``rewards`` (scaled) replace the rollout's own."""
    return compute_gae(
        traj["reward"] if rewards is None else rewards,
        traj["value"],
        next_values,
        traj["terminated"],
        traj["done"],
        config.gamma,
        config.gae_lambda,
    )


def standardized(adv: jax.Array) -> jax.Array:
    """Advantages shifted and scaled to mean 0 and standard deviation 1."""
    return (adv - adv.mean()) / (adv.std() + 1e-8)
