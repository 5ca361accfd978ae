"""Learned patrollers: a trained policy from a run directory, as a patroller or a callable.

:func:`load_patroller` gives the jittable ``act(key, obs, state, params)`` the evaluator
uses (sampling from the policy by default, the mixed strategy; or greedy).
:func:`load_policy` gives a plain ``policy(obs) -> action`` for Gymnasium users.
"""

from __future__ import annotations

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


def load_patroller(run_dir: str | os.PathLike[str], greedy: bool = False):
    """A :class:`~patrolrl.patrollers.PatrollerSpec` for the run's policy."""
    from patrolrl.patrollers import PatrollerSpec
    from patrolrl.training.ppo import obs_config

    config, instance, env_params, tree, logits_fn = _load(run_dir)

    def act(key: jax.Array, obs: jax.Array, state: Any, params: Any) -> jax.Array:
        logits = logits_fn(tree["params"], tree["obs_stats"], obs)
        if greedy:
            return jnp.argmax(logits).astype(jnp.int32)
        return jax.random.categorical(key, logits).astype(jnp.int32)

    name = Path(run_dir).name + (" (greedy)" if greedy else "")
    return PatrollerSpec(name, act, obs_config(config), env_params.observation_size, instance)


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
