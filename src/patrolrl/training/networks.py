"""The actor and critic: separate MLPs (the paper's hidden layers of 200 and 100 units).

The actor's logits over vertices are masked so that padding vertices are never chosen.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    activation: str = "tanh"
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = nn.tanh if self.activation == "tanh" else nn.relu
        for h in self.hidden:
            x = act(nn.Dense(h, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_scale))(x)


class ActorCritic(nn.Module):
    """``(logits, value)`` for a batch of (normalized) observations."""

    num_actions: int
    hidden: Sequence[int] = (200, 100)
    activation: str = "tanh"

    @nn.compact
    def __call__(self, obs: jax.Array, action_mask: jax.Array | None = None):
        logits = MLP(self.hidden, self.num_actions, self.activation, 0.01, name="actor")(obs)
        if action_mask is not None:
            logits = jnp.where(action_mask, logits, -1e9)
        value = MLP(self.hidden, 1, self.activation, 1.0, name="critic")(obs)
        return logits, value[..., 0]
