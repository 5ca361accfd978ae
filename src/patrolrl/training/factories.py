"""From a config to the parts a learner is built of, and a trained policy plays with.

A :class:`~patrolrl.training.config.TrainConfig` fixes what its policy observes
(:func:`obs_config`), the game it trains on (:func:`env_params_for`; :func:`game_params` builds
any game of a config's rules), its network (:func:`policy_network`) and how observations are
normalized (:func:`obs_normalizer`). The trainer, the saved-run reader, the learned patrollers
and the learned attackers build these parts here, so that a policy plays with the very
functions it trained with: :func:`network_logits` and :func:`memory_logits` are cached by
network and normalizer, so policies of one shape share one compiled program.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from patrolrl.game.env import AttackerSpec, ModelsSpec, make_params
from patrolrl.game.graph_obs import graph_feature_names
from patrolrl.game.types import EnvParams, ObsConfig
from patrolrl.instances import Instance
from patrolrl.training.config import TrainConfig
from patrolrl.training.graph_networks import GraphActorCritic
from patrolrl.training.networks import ActorCritic, GRUActorCritic
from patrolrl.training.normalization import ObsNormalizer, RunningStats

# ``logits(net_params, obs_stats, obs, mask)`` of a feed-forward network
Logits = Callable[[Any, RunningStats, jax.Array, jax.Array], jax.Array]


def obs_config(config: TrainConfig) -> ObsConfig:
    """What the config's policy observes."""
    return ObsConfig(
        include_time=config.include_time,
        include_history=config.include_history,
        include_idleness=config.include_idleness,
        one_hot_history=config.one_hot_history,
        last_capture=config.last_capture,
        mean_idleness=config.mean_idleness,
        belief=config.belief,
        belief_mode=config.belief_mode,
        particles=config.particles,
        pair_hypotheses=config.pair_hypotheses,
        belief_switch=config.belief_switch,
        belief_hesitation=config.belief_hesitation,
        oracle_model=config.oracle_model,
        layout="graph" if config.policy == "gnn" else "flat",
        targets=config.targets,
        known=tuple(config.known_models),
        graph_degree=config.gnn_degree if config.policy == "gnn" else 0,
        teammates=config.policy == "gnn" and config.patrollers > 1,
        critic_state=config.critic_state,
    )


def game_params(
    instance: Instance,
    config: TrainConfig | None = None,
    *,
    obs: ObsConfig | None = None,
    attacker: AttackerSpec = "dr",
    models: ModelsSpec = None,
    **options: Any,
) -> EnvParams:
    """The game on ``instance`` under ``config``'s rules (its capture reward, failure penalty
    and horizon; the game's defaults without a config), observed as ``obs`` (the paper's
    state by default), its ``attacker`` drawn from ``models`` (by default every registered
    model); ``options`` are :func:`~patrolrl.game.env.make_params`'s others."""
    if config is not None:
        options = {
            "capture_reward": config.capture_reward,
            "failure_penalty": config.failure_penalty,
            "horizon": config.horizon,
            "patrollers": config.patrollers,
            **options,
        }
    obs = obs if obs is not None else ObsConfig()
    return make_params(instance, attacker, obs=obs, models=models, **options)


def env_params_for(
    config: TrainConfig,
    instance: Instance,
    pad_to: int | None = None,
    pad_deadlines_to: int | None = None,
    team_size: int | None = None,
) -> EnvParams:
    """The game parameters a config trains on (padded, to stack with other instances, or
    other team sizes: ``team_size`` of the config's ``patrollers`` play)."""
    return game_params(
        instance,
        config,
        obs=obs_config(config),
        models=config.model_names,
        pad_to=pad_to,
        pad_deadlines_to=pad_deadlines_to,
        team_size=team_size,
    )


def graph_features(config: TrainConfig) -> int:
    """The graph network's features per vertex under the config's observation blocks."""
    return len(graph_feature_names(obs_config(config), config.model_names))


def obs_normalizer(config: TrainConfig) -> ObsNormalizer:
    """How the config's learner normalizes its observations (and how its policy plays)."""
    if not config.normalizes_obs:
        return ObsNormalizer("none", clip=config.obs_clip)
    if config.policy == "gnn":
        return ObsNormalizer(
            "graph",
            graph_features(config),
            config.obs_clip,
            config.gnn_degree,
            critic_inputs(config),
        )
    return ObsNormalizer("flat", clip=config.obs_clip)


def critic_inputs(config: TrainConfig) -> int:
    """How many entries at the end of the config's training observations are the critic's
    alone (the game's hidden state, ``critic_state``), 0 without them."""
    return obs_config(config).critic_size(len(config.model_names))


def policy_network(config: TrainConfig, num_vertices: int) -> Any:
    """The config's network (``config.policy``): the MLP actor-critic, the GRU one, or the
    graph network (which plays any number of vertices)."""
    if config.policy == "gnn":
        return GraphActorCritic(
            graph_features(config),
            config.gnn_width,
            config.gnn_layers,
            config.gnn_ego,
            config.gnn_degree,
            critic_inputs(config),
        )
    if config.policy == "gru":
        return GRUActorCritic(
            num_vertices,
            tuple(config.hidden),
            config.activation,
            config.memory_size,
            critic_inputs(config),
        )
    return ActorCritic(num_vertices, tuple(config.hidden), config.activation, critic_inputs(config))


def with_critic_zeros(net: Any, obs: jax.Array) -> jax.Array:
    """A played observation (no critic's block) with zeros where ``net``'s critic reads
    the game's hidden state in training; ``obs`` itself for a network without it."""
    pad = getattr(net, "critic_inputs", 0)
    return jnp.concatenate([obs, jnp.zeros(obs.shape[:-1] + (pad,), obs.dtype)], -1) if pad else obs


@functools.cache
def network_logits(net: Any, normalizer: ObsNormalizer) -> Logits:
    """``logits(net_params, obs_stats, obs, mask)`` of a feed-forward network (an MLP or the
    graph network): the observation normalized, then the actor's logits over the ``mask``.
    Cached: flax modules compare by their fields, so one network shape gets one function.
    A policy plays without the critic's block (``ObsConfig.played``): zeros stand in for it
    (:func:`with_critic_zeros`), which the actor never reads."""

    def logits(net_params: Any, obs_stats: RunningStats, obs: jax.Array, mask: jax.Array):
        x = normalizer.normalize(obs_stats, with_critic_zeros(net, obs))
        return net.apply(net_params, x, mask)[0]

    return logits


@functools.cache
def memory_logits(net: Any, normalizer: ObsNormalizer):
    """``step(net_params, obs_stats, memory, obs, start, mask) -> (memory, logits)`` of a
    recurrent network, one step: the memory is reset where ``start``. Cached like
    :func:`network_logits`."""

    def step(net_params: Any, obs_stats: RunningStats, memory, obs, start, mask):
        x = normalizer.normalize(obs_stats, with_critic_zeros(net, obs))
        memory, out, _ = net.apply(net_params, memory, x, start, mask)
        return memory, out

    return step


def policy_logits(config: TrainConfig, env_params: EnvParams):
    """``logits(net_params, obs_stats, obs)`` of a trained MLP or graph network on the game
    ``env_params``, for playing (a recurrent one plays through :func:`recurrent_logits`)."""
    net = policy_network(config, env_params.num_vertices)
    logits = network_logits(net, obs_normalizer(config))
    return lambda net_params, obs_stats, obs: logits(
        net_params, obs_stats, obs, env_params.vertex_mask
    )


def recurrent_logits(config: TrainConfig, env_params: EnvParams):
    """``logits(net_params, obs_stats, memory, obs, start) -> (memory, logits)`` of a trained
    GRU network on the game ``env_params``, one step: the memory is reset where ``start``."""
    net = policy_network(config, env_params.num_vertices)
    step = memory_logits(net, obs_normalizer(config))
    return lambda net_params, obs_stats, memory, obs, start: step(
        net_params, obs_stats, memory, obs, start, env_params.vertex_mask
    )
