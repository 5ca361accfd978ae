"""The worst member of the scoring family for a patroller: ``patrolrl exploit --within family``.

An evolution strategy (evosax's CMA-ES) searches the family's members ``theta`` for the one
that minimizes the patroller's mean return. Each generation is one jitted, vmapped
evaluation: every member of the population plays its own batch of games, its ``theta`` data
of the game (:mod:`patrolrl.game.family`), so one compilation serves the whole search.

A genome ``g`` of :data:`GENOME` numbers decodes to a member (:func:`decode`): the weights of
idleness and mean idleness are ``max(g, 0)``, those of value and preference ``g`` itself
(each clipped to ``[-3, 3]``), ``subset`` and ``occupied = wait`` are ``g > 0``, and ``beta``
is ``inf`` where ``g[7] > 0``, else ``exp(g[5])`` clipped to the prior's ``[0.5, 20]``.
The best member found is then evaluated again on games of its own, beside the six models.
"""

from __future__ import annotations

import math
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.experiments.rollout import make_episode_runner
from patrolrl.game.family import FAMILY, THETA_SIZE, member_name
from patrolrl.game.params import game_models
from patrolrl.game.types import EnvParams
from patrolrl.patrollers.base import as_apply

GENOME = 8
WEIGHT_CLIP = 3.0


def decode(g: jax.Array) -> jax.Array:
    """The member ``theta`` (:data:`~patrolrl.game.family.THETA_SIZE` numbers) of genome
    ``g``."""
    w = jnp.clip(g[:4], -WEIGHT_CLIP, WEIGHT_CLIP)
    w = w.at[:2].set(jnp.maximum(w[:2], 0.0))
    beta = jnp.where(g[7] > 0, jnp.inf, jnp.exp(jnp.clip(g[5], math.log(0.5), math.log(20.0))))
    flags = (g[jnp.array([4, 6])] > 0).astype(g.dtype)
    return jnp.concatenate([w, flags[:1], beta[None], flags[1:]])


def family_params(params: EnvParams) -> tuple[EnvParams, int]:
    """``params`` with the family under its prior among its models, and its index."""
    models = params.models
    if FAMILY not in models.names:  # (a game may draw per-game intruders, PRIORITY, without it)
        models = game_models("family", [*models.names, FAMILY])
        params = params.replace(
            models=models,
            attacker_weights=jnp.concatenate(
                [params.attacker_weights, jnp.zeros(1, params.attacker_weights.dtype)]
            ),
        )
    return params, models.index(FAMILY)


def member_evaluator(patroller: Any, params: EnvParams, episodes: int, chunk: int = 64):
    """A jitted ``returns(key, thetas (P, 7)) -> (P, episodes)``: each member's games."""
    apply, policy = as_apply(patroller, params)
    params, idx = family_params(params)
    init, advance = make_episode_runner(apply, episodes, chunk)
    rounds = int(params.horizon) // chunk + 1

    def one(key: jax.Array, theta: jax.Array) -> jax.Array:
        carry = init(key, idx, params)
        drawn = carry.state.theta  # the member's entries, then any intruder's pair
        theta_all = drawn.at[..., :THETA_SIZE].set(
            jnp.broadcast_to(theta, drawn[..., :THETA_SIZE].shape)
        )
        carry = carry.replace(state=carry.state.replace(theta=theta_all))
        carry = jax.lax.fori_loop(0, rounds, lambda _, c: advance(c, params, policy), carry)
        return carry.returns

    @jax.jit
    def returns(key: jax.Array, thetas: jax.Array) -> jax.Array:
        keys = jax.random.split(key, thetas.shape[0])
        return jax.vmap(one)(keys, thetas)

    return returns


def worst_member(
    patroller: Any,
    params: EnvParams,
    *,
    generations: int = 30,
    population: int = 16,
    episodes: int = 64,
    final_episodes: int = 2000,
    seed: int = 0,
    on_generation: Any = None,
) -> dict[str, Any]:
    """CMA-ES over the family for the member that minimizes ``patroller``'s mean return.

    Every generation plays ``population x episodes`` games; the best member seen is played
    again on ``final_episodes`` games of fresh seeds, whose mean is the reported return.
    ``on_generation(generation, best_return)`` is called after each generation.
    """
    from evosax.algorithms import CMA_ES

    for value, name in ((generations, "generations"), (population, "population")):
        if value < 1:
            raise PatrolError(f"--{name}: must be >= 1, got {value}")
    t0 = time.perf_counter()
    evaluate = member_evaluator(patroller, params, episodes)
    es = CMA_ES(population_size=population, solution=jnp.zeros(GENOME))
    es_params = es.default_params
    key = jax.random.key(seed)
    key, k_init = jax.random.split(key)
    # Start at MIA's point: idleness on, everything else off, beta = inf.
    start = jnp.array([1.0, -0.5, 0.0, 0.0, -0.5, 0.0, -0.5, 0.5])
    state = jax.jit(es.init)(k_init, start, es_params)
    # The strategy's steps compiled once each, not run an operation at a time.
    ask, tell, decode_all = jax.jit(es.ask), jax.jit(es.tell), jax.jit(jax.vmap(decode))
    best_g, best_f = None, math.inf
    history = []
    for gen in range(generations):
        key, k_ask, k_eval, k_tell = jax.random.split(key, 4)
        genomes, state = ask(k_ask, state, es_params)
        fitness = jnp.mean(evaluate(k_eval, decode_all(genomes)), axis=1)
        state, _ = tell(k_tell, genomes, fitness, state, es_params)
        i = int(jnp.argmin(fitness))
        if float(fitness[i]) < best_f:
            best_f, best_g = float(fitness[i]), genomes[i]
        history.append(best_f)
        if on_generation is not None:
            on_generation(gen + 1, best_f)
    theta = decode(best_g)
    final = member_evaluator(patroller, params, final_episodes)
    games = np.asarray(final(jax.random.key(seed + 1_000_003), theta[None]))[0]
    name = member_name(tuple(float(x) for x in np.asarray(theta)))
    return {
        "member": name,
        "theta": [float(x) for x in np.asarray(theta)],
        "return": float(games.mean()),
        "stderr": float(games.std(ddof=1) / np.sqrt(games.size)),
        "episodes": int(games.size),
        "search_best_by_generation": history,
        "generations": generations,
        "population": population,
        "episodes_per_member": episodes,
        "wall_seconds": time.perf_counter() - t0,
    }
