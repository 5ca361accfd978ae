"""Batched play of a patroller against the game, jitted end to end.

- :func:`make_episode_runner` plays exactly ``episodes`` games against one attacker model to
  their end, in jitted chunks of transitions, so that the host can show progress and stop
  as soon as every game is over. It is the core of the evaluator.
- :func:`make_stream` plays ``num_envs`` games with auto-reset for a fixed number of steps;
  the throughput benchmark uses it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
from flax import struct

from patrolrl.game.env import reset, step, step_autoreset
from patrolrl.game.types import EnvParams, EnvState
from patrolrl.patrollers.base import Apply, Patroller
from patrolrl.patrollers.learned import memory_size


@struct.dataclass
class EpisodeCarry:
    key: jax.Array
    obs: jax.Array
    state: EnvState
    done: jax.Array
    returns: jax.Array
    captures: jax.Array
    lengths: jax.Array
    memory: jax.Array  # (episodes, M): a recurrent patroller's memory (M = 1, unused, else)
    idle_area: jax.Array  # the integral over the game's time of the mean idleness
    duration: jax.Array  # the game's time so far
    worst_idle: jax.Array  # the largest idleness seen at any arrival


def worst_idleness(state: EnvState, params: EnvParams) -> jax.Array:
    """The largest idleness over the real vertices after an arrival (SPEC section 2's
    ``idle``), for the idleness metrics (SPEC section 7); the time integral of the mean
    idleness is the arrival's own (``info["idle_area"]``, :func:`patrolrl.game.dynamics.arrive`)."""
    return jnp.max(jnp.where(params.vertex_mask, state.t - state.last, -jnp.inf))


def _split_batch(key: jax.Array, n: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    key, k_act, k_step = jax.random.split(key, 3)
    return key, jax.random.split(k_act, n), jax.random.split(k_step, n)


@functools.cache
def make_episode_runner(
    apply: Apply, episodes: int, chunk: int = 64
) -> tuple[Callable[..., EpisodeCarry], Callable[..., EpisodeCarry]]:
    """``(init(key, attacker_index, params), advance(carry, params, policy))``: both jitted.

    ``init`` resets ``episodes`` games against the given model; ``advance`` plays ``chunk``
    transitions of every unfinished game with the patroller ``apply`` and its parameters
    ``policy`` (a recurrent ``apply`` also carries each game's memory). Call ``advance``
    until ``carry.done.all()``. The game params, the attacker and
    the policy are arguments, not constants, so one compilation serves every cell of a shape:
    every attacker, and every policy of one network shape (and XLA does not constant-fold the
    game's arrays). Runners are cached, so evaluations in one process share them.
    """
    mem = memory_size(apply)
    v_reset = jax.vmap(reset, in_axes=(0, None))
    v_act = jax.vmap(apply, in_axes=(None, 0, 0, 0, None) + ((0,) if mem else ()))
    v_step = jax.vmap(step, in_axes=(0, 0, 0, None))

    @jax.jit
    def init(key: jax.Array, attacker: jax.Array, params: EnvParams) -> EpisodeCarry:
        key, k_reset = jax.random.split(key)
        obs, state = v_reset(jax.random.split(k_reset, episodes), params)
        state = state.replace(attacker=jnp.full((episodes,), attacker, jnp.int32))
        zeros = jnp.zeros(episodes)
        return EpisodeCarry(
            key=key,
            obs=obs,
            state=state,
            done=jnp.zeros(episodes, bool),
            returns=zeros,
            captures=zeros.astype(jnp.int32),
            lengths=zeros.astype(jnp.int32),
            memory=jnp.zeros((episodes, max(mem, 1))),
            idle_area=zeros,
            duration=zeros,
            worst_idle=zeros,
        )

    def one(c: EpisodeCarry, params: EnvParams, policy) -> tuple[EpisodeCarry, None]:
        key, k_act, k_step = _split_batch(c.key, episodes)
        memory = c.memory
        if mem:  # a recurrent patroller carries its memory (reset at each game's start)
            action, memory = v_act(policy, k_act, c.obs, c.state, params, memory)
        else:
            action = v_act(policy, k_act, c.obs, c.state, params)
        obs, state, reward, term, trunc, info = v_step(k_step, c.state, action, params)
        alive = ~c.done
        dt = state.t - c.state.t
        worst = jax.vmap(worst_idleness, in_axes=(0, None))(state, params)
        c = EpisodeCarry(
            key=key,
            obs=obs,
            state=state,
            done=c.done | term | trunc,
            returns=c.returns + jnp.where(alive, reward, 0.0),
            captures=c.captures + (alive & info["captured"]).astype(jnp.int32),
            # arrivals (a team's choices at t = 0 move no time and count none)
            lengths=c.lengths + (alive & (state.n > c.state.n)).astype(jnp.int32),
            memory=memory,
            idle_area=c.idle_area + jnp.where(alive, info["idle_area"], 0.0),
            duration=c.duration + jnp.where(alive, dt, 0.0),
            worst_idle=jnp.where(alive, jnp.maximum(c.worst_idle, worst), c.worst_idle),
        )
        return c, None

    @jax.jit
    def advance(carry: EpisodeCarry, params: EnvParams, policy) -> EpisodeCarry:
        return jax.lax.scan(lambda c, _: one(c, params, policy), carry, None, length=chunk)[0]

    return init, advance


def make_stream(
    patroller: Patroller, params: EnvParams, num_envs: int, num_steps: int
) -> Callable[[jax.Array], tuple[jax.Array, jax.Array]]:
    """A jitted ``run(key) -> (total reward, finished games)`` of ``num_envs x num_steps``
    auto-reset transitions."""
    v_reset = jax.vmap(reset, in_axes=(0, None))
    v_act = jax.vmap(patroller, in_axes=(0, 0, 0, None))
    v_step = jax.vmap(step_autoreset, in_axes=(0, 0, 0, None))

    @jax.jit
    def run(key: jax.Array) -> tuple[jax.Array, jax.Array]:
        key, k_reset = jax.random.split(key)
        obs, state = v_reset(jax.random.split(k_reset, num_envs), params)

        def one(carry, _):
            key, obs, state, total, games = carry
            key, k_act, k_step = _split_batch(key, num_envs)
            action = v_act(k_act, obs, state, params)
            obs, state, reward, term, trunc, _ = v_step(k_step, state, action, params)
            games = games + jnp.sum(term | trunc)
            return (key, obs, state, total + jnp.sum(reward), games), None

        init = (key, obs, state, jnp.zeros(()), jnp.zeros((), jnp.int32))
        (_, _, _, total, games), _ = jax.lax.scan(one, init, None, length=num_steps)
        return total, games

    return run
