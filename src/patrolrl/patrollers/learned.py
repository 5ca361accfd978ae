"""Learned patrollers: a trained policy from a run directory, as a patroller or a callable.

:func:`load_patroller` gives the jittable ``act(key, obs, state, params)`` the evaluator
uses (sampling from the policy by default, the mixed strategy; or greedy).
:func:`load_policy` gives a plain ``policy(obs) -> action`` for Gymnasium users.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


def _load(run_dir: str | os.PathLike[str]):
    from patrolrl.training.policy import load_trained

    p = load_trained(run_dir)
    return p.config, p.instance, p.env_params, p.tree, p.logits


@functools.cache
def _mlp_apply(
    num_vertices: int,
    hidden: tuple[int, ...],
    activation: str,
    normalize_obs: bool,
    obs_clip: float,
    greedy: bool,
):
    """The :data:`~patrolrl.patrollers.base.Apply` shared by every MLP policy of one shape;
    the network parameters and observation statistics are its data."""
    from patrolrl.training.networks import ActorCritic

    net = ActorCritic(num_vertices, hidden, activation)

    def apply(policy: Any, key: jax.Array, obs: jax.Array, state: Any, params: Any) -> jax.Array:
        x = policy["obs_stats"].normalize(obs, obs_clip) if normalize_obs else obs
        logits = net.apply(policy["params"], x, params.vertex_mask)[0]
        if greedy:
            return jnp.argmax(logits).astype(jnp.int32)
        return jax.random.categorical(key, logits).astype(jnp.int32)

    return apply


def load_patroller(run_dir: str | os.PathLike[str], greedy: bool = False):
    """A :class:`~patrolrl.patrollers.PatrollerSpec` for the run's policy."""
    from patrolrl.patrollers import PatrollerSpec
    from patrolrl.training.ppo import obs_config

    config, instance, env_params, tree, _ = _load(run_dir)
    apply = _mlp_apply(
        env_params.num_vertices,
        tuple(config.hidden),
        config.activation,
        config.normalize_obs,
        config.obs_clip,
        greedy,
    )

    def act(key: jax.Array, obs: jax.Array, state: Any, params: Any) -> jax.Array:
        return apply(tree, key, obs, state, params)

    name = Path(run_dir).name + (" (greedy)" if greedy else "")
    return PatrollerSpec(
        name, act, obs_config(config), env_params.observation_size, instance, apply, tree
    )


def load_policy(
    run_dir: str | os.PathLike[str], greedy: bool = False, seed: int = 0
) -> Callable[[Any], int]:
    """``policy(obs) -> action`` on numpy observations of the run's game."""
    _, _, _, tree, logits_fn = _load(run_dir)
    fn = jax.jit(lambda obs: logits_fn(tree["params"], tree["obs_stats"], obs))
    rng = np.random.default_rng(seed)

    def policy(obs: Any) -> int:
        logits = np.asarray(fn(jnp.asarray(obs, jnp.float32)), dtype=np.float64)
        if greedy:
            return int(np.argmax(logits))
        p = np.exp(logits - logits.max())
        return int(rng.choice(p.size, p=p / p.sum()))

    return policy
