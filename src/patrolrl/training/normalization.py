"""Running statistics for observation and reward normalization (parts of the learner state).

``RunningStats`` merges batch moments into running ones (Chan et al.'s parallel update), as
SB3's ``VecNormalize`` does. Rewards are scaled by the running standard deviation of the
discounted return, which keeps the value targets near unit scale without shifting them.

:class:`ObsNormalizer` says how a learner normalizes its observations: not at all, entry by
entry (a flat observation, ``VecNormalize``'s way), or feature by feature over the real
vertices of a graph observation (:mod:`patrolrl.game.graph_obs`), whose statistics then have
one entry per feature and none per vertex, so one policy still plays every graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import jax
import jax.numpy as jnp
from flax import struct

from patrolrl.game.graph_obs import split_graph_observation
from patrolrl.training.networks import actor_view


@struct.dataclass
class RunningStats:
    mean: jax.Array
    var: jax.Array
    count: jax.Array

    @staticmethod
    def create(shape: tuple[int, ...] = ()) -> RunningStats:
        # A float32 count, not a weakly typed one: an update (a masked one sums to a
        # float32) then gives the learner the same types, and a jitted update never retraces.
        return RunningStats(jnp.zeros(shape), jnp.ones(shape), jnp.asarray(1e-4, jnp.float32))

    def update(self, batch: jax.Array, mask: jax.Array | None = None) -> RunningStats:
        """Fold a batch (leading axes are samples) into the statistics; ``mask`` (the
        batch's leading shape) keeps only some of its samples."""
        x = batch.reshape((-1,) + self.mean.shape)
        if mask is None:
            b_mean, b_var, b_count = x.mean(0), x.var(0), x.shape[0]
        else:
            wt = mask.reshape((-1,) + (1,) * len(self.mean.shape)).astype(x.dtype)
            b_count = jnp.sum(mask.astype(x.dtype))
            b_mean = jnp.sum(wt * x, axis=0) / jnp.maximum(b_count, 1.0)
            b_var = jnp.sum(wt * (x - b_mean) ** 2, axis=0) / jnp.maximum(b_count, 1.0)
        delta = b_mean - self.mean
        total = self.count + b_count
        mean = self.mean + delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + delta**2 * self.count * b_count / total
        return RunningStats(mean, m2 / total, total)

    def normalize(self, x: jax.Array, clip: float = 10.0) -> jax.Array:
        return jnp.clip((x - self.mean) / jnp.sqrt(self.var + 1e-8), -clip, clip)


@struct.dataclass
class RewardScaler:
    """Scales rewards by the std of the running discounted return of each game."""

    stats: RunningStats
    returns: jax.Array  # (num_envs,) running discounted return

    @staticmethod
    def create(num_envs: int) -> RewardScaler:
        return RewardScaler(RunningStats.create(), jnp.zeros(num_envs))

    def scale(self, reward: jax.Array) -> jax.Array:
        return reward / jnp.sqrt(self.stats.var + 1e-8)

    def update(self, rewards: jax.Array, dones: jax.Array, gamma: float) -> RewardScaler:
        """Fold a rollout of rewards ``(T, N)`` into the statistics."""

        def body(ret, x):
            r, d = x
            ret = ret * gamma + r
            return ret * (1.0 - d), ret

        returns, seen = jax.lax.scan(body, self.returns, (rewards, dones.astype(rewards.dtype)))
        return RewardScaler(self.stats.update(seen), returns)


@dataclass(frozen=True)
class ObsNormalizer:
    """How observations are normalized: ``mode`` is ``"none"``, ``"flat"`` (each entry by
    its own statistics) or ``"graph"`` (each of ``num_features`` per-vertex features by
    statistics over the real vertices of every game; the ``real`` feature, which masks the
    padding, and the edge weights, already in units of ``m``, or the table of ``degree``
    edge slots, are left as they are; padding stays 0). Values are clipped to
    ``[-clip, clip]``."""

    mode: Literal["none", "flat", "graph"] = "none"
    num_features: int = 0
    clip: float = 10.0
    degree: int = 0  # the graph layout's edge slots (0: the K x K weights)
    tail: int = 0  # graph: entries after the graph (the critic's block), left as they are

    def create(self, obs_dim: int) -> RunningStats:
        """Fresh statistics for observations of length ``obs_dim`` (of size 1, unused,
        without normalization)."""
        size = {"none": 1, "flat": obs_dim, "graph": self.num_features}[self.mode]
        return RunningStats.create((size,))

    def normalize(self, stats: RunningStats, obs: jax.Array) -> jax.Array:
        if self.mode == "none":
            return obs
        if self.mode == "flat":
            return stats.normalize(obs, self.clip)
        x, _ = split_graph_observation(actor_view(obs, self.tail), self.num_features, self.degree)
        real = x[..., :1]
        z = jnp.where(real > 0.5, stats.normalize(x, self.clip), 0.0)
        z = jnp.concatenate([real, z[..., 1:]], axis=-1)
        lead = obs.shape[:-1]
        edges = obs[..., z.shape[-2] * self.num_features :]  # and the tail
        return jnp.concatenate([z.reshape(lead + (-1,)), edges], axis=-1)

    def update(self, stats: RunningStats, batch: jax.Array) -> RunningStats:
        """Fold a batch of observations (leading axes are samples) into ``stats``."""
        if self.mode == "none":
            return stats
        if self.mode == "flat":
            return stats.update(batch)
        x, _ = split_graph_observation(actor_view(batch, self.tail), self.num_features, self.degree)
        return stats.update(x, x[..., 0] > 0.5)
