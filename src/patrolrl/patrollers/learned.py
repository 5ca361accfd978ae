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

from patrolrl.errors import PatrolError


def _load(run_dir: str | os.PathLike[str]):
    from patrolrl.training.policy import load_trained

    p = load_trained(run_dir)
    return p.config, p.instance, p.env_params, p.tree, p.logits


def _pick(key: jax.Array, logits: jax.Array, greedy: bool) -> jax.Array:
    """The action a policy plays from its logits: the best one, or a draw (the mixed
    strategy)."""
    if greedy:
        return jnp.argmax(logits).astype(jnp.int32)
    return jax.random.categorical(key, logits).astype(jnp.int32)


@functools.cache
def _apply(logits: Any, greedy: bool):
    """The :data:`~patrolrl.patrollers.base.Apply` shared by every feed-forward policy (an MLP
    or a graph network) of one network shape and normalizer, whose
    :func:`~patrolrl.training.factories.network_logits` are ``logits``: the network
    parameters and observation statistics are its data (and a graph network's plays any
    instance: nothing in it depends on the number of vertices)."""

    def apply(policy: Any, key: jax.Array, obs: jax.Array, state: Any, params: Any) -> jax.Array:
        out = logits(policy["params"], policy["obs_stats"], obs, params.vertex_mask)
        return _pick(key, out, greedy)

    return apply


@functools.cache
def _recurrent_apply(step: Any, memory_size: int, greedy: bool):
    """The recurrent :data:`~patrolrl.patrollers.base.Apply` of every GRU policy of one shape
    (its :func:`~patrolrl.training.factories.memory_logits` are ``step``): ``apply(policy,
    key, obs, state, params, memory) -> (action, memory)``, its memory reset at each game's
    start (``state.n == 0``). ``apply.memory_size`` tells the players to carry a memory."""

    def apply(policy: Any, key: jax.Array, obs: jax.Array, state: Any, params: Any, memory):
        memory, logits = step(
            policy["params"], policy["obs_stats"], memory, obs, state.n == 0, params.vertex_mask
        )
        return _pick(key, logits, greedy), memory

    apply.memory_size = memory_size  # type: ignore[attr-defined]
    return apply


def memory_size(apply: Any) -> int:
    """The memory a patroller's ``apply`` carries from step to step (0: none)."""
    return int(getattr(apply, "memory_size", 0))


def load_patroller(run_dir: str | os.PathLike[str], greedy: bool = False):
    """A :class:`~patrolrl.patrollers.PatrollerSpec` for the run's policy: an MLP, a GRU
    (whose ``apply`` carries a memory: see :func:`memory_size`) or a graph network (which
    plays any instance, so its spec has no observation size)."""
    from patrolrl.patrollers.base import PatrollerSpec
    from patrolrl.training.factories import (
        memory_logits,
        network_logits,
        obs_normalizer,
        policy_network,
    )

    config, instance, env_params, tree, _ = _load(run_dir)
    net = policy_network(config, env_params.num_vertices)
    normalizer = obs_normalizer(config)
    if config.policy == "gru":
        apply = _recurrent_apply(memory_logits(net, normalizer), config.memory_size, greedy)

        def act(key: jax.Array, obs: jax.Array, state: Any, params: Any) -> jax.Array:
            raise PatrolError(
                f"{run_dir}: a recurrent (GRU) policy plays with its memory: "
                "evaluate it (patrolrl evaluate) or load_policy; replay and exploit take MLPs"
            )

    else:
        apply = _apply(network_logits(net, normalizer), greedy)

        def act(key: jax.Array, obs: jax.Array, state: Any, params: Any) -> jax.Array:
            return apply(tree, key, obs, state, params)

    name = Path(run_dir).name + (" (greedy)" if greedy else "")
    # A graph network plays any instance; the others, observations of their own length.
    size = None if config.policy == "gnn" else env_params.observation_size
    return PatrollerSpec(
        name,
        act,
        env_params.obs,  # the played layout (load_trained's): no critic's block
        size,
        instance,
        apply,
        tree,
        patrollers=config.patrollers,
    )


class RecurrentPolicy:
    """``policy(obs) -> action`` of a GRU run, carrying its memory between calls.

    The memory is reset by :meth:`reset` and, when the observation has the time (SPEC
    section 4's first entry), on every observation at ``t == 0``: a game's first.
    """

    def __init__(self, run_dir: str | os.PathLike[str], greedy: bool, seed: int) -> None:
        from patrolrl.training.factories import recurrent_logits
        from patrolrl.training.policy import load_trained

        p = load_trained(run_dir)
        self.greedy = greedy
        self.rng = np.random.default_rng(seed)
        self.reads_time = p.config.include_time
        step = recurrent_logits(p.config, p.env_params)
        tree = p.tree
        self._step = jax.jit(lambda m, o, s: step(tree["params"], tree["obs_stats"], m, o, s))
        self._zero = jnp.zeros(p.config.memory_size)
        self.memory = self._zero
        self._start = True
        self.obs = p.env_params.obs  # the layout it reads: make an env with obs=policy.obs
        self._check = _obs_check(run_dir, p.env_params.observation_size)

    def reset(self) -> None:
        self.memory, self._start = self._zero, True

    def __call__(self, obs: Any) -> int:
        obs = jnp.asarray(self._check(obs), jnp.float32)
        start = self._start or (self.reads_time and float(obs[0]) == 0.0)
        self.memory, logits = self._step(self.memory, obs, jnp.asarray(start))
        self._start = False
        return _choose(np.asarray(logits, dtype=np.float64), self.greedy, self.rng)


def _choose(logits: np.ndarray, greedy: bool, rng: np.random.Generator) -> int:
    if greedy:
        return int(np.argmax(logits))
    p = np.exp(logits - logits.max())
    return int(rng.choice(p.size, p=p / p.sum()))


def load_policy(
    run_dir: str | os.PathLike[str], greedy: bool = False, seed: int = 0
) -> Callable[[Any], int]:
    """``policy(obs) -> action`` on numpy observations of the run's game; a GRU run's is a
    :class:`RecurrentPolicy`, which carries its memory (``policy.reset()`` between games, or
    leave it to the observation's time)."""
    from patrolrl.training.policy import read_run

    if read_run(run_dir)[0].policy == "gru":
        return RecurrentPolicy(run_dir, greedy, seed)
    _, _, env_params, tree, logits_fn = _load(run_dir)
    fn = jax.jit(lambda obs: logits_fn(tree["params"], tree["obs_stats"], obs))
    rng = np.random.default_rng(seed)
    check = _obs_check(run_dir, env_params.observation_size)

    def policy(obs: Any) -> int:
        logits = np.asarray(fn(jnp.asarray(check(obs), jnp.float32)), dtype=np.float64)
        return _choose(logits, greedy, rng)

    policy.obs = env_params.obs  # type: ignore[attr-defined]  # make an env with obs=policy.obs
    return policy


def _obs_check(run_dir: str | os.PathLike[str], size: int) -> Callable[[Any], np.ndarray]:
    """A check that an observation has the length the run's policy reads, with a one-line
    error that says how to make a matching env."""

    def check(obs: Any) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.shape[-1:] != (size,):
            raise PatrolError(
                f"{run_dir}: the policy reads observations of length {size}, got "
                f"{obs.shape[-1] if obs.ndim else 0}: make the env with obs=policy.obs "
                "(the run's observation layout)"
            )
        return obs

    return check
