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
    """``(logits, value)`` for a batch of (normalized) observations. The last
    ``critic_inputs`` entries of an observation (the game's hidden state,
    :mod:`patrolrl.game.hidden_state`) are the critic's alone: the actor never reads them."""

    num_actions: int
    hidden: Sequence[int] = (200, 100)
    activation: str = "tanh"
    critic_inputs: int = 0

    @nn.compact
    def __call__(self, obs: jax.Array, action_mask: jax.Array | None = None):
        own = actor_view(obs, self.critic_inputs)
        logits = MLP(self.hidden, self.num_actions, self.activation, 0.01, name="actor")(own)
        if action_mask is not None:
            logits = jnp.where(action_mask, logits, -1e9)
        value = MLP(self.hidden, 1, self.activation, 1.0, name="critic")(obs)
        return logits, value[..., 0]


def actor_view(obs: jax.Array, critic_inputs: int) -> jax.Array:
    """``obs`` without its last ``critic_inputs`` entries (the critic's own)."""
    return obs[..., : obs.shape[-1] - critic_inputs] if critic_inputs else obs


def critic_view(seen: jax.Array, obs: jax.Array, critic_inputs: int) -> jax.Array:
    """What a critic head reads: ``seen`` (its trunk's output), then ``obs``'s last
    ``critic_inputs`` entries (the game's hidden state) where there are any."""
    if not critic_inputs:
        return seen
    return jnp.concatenate([seen, obs[..., obs.shape[-1] - critic_inputs :]], axis=-1)


class GRUActorCritic(nn.Module):
    """A recurrent actor-critic, ``(memory, logits, value)``, in the manner of PureJaxRL's
    ``ppo_rnn.py``: a dense embedding, a GRU of ``memory_size`` units, and actor and critic
    heads (MLPs of ``hidden[1:]``) on its output.

    ``start`` marks the first step of a game: the memory is reset to zeros there, before the
    step, so that no game sees the one before it. Called on a batch of steps, it is one step
    of each game; :func:`unroll` runs it along a sequence.
    """

    num_actions: int
    hidden: Sequence[int] = (200, 100)
    activation: str = "tanh"
    memory_size: int = 64
    critic_inputs: int = 0  # the critic's own last entries, read beside the GRU's output

    @nn.compact
    def __call__(
        self,
        memory: jax.Array,
        obs: jax.Array,
        start: jax.Array,
        action_mask: jax.Array | None = None,
    ):
        act = nn.tanh if self.activation == "tanh" else nn.relu
        memory = jnp.where(start[..., None], jnp.zeros_like(memory), memory)
        own = actor_view(obs, self.critic_inputs)
        x = act(nn.Dense(self.hidden[0], kernel_init=orthogonal(np.sqrt(2)), name="embed")(own))
        cell = nn.GRUCell(
            features=self.memory_size,
            kernel_init=orthogonal(),
            recurrent_kernel_init=orthogonal(),  # not LAPACK's QR: see the module docstring
            name="gru",
        )
        memory, y = cell(memory, x)
        logits = MLP(self.hidden[1:], self.num_actions, self.activation, 0.01, name="actor")(y)
        if action_mask is not None:
            logits = jnp.where(action_mask, logits, -1e9)
        seen = critic_view(y, obs, self.critic_inputs)
        value = MLP(self.hidden[1:], 1, self.activation, 1.0, name="critic")(seen)
        return memory, logits, value[..., 0]


def rows(x: jax.Array) -> jax.Array:
    """``x (..., H)`` as a matrix ``(N, H)`` of its rows: a dense layer's weight gradient on
    this 2-D view costs XLA's CPU backend no transposing copy, as a 3-D input's does."""
    return x.reshape(-1, x.shape[-1])


def _dense(params: dict, x: jax.Array) -> jax.Array:
    """A Flax ``nn.Dense`` layer applied from its parameters (``kernel``, maybe ``bias``)."""
    layer = nn.Dense(params["kernel"].shape[-1], use_bias="bias" in params)
    return layer.apply({"params": params}, x)


def unroll(
    net: GRUActorCritic,
    params: object,
    memory: jax.Array,
    obs: jax.Array,
    start: jax.Array,
    action_mask: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Run ``net`` along sequences ``obs (T, B, ...)`` and ``start (T, B)`` from ``memory
    (B, M)``: ``(final memory, logits (T, B, A), values (T, B))``, the outputs of ``T`` calls
    of ``net``, one step at a time, computed faster.

    Only the GRU's recurrence runs step by step. The layers that carry no memory (the
    embedding, the GRU's input projections and the heads) run once on all ``T x B`` steps,
    as matrices of rows (:func:`rows`), outside the scan; the three recurrent projections are
    one product. The cell is Flax's ``nn.GRUCell`` (its parameters ``ir``, ``iz``, ``in``,
    ``hr``, ``hz``, ``hn``): ``r = sigmoid(ir(x) + hr(h))``, ``z = sigmoid(iz(x) + hz(h))``,
    ``n = tanh(in(x) + r hn(h))``, ``h' = (1 - z) n + z h``.
    """
    p = params["params"]  # type: ignore[index]
    t, b = obs.shape[:2]
    m = net.memory_size
    act = nn.tanh if net.activation == "tanh" else nn.relu
    x = act(_dense(p["embed"], rows(actor_view(obs, net.critic_inputs))))
    cell = p["gru"]
    gates = ("ir", "iz", "in")
    kernel = jnp.concatenate([cell[g]["kernel"] for g in gates], axis=1)
    bias = jnp.concatenate([cell[g]["bias"] for g in gates])
    inputs = _dense({"kernel": kernel, "bias": bias}, x).reshape(t, b, 3 * m)
    recurrent = jnp.concatenate([cell[g]["kernel"] for g in ("hr", "hz", "hn")], axis=1)

    def step(h, xs):
        x_in, s = xs
        h = jnp.where(s[..., None], jnp.zeros_like(h), h)
        hh = h @ recurrent
        rz = nn.sigmoid(x_in[..., : 2 * m] + hh[..., : 2 * m])
        r, z = rz[..., :m], rz[..., m:]
        n = jnp.tanh(x_in[..., 2 * m :] + r * (hh[..., 2 * m :] + cell["hn"]["bias"]))
        h = (1.0 - z) * n + z * h
        return h, h

    memory, y = jax.lax.scan(step, memory, (inputs, start))

    def head(name: str, out: int, x: jax.Array) -> jax.Array:
        mlp = MLP(tuple(net.hidden[1:]), out, net.activation)
        return mlp.apply({"params": p[name]}, rows(x)).reshape(t, b, out)

    logits = head("actor", net.num_actions, y)
    if action_mask is not None:
        logits = jnp.where(action_mask, logits, -1e9)
    return memory, logits, head("critic", 1, critic_view(y, obs, net.critic_inputs))[..., 0]
