"""The actor and critic: separate MLPs (the paper's hidden layers of 200 and 100 units).

The actor's logits over vertices are masked so that padding vertices are never chosen.

Weights start orthogonal (:func:`orthogonal`), computed by Gram-Schmidt in plain JAX
operations rather than with LAPACK's QR. The two give the same matrices up to rounding, but
a *vmapped* initialization (several runs at once) turns LAPACK's QR into a batched custom call
that splits its batch over XLA's CPU thread pool from inside that same pool: with as few
threads as this project's 2-core machines have, every pool thread can end up waiting for
work queued behind it, and the process wedges for good (no CPU use, the main thread in
``BlockUntilReady``). ``benchmarks/stall_stress.py`` reproduces it; its gdb stacks show both
pool threads in ``jax::ParallelBatchMap`` under ``lapack_sgeqrf_ffi``.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np


def _gram_schmidt(a: jax.Array) -> jax.Array:
    """The Q of ``a = QR`` with R's diagonal positive (``a`` tall), by classical Gram-Schmidt
    with reorthogonalization, column by column."""
    rows, cols = a.shape

    def column(j, q):
        v = a[:, j]
        for _ in range(2):  # twice is enough in floating point ("CGS2")
            v = v - q @ (q.T @ v)
        return q.at[:, j].set(v / jnp.linalg.norm(v))

    return jax.lax.fori_loop(0, cols, column, jnp.zeros((rows, cols), a.dtype))


def orthogonal(scale: float = 1.0) -> nn.initializers.Initializer:
    """Flax's orthogonal initializer (the same draws and matrices) without LAPACK's QR."""

    def init(key: jax.Array, shape, dtype=jnp.float32) -> jax.Array:
        rows, cols = int(np.prod(shape[:-1])), shape[-1]
        tall = (cols, rows) if rows < cols else (rows, cols)
        q = _gram_schmidt(jax.random.normal(key, tall, dtype))
        if rows < cols:
            q = q.T
        return scale * q.reshape(shape)

    return init


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    activation: str = "tanh"
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = nn.tanh if self.activation == "tanh" else nn.relu
        for h in self.hidden:
            x = act(nn.Dense(h, kernel_init=orthogonal(np.sqrt(2)))(x))
        return nn.Dense(self.out, kernel_init=orthogonal(self.out_scale))(x)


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
