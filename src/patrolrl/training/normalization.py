"""Running statistics for observation and reward normalization (parts of the learner state).

``RunningStats`` merges batch moments into running ones (Chan et al.'s parallel update), as
SB3's ``VecNormalize`` does. Rewards are scaled by the running standard deviation of the
discounted return, which keeps the value targets near unit scale without shifting them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class RunningStats:
    mean: jax.Array
    var: jax.Array
    count: jax.Array

    @staticmethod
    def create(shape: tuple[int, ...] = ()) -> RunningStats:
        return RunningStats(jnp.zeros(shape), jnp.ones(shape), jnp.asarray(1e-4))

    def update(self, batch: jax.Array) -> RunningStats:
        """Fold a batch (leading axes are samples) into the statistics."""
        x = batch.reshape((-1,) + self.mean.shape)
        b_mean, b_var, b_count = x.mean(0), x.var(0), x.shape[0]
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
