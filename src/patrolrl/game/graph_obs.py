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
  same on every vertex); ``teammates`` (a team's, SPEC section 7) adds the decider's view of
  the other patrollers, as the team's vector layout has it (:mod:`patrolrl.game.team`): how
  many stand at ``v``, how many head to it, and the time until the first of them arrives
  (0 if none); zeros in a one-patroller game. ``current`` and ``distance`` are the
  decider's.
- ``weights[u, v]``: the original graph's edge weight, 0 without an edge; or, with the
  layout's ``graph_degree`` D (for large maps, where ``K^2`` numbers a step would be most of
  the cost), ``[neighbours (K, D), weights (K, D)]``: row ``v`` holds ``v``'s neighbours in
  index order, then non-edges (weight 0), and the weight of each. :func:`edge_table` is the
  table, built once per game (``EnvParams.neighbours``).

Every time and distance is divided by the instance's ``m`` (the mean shortest-path distance
over pairs of real vertices, SPEC section 1), so a map drawn in other units gives the same
observation. ``t`` itself and the visit history are left out: the idleness holds what a
history says about each vertex, and ``t`` grows without bound.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp

from patrolrl.game.attackers import attacker_names, view_of_state
from patrolrl.game.belief import belief_block
from patrolrl.game.team import teammates
from patrolrl.game.types import BASE_FEATURES, EnvParams, EnvState, ObsConfig
from patrolrl.game.types import graph_feature_names as feature_names

__all__ = [
    "BASE_FEATURES",
    "edge_table",
    "graph_size",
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


def edge_table(weights: jax.Array, degree: int) -> jax.Array:
    """``(..., K, D)``: each vertex's ``D`` first neighbours (``weights > 0``) in index
    order, then non-edges, for weights ``(..., K, K)`` (no self-loops, so a vertex's own
    index, repeated, fills a row past ``K``)."""
    order = jnp.argsort(weights <= 0, axis=-1, stable=True)[..., :degree].astype(jnp.int32)
    short = degree - order.shape[-1]
    if short > 0:
        own = jnp.broadcast_to(jnp.arange(weights.shape[-1], dtype=jnp.int32)[:, None],
                               order.shape[:-1] + (short,))  # fmt: skip
        order = jnp.concatenate([order, own], axis=-1)
    return order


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
    if cfg.teammates:
        if params.patrollers > 1:
            at, heading, soonest = teammates(state, params)
            cols += [each(at), each(heading), each(soonest / scale)]
        else:
            cols += [jnp.zeros(k, fdt)] * 3
    features = jnp.stack(cols, axis=-1)
    if not cfg.graph_degree:
        edges = [(params.weights / scale).reshape(-1)]
    else:
        table = params.neighbours
        if table is None:  # params made for another layout, given this one
            table = edge_table(params.weights, cfg.graph_degree)
        weights = jnp.take_along_axis(params.weights, table, axis=-1) / scale
        edges = [table.astype(fdt).reshape(-1), weights.reshape(-1)]
    return jnp.concatenate([features.reshape(-1), *edges]).astype(jnp.float32)


def graph_size(length: int, num_features: int, degree: int = 0) -> int:
    """``K``, the vertices of a flat graph observation of ``length`` with ``num_features``
    features per vertex and a table of ``degree`` edge slots (0: the ``K x K`` weights)."""
    if degree:
        k = length // (num_features + 2 * degree)
    else:  # length = K F + K^2: K is the positive root.
        k = int(round((-num_features + (num_features**2 + 4 * length) ** 0.5) / 2))
    if k * (num_features + (2 * degree if degree else k)) != length:
        raise ValueError(
            f"{length} is not a graph observation with {num_features} features"
            + (f" and {degree} edge slots" if degree else "")
        )
    return k


def split_graph_observation(
    obs: jax.Array, num_features: int, degree: int = 0
) -> tuple[jax.Array, Any]:
    """``(features (..., K, F), weights)`` of flat graph observations ``obs``: the weights
    ``(..., K, K)``, or with ``degree`` D the table ``(neighbours (..., K, D) int32,
    weights (..., K, D))``."""
    k = graph_size(obs.shape[-1], num_features, degree)
    lead = obs.shape[:-1]
    cut = k * num_features
    features = obs[..., :cut].reshape(lead + (k, num_features))
    if not degree:
        return features, obs[..., cut:].reshape(lead + (k, k))
    table = obs[..., cut : cut + k * degree].reshape(lead + (k, degree)).astype(jnp.int32)
    return features, (table, obs[..., cut + k * degree :].reshape(lead + (k, degree)))
