"""The domain-randomization curriculum: how games draw their attacker model, update by update.

A :class:`DRSetting` is data (it vmaps, so runs of several settings train in one program): the
user's weights over the models and a mode that rebalances them each update from the
:class:`ModelStats` of the games that finished, moving averages per model of the return and
the length:

- ``uniform``: the user's weights as they are;
- ``balanced``: equal shares of steps per model (weights divided by the mean game length);
- ``adaptive``: balanced, then tilted towards the models with the lowest returns;
- ``regret``: balanced, then tilted towards the model with the lowest normalized return,
  return / a per-model reference (:func:`regret_tilt`);
- ``catch``: balanced, then tilted towards the model whose first attack is caught least often
  (the moving average of the share of its finished games with a capture).

A ``floor`` keeps a share of the user's weights in every mode but ``uniform``. The trainer
sees each game's model (the policy never does): it also normalizes advantages per model where
the setting says so (:func:`normalized_advantages`), and reports per-model statistics of each
rollout (:func:`model_statistics`).

Within ``priority`` (an intruder of fixed priorities, drawn per game), a worst-case
curriculum draws the favourite vertex (``TrainConfig.priority_temperature`` > 0): towards
the favourites whose first attack the patroller catches least (:func:`favourite_statistics`).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from patrolrl import choices
from patrolrl.errors import PatrolError
from patrolrl.game.env import attacker_weights, stack_params
from patrolrl.training.config import TrainConfig
from patrolrl.training.gae import standardized

# Each mode's number in a DRSetting (data, so settings vmap): its place in choices.DR_MODES.
DR_MODES = {mode: i for i, mode in enumerate(choices.DR_MODES)}
EMA = 0.1


@struct.dataclass
class DRSetting:
    """How games draw their attacker model; data, so settings vmap."""

    base_weights: jax.Array  # (A,) the user's weights over models
    mode: jax.Array  # 0 uniform, 1 balanced, 2 adaptive, 3 regret, 4 catch
    per_model_advantages: jax.Array  # bool
    advantage_floor: jax.Array  # per model: divide by at least this x the pooled std
    temperature: jax.Array
    floor: jax.Array
    reference: jax.Array  # (A,) regret's per-model reference returns; 0: the running best

    @staticmethod
    def from_config(config: TrainConfig) -> DRSetting:
        spec: Any = config.attacker
        models = config.model_names
        if config.attacker_weights is not None:
            names = [a.strip() for a in config.attacker.split(",")]
            if config.attacker.lower() in ("dr", "all"):
                names = models
            if len(names) != len(config.attacker_weights):
                raise PatrolError(
                    f"config: {len(config.attacker_weights)} attacker_weights "
                    f"for {len(names)} models"
                )
            spec = dict(zip(names, config.attacker_weights, strict=True))
        return DRSetting(
            base_weights=jnp.asarray(attacker_weights(spec, models), jnp.float32),
            mode=jnp.asarray(DR_MODES[config.dr_mode], jnp.int32),
            per_model_advantages=jnp.asarray(config.per_model_advantages),
            advantage_floor=jnp.asarray(config.advantage_floor, jnp.float32),
            temperature=jnp.asarray(config.adaptive_temperature, jnp.float32),
            floor=jnp.asarray(config.adaptive_floor, jnp.float32),
            reference=jnp.asarray(config.dr_reference or (0.0,) * len(models), jnp.float32),
        )


def stack_settings(settings: list[DRSetting]) -> DRSetting:
    """Settings stacked along a new leading axis, for ``vmap`` over runs."""
    return stack_params(settings)  # any pytrees of equal shapes stack alike


@struct.dataclass
class FavouriteStats:
    """Per vertex as the favourite of an intruder of fixed priorities (``priority``): the
    moving average of its finished games' first-catch rate, whether any finished, and its
    weight in the next rollout's draws (real vertices only)."""

    catch: jax.Array
    seen: jax.Array
    weights: jax.Array
    real: jax.Array

    @staticmethod
    def create(vertex_mask: jax.Array) -> FavouriteStats:
        real = jnp.asarray(vertex_mask, bool)
        uniform = real / jnp.sum(real)
        return FavouriteStats(jnp.zeros(real.shape), jnp.zeros(real.shape, bool), uniform, real)


@struct.dataclass
class ModelStats:
    """Moving averages, per attacker model, of finished games' returns, lengths and
    first-catch shares (a capture in the game), and the best moving average of the return so
    far; with the worst-case curriculum over the favourites of ``priority``
    (``TrainConfig.priority_temperature``), its :class:`FavouriteStats`."""

    returns: jax.Array
    lengths: jax.Array
    seen: jax.Array
    best: jax.Array
    first_catch: jax.Array
    favourites: FavouriteStats | None = None

    @staticmethod
    def create(num_models: int, vertex_mask: jax.Array | None = None) -> ModelStats:
        """Empty statistics; with ``vertex_mask``, the favourites' too (uniform weights)."""
        zeros = jnp.zeros(num_models)
        fav = None if vertex_mask is None else FavouriteStats.create(vertex_mask)
        return ModelStats(zeros, zeros, jnp.zeros(num_models, bool), zeros, zeros, fav)


def favoured(game: Any, stats: ModelStats) -> Any:
    """The game's params with the curriculum's favourite weights, where it has them."""
    if stats.favourites is None:
        return game
    return game.replace(priority_weights=stats.favourites.weights)


def favourite_statistics(
    old: FavouriteStats, traj: dict[str, jax.Array], temperature: float, floor: jax.Array
) -> tuple[FavouriteStats, dict[str, jax.Array]]:
    """The favourites' statistics after a rollout, from its finished games of ``priority``
    (``traj["favourite"]``: the game's favourite vertex, -1 in other models' games), and
    their weights for the next: ``exp(-temperature (c_v - min c))`` over the real vertices,
    ``c_v`` the moving average of the first-catch rate (0 until a game finished), so the
    favourites caught least are drawn most; mixed with ``floor`` of the uniform weights. A
    worst case over the intruders, where the mean over them would give some vertices up."""
    k = old.real.shape[-1]
    masks = (traj["favourite"][None] == jnp.arange(k)[:, None, None]) & traj["done"][None]
    first, n = segment_mean((traj["ep_captures"] > 0).astype(jnp.float32), masks)
    got = n > 0
    catch = moving_average(old.catch, first, old.seen, got)
    seen = old.seen | got
    tilt = tilt_towards_lowest(jnp.where(seen, catch, 0.0), old.real, temperature)
    uniform = old.real / jnp.sum(old.real)
    weights = (1.0 - floor) * tilt / jnp.sum(tilt) + floor * uniform
    counted = old.real & seen
    metrics = {
        "priority_worst_first_catch": jnp.where(
            jnp.any(counted), jnp.min(jnp.where(counted, catch, jnp.inf)), jnp.nan
        ),
        "priority_top_weight": jnp.max(old.weights),
    }
    return FavouriteStats(catch, seen, weights, old.real), metrics


def sampling_weights(dr: DRSetting, stats: ModelStats) -> jax.Array:
    """The per-game model weights for the next rollout."""
    base = dr.base_weights
    active = base > 0
    seen = stats.seen & active
    mean_len = jnp.sum(jnp.where(seen, stats.lengths, 0.0)) / jnp.maximum(jnp.sum(seen), 1)
    lengths = jnp.where(seen, stats.lengths, jnp.where(jnp.any(seen), mean_len, 1.0))
    balanced = base / jnp.maximum(lengths, 1.0)
    mean_ret = jnp.sum(jnp.where(seen, stats.returns, 0.0)) / jnp.maximum(jnp.sum(seen), 1)
    rel = jnp.where(seen, stats.returns, mean_ret) / (jnp.abs(mean_ret) + 1e-3)
    adaptive = balanced * tilt_towards_lowest(rel, active, dr.temperature)
    catch = jnp.where(seen, stats.first_catch, 0.0)
    caught = balanced * tilt_towards_lowest(catch, active, dr.temperature)
    w = jnp.stack([base, balanced, adaptive, balanced * regret_tilt(dr, stats), caught])[dr.mode]
    w = w / jnp.sum(w)
    mixed = (1.0 - dr.floor) * w + dr.floor * base
    return jnp.where(dr.mode == DR_MODES["uniform"], base, mixed)


def regret_tilt(dr: DRSetting, stats: ModelStats) -> jax.Array:
    """``exp(-T (n_m - min n))`` over the active models, ``n_m`` = return / reference.

    The reference is ``dr.reference`` where given (> 0), else the best moving-average
    return seen against that model so far. Models not yet seen count as normalized 0.
    """
    active = dr.base_weights > 0
    ref = jnp.where(dr.reference > 0, dr.reference, stats.best)
    norm = jnp.where(stats.seen & (ref > 0), stats.returns / jnp.maximum(ref, 1e-6), 0.0)
    return tilt_towards_lowest(norm, active, dr.temperature)


def tilt_towards_lowest(score: jax.Array, active: jax.Array, temperature: Any) -> jax.Array:
    """``exp(-temperature (score - min score))`` over the ``active`` entries (the minimum
    over them), 0 elsewhere: unnormalized weights tilted towards the lowest scores, as the
    ``adaptive`` and ``regret`` modes and the favourites' curriculum draw."""
    lowest = jnp.min(jnp.where(active, score, jnp.inf))
    return jnp.where(active, jnp.exp(-temperature * (score - lowest)), 0.0)


def moving_average(old: jax.Array, new: jax.Array, seen: jax.Array, got: jax.Array) -> jax.Array:
    """The exponential moving average (weight ``EMA``) of statistics that got a new value
    (``got``); the first value seen is taken as it is."""
    return jnp.where(got, jnp.where(seen, (1 - EMA) * old + EMA * new, new), old)


def segment_mean(x: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Mean of ``x`` over ``mask`` (True entries) for each of the A masks ``(A, ...)``, and
    how many entries each mask holds."""
    n = jnp.sum(mask, axis=tuple(range(1, mask.ndim)))
    s = jnp.sum(jnp.where(mask, x[None], 0.0), axis=tuple(range(1, mask.ndim)))
    return s / jnp.maximum(n, 1), n


def model_masks(attacker: jax.Array, num_models: int) -> jax.Array:
    """``(A, T, N)``: which steps of a rollout ``(T, N)`` each model played."""
    return attacker[None] == jnp.arange(num_models)[:, None, None]


def normalized_advantages(
    adv: jax.Array, attacker: jax.Array, num_models: int, dr: DRSetting
) -> jax.Array:
    """Advantages standardized over the rollout, or (``dr.per_model_advantages``) over each
    model's steps, each model's divided by at least ``dr.advantage_floor`` times the
    rollout's std: a model whose games pay nothing (an intruder never caught, or none at
    all) has advantages of the critic's errors alone, which a division by their own small
    std would blow up to the scale of the others' signal."""
    masks = model_masks(attacker, num_models)
    mean, _ = segment_mean(adv, masks)
    sq, _ = segment_mean(adv**2, masks)
    own = jnp.sqrt(jnp.maximum(sq - mean**2, 0.0))
    std = jnp.maximum(own, dr.advantage_floor * jnp.std(adv))
    by_model = (adv - mean[attacker]) / (std[attacker] + 1e-8)
    return jnp.where(dr.per_model_advantages, by_model, standardized(adv))


def model_statistics(
    old: ModelStats,
    traj: dict[str, jax.Array],
    num_models: int,
    temperature: float = 0.0,
    floor: jax.Array | float = 0.0,
) -> tuple[ModelStats, dict[str, jax.Array]]:
    """The statistics after a rollout ``traj`` (``attacker``, ``done``, and the running
    ``ep_return``, ``ep_length`` and ``ep_captures`` of each step), and the rollout's own per
    model: the mean return, captures, first-catch share and length of its finished games,
    their number, and the share of its steps. Where ``old`` has the favourites' statistics,
    they follow :func:`favourite_statistics` (``temperature``, ``floor``)."""
    masks = model_masks(traj["attacker"], num_models)
    finished = traj["done"][None] & masks
    m_ret, m_eps = segment_mean(traj["ep_return"], finished)
    m_len, _ = segment_mean(traj["ep_length"].astype(jnp.float32), finished)
    m_cap, _ = segment_mean(traj["ep_captures"].astype(jnp.float32), finished)
    m_first, _ = segment_mean((traj["ep_captures"] > 0).astype(jnp.float32), finished)
    got = m_eps > 0
    returns = moving_average(old.returns, m_ret, old.seen, got)
    stats = ModelStats(
        returns=returns,
        lengths=moving_average(old.lengths, m_len, old.seen, got),
        seen=old.seen | got,
        best=jnp.where(got, jnp.maximum(old.best, returns), old.best),
        first_catch=moving_average(old.first_catch, m_first, old.seen, got),
    )
    metrics: dict[str, jax.Array] = {}
    if old.favourites is not None:
        fav, metrics = favourite_statistics(old.favourites, traj, temperature, floor)
        stats = stats.replace(favourites=fav)
    metrics |= {
        "model_return": m_ret,
        "model_captures": m_cap,
        "model_first_catch": m_first,
        "model_length": m_len,
        "model_episodes": m_eps,
        "model_step_share": jnp.mean(masks, axis=(1, 2)),
    }
    return stats, metrics
