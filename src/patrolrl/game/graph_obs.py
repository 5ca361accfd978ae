"""The patroller's observation as a graph: per-vertex features and the graph's weights.

``ObsConfig(layout="graph")`` (beyond the SPEC) is for graph networks, whose policy must not
depend on the number of vertices, their order or the map's units. The observation is one
flat vector, so that every rollout, evaluator and buffer carries it unchanged::

    [features (K, F) row by row, weights (K, K) row by row]

- ``features[v]`` (:data:`BASE_FEATURES`, then the optional blocks in SPEC section 4's
  order): whether ``v`` is a real vertex (0 on padding), whether it is the current vertex,
  its distance from the current vertex, its idleness, value and attack time, MISA's subset
  and PA's preference; ``mean_idleness`` adds ``avg[v]``; ``last_capture`` adds whether ``v``
  is the last capture's vertex, ``t - t_cap`` and the capped number of captures (the same
  on every vertex); ``belief`` adds the posterior that an attack is under way at ``v`` and
  the posterior over the known models (the same on every vertex); ``targets`` adds each known
  model's odds of attacking ``v`` if an attack started now (model-aware, like the belief: a
  function of the patroller's own knowledge); ``oracle_model`` the model's one-hot (the
  same on every vertex).
- ``weights[u, v]``: the original graph's edge weight, 0 without an edge.

Every time and distance is divided by the instance's ``m`` (the mean shortest-path distance
over pairs of real vertices, SPEC section 1), so a map drawn in other units gives the same
observation. ``t`` itself and the visit history are left out: the idleness holds what a
history says about each vertex, and ``t`` grows without bound.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp

from patrolrl.game.attackers import attacker_names, view_of_state
from patrolrl.game.belief import belief_block
from patrolrl.game.types import BASE_FEATURES, EnvParams, EnvState, ObsConfig
from patrolrl.game.types import graph_feature_names as feature_names

__all__ = [
    "BASE_FEATURES",
    "graph_feature_names",
    "graph_observation",
    "graph_observation_size",
    "mean_distance",
    "split_graph_observation",
]


def graph_feature_names(cfg: ObsConfig, models: Sequence[str] | None = None) -> tuple[str, ...]:
    """The names of the per-vertex features, in order, in a game of ``models`` (by default
    the registered ones; the model-aware blocks name the layout's ``known`` models)."""
    return feature_names(cfg, attacker_names() if models is None else models)


def graph_observation_size(cfg: ObsConfig, num_vertices: int, num_models: int) -> int:
    """The length of the flat graph observation on ``num_vertices`` (padded) vertices, in a
    game of ``num_models`` models."""
    return cfg.size(num_vertices, num_models)


def mean_distance(params: EnvParams) -> jax.Array:
    """``m``: the mean shortest-path distance over pairs of real vertices (SPEC section 1)."""
    n = jnp.sum(params.vertex_mask).astype(params.dist.dtype)
    return jnp.sum(params.dist) / jnp.maximum(n * (n - 1.0), 1.0)


def graph_observation(state: EnvState, params: EnvParams) -> jax.Array:
    """The flat graph observation (module docstring), float32."""
    cfg = params.obs
    k = params.num_vertices
    real = params.vertex_mask
    fdt = state.t.dtype
    scale = mean_distance(params)

    def each(x: jax.Array) -> jax.Array:  # a game-wide number, on every real vertex
        return jnp.where(real, x, 0.0)

    cols = [
        real.astype(fdt),
        jax.nn.one_hot(state.pos, k, dtype=fdt),
        params.dist[state.pos] / scale,
        jnp.where(real, state.t - state.last, 0.0) / scale,
        params.values,
        jnp.where(real, params.attack_times, 0.0) / scale,
        params.subset_mask.astype(fdt),
        params.preference,
    ]
    if cfg.mean_idleness:
        cols.append(jnp.where(real, state.avg, 0.0) / scale)
    if cfg.last_capture:
        count = jnp.minimum(state.captures, cfg.capture_cap).astype(fdt) / cfg.capture_cap
        cols += [
            jax.nn.one_hot(state.v_cap, k, dtype=fdt),  # zeros before the first capture
            each((state.t - state.t_cap) / scale),
            each(count),
        ]
    if cfg.belief:
        block = belief_block(state.belief, params)
        if cfg.belief_mode == "particles":
            cols += block[:3] + [each(x) for x in block[3]]
        else:
            posterior, threat = block
            cols.append(threat)
            cols += [each(p) for p in posterior]
    if cfg.targets:
        cols += list(params.known.target_distributions(view_of_state(state, params)))
    if cfg.oracle_model != "none":
        shown = jnp.asarray(True) if cfg.oracle_model == "always" else state.captures > 0
        model = jax.nn.one_hot(state.attacker, params.num_models, dtype=fdt)
        cols += [each(jnp.where(shown, p, 0.0)) for p in model]
    features = jnp.stack(cols, axis=-1)
    weights = params.weights / scale
    return jnp.concatenate([features.reshape(-1), weights.reshape(-1)]).astype(jnp.float32)


def split_graph_observation(obs: jax.Array, num_features: int) -> tuple[jax.Array, jax.Array]:
    """``(features (..., K, F), weights (..., K, K))`` of flat graph observations ``obs``."""
    length = obs.shape[-1]
    # length = K F + K^2: K is the positive root.
    k = int(round((-num_features + (num_features**2 + 4 * length) ** 0.5) / 2))
    if k * (num_features + k) != length:
        raise ValueError(f"{length} is not a graph observation with {num_features} features")
    lead = obs.shape[:-1]
    features = obs[..., : k * num_features].reshape(lead + (k, num_features))
    weights = obs[..., k * num_features :].reshape(lead + (k, k))
    return features, weights
