"""A graph network actor-critic, ``(logits, value)``, for any graph and any number of vertices.

It reads the flat graph observation of :mod:`patrolrl.game.graph_obs` (per-vertex features
and the graph's weights, times divided by ``m``) and has no parameter whose shape depends on
the number of vertices, so one network plays every instance.

- **Message passing over the original graph**, dense and padded. Each layer mixes a
  vertex's state with its neighbours', through ``C`` edge kernels ``exp(-w_uv / s_c)`` of
  the edge weight ``w_uv`` (in units of ``m``) at length scales ``s_c`` (the edge weight as
  a feature), averaged over the neighbours: ``h_v += act(W [h_v, mean_u k_1(w_uv) h_u, ...,
  mean_u k_C(w_uv) h_u])``. Written as ``(K C, K) @ (K, H)`` products, a layer costs
  ``O(C K^2 H)`` and never builds a ``(K, K, H)`` tensor; a dense adjacency is the simple
  choice for small graphs. With ``degree`` D (the observation's table of each vertex's
  edges, ``gnn_degree``), the same messages are gathered over the table's slots instead, in
  ``O(C K D H)``: the network and its parameters are the same, so one trained on either
  observation plays the other.
- **Per-vertex logits**: the action is a vertex, so the number of actions follows the
  graph. Each vertex's logit reads its own state and a pooled summary of the graph: the
  mean and the max of the vertex states and (``ego``, the default) the state of the vertex
  the patroller stands on, as attention-model decoders read their current node.
- **The value** is a readout of the same summary.

The actor and the critic share the message-passing trunk: the trunk is most of the cost,
and two of them would halve the training speed.

Padding vertices (feature ``real`` = 0) are masked out of the messages, the pooling and the
actions, so padding changes nothing; relabelling the vertices permutes the logits alike.

Written for the speed of XLA's CPU backend, where the network is bound by memory traffic
(``benchmarks/gnn_gradient.py``): every per-vertex dense layer runs on a two-dimensional
``(..., K, H) -> (N, H)`` view, whose weight gradient XLA computes without the transposing
copy that a three-dimensional input costs, and the messages' gradient multiplies by a
transposed kernel built alongside the kernel rather than by XLA's transpose of the product.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.game.graph_obs import split_graph_observation
from patrolrl.training.networks import actor_view, critic_view, orthogonal, rows

KERNEL_SCALES = (0.5, 2.0)  # the edge kernels' length scales, in units of m


class VertexDense(nn.Module):
    """``nn.Dense`` applied to every row of ``x (..., H)`` through its 2-D view
    (:func:`rows`); the same parameters as ``nn.Dense``."""

    features: int
    kernel_init: Callable[..., jax.Array] = nn.initializers.lecun_normal()

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        kernel = self.param("kernel", self.kernel_init, (x.shape[-1], self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        return (rows(x) @ kernel + bias).reshape(x.shape[:-1] + (self.features,))


@jax.custom_vjp
def aggregate(kernels: jax.Array, kernels_t: jax.Array, h: jax.Array) -> jax.Array:
    """``kernels @ h``: messages ``(..., R, H)`` from the kernel rows ``(..., R, K)`` and the
    vertex states ``h (..., K, H)``. ``kernels_t (..., K, R)`` is the transposed kernel,
    which the gradient ``kernels_t @ g`` multiplies by; the kernels are functions of the
    observation, so no gradient flows into them."""
    return jnp.matmul(kernels, h)


def _aggregate_fwd(kernels, kernels_t, h):
    return jnp.matmul(kernels, h), (kernels, kernels_t)


def _aggregate_bwd(res, g):
    kernels, kernels_t = res
    return jnp.zeros_like(kernels), jnp.zeros_like(kernels_t), jnp.matmul(kernels_t, g)


aggregate.defvjp(_aggregate_fwd, _aggregate_bwd)


class MessageUpdate(nn.Module):
    """``Dense([h_v, agg_1v, ..., agg_Cv])`` of vertex states ``h (..., K, H)`` and their
    ``C`` aggregated messages ``agg (..., K, C H)`` (kernel by kernel), without building the
    concatenation: ``h`` meets the kernel's first block, and the messages its other ``C``
    blocks in one product. The parameters are ``nn.Dense``'s over the concatenation
    (``kernel ((C + 1) H, features)``, ``bias``), so it loads their checkpoints; it spares
    the concatenation's copies and their gradient's."""

    features: int
    kernel_init: Callable[..., jax.Array] = nn.initializers.lecun_normal()

    @nn.compact
    def __call__(self, h: jax.Array, agg: jax.Array) -> jax.Array:
        hw = h.shape[-1]
        kernel = self.param("kernel", self.kernel_init, (agg.shape[-1] + hw, self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        out = rows(h) @ kernel[:hw] + rows(agg) @ kernel[hw:] + bias
        return out.reshape(h.shape[:-1] + (self.features,))


def edge_kernels(w: jax.Array, real: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The message kernels of weights ``w (..., K, K)`` between real vertices: rows
    ``(..., K C, K)``, row ``(v, c)`` holding ``exp(-w_vu / s_c) / deg(v)`` over the
    neighbours ``u`` of ``v``, and their transpose ``(..., K, K C)``, built from the
    transposed weights (so a directed graph's kernels are right too) rather than copied."""

    def stacked(weights: jax.Array, edge: jax.Array, deg: jax.Array) -> jax.Array:
        return jnp.stack(
            [jnp.where(edge, jnp.exp(-weights / s), 0.0) / deg for s in KERNEL_SCALES], axis=-2
        )

    edge = (w > 0) & real[..., :, None] & real[..., None, :]
    deg = jnp.maximum(jnp.sum(edge, axis=-1, keepdims=True), 1).astype(w.dtype)
    c, k = len(KERNEL_SCALES), w.shape[-1]
    lead = w.shape[:-2]
    kernels = stacked(w, edge, deg).reshape(lead + (k * c, k))  # [(v, c), u]
    # [u, c, v] = exp(-w_vu / s_c) / deg(v), then [u, (v, c)].
    t = stacked(jnp.swapaxes(w, -1, -2), jnp.swapaxes(edge, -1, -2), jnp.swapaxes(deg, -1, -2))
    kernels_t = jnp.swapaxes(t, -1, -2).reshape(lead + (k, k * c))
    return kernels, kernels_t


def slot_kernels(table: jax.Array, w: jax.Array, real: jax.Array) -> jax.Array:
    """``(..., K, D, C)``: the message kernels ``exp(-w / s_c) / deg(v)`` of a table of
    edge slots (``table (..., K, D)`` neighbours, ``w (..., K, D)`` weights, 0 off an edge),
    over edges between real vertices."""
    lead, (k, d) = table.shape[:-2], table.shape[-2:]
    there = jnp.take_along_axis(real, table.reshape(lead + (k * d,)), axis=-1)
    edge = (w > 0) & real[..., :, None] & there.reshape(table.shape)
    deg = jnp.maximum(jnp.sum(edge, axis=-1, keepdims=True), 1).astype(w.dtype)
    return jnp.stack([jnp.where(edge, jnp.exp(-w / s), 0.0) / deg for s in KERNEL_SCALES], -1)


def slot_sum(kernel: jax.Array, table: jax.Array, h: jax.Array) -> jax.Array:
    """``sum_d kernel[..., v, d] h[..., table[v, d], :]`` for one kernel ``(..., K, D)``, slot
    by slot: each slot gathers one row ``(..., K, H)`` per vertex and adds it in, so the
    neighbours' states ``(..., K, D, H)`` are never held at once (the sparse network's
    forward pass at 200 vertices took 0.39x the time of gathering them all, on a CPU)."""
    table = jnp.broadcast_to(table, h.shape[:-1] + table.shape[-1:])  # h's leading axes
    out = jnp.zeros(kernel.shape[:-1] + h.shape[-1:], h.dtype)
    for d in range(table.shape[-1]):
        out = out + kernel[..., d, None] * jnp.take_along_axis(h, table[..., d, None], axis=-2)
    return out


def reverse_kernels(kernels: jax.Array, table: jax.Array) -> jax.Array:
    """``(..., K, D, C)``: for vertex ``u``'s slot ``d`` (the neighbour ``v``), the kernel of
    the slot of ``v``'s table that holds ``u``, 0 where there is none. The graphs are
    undirected and every edge is in the table (``game.params`` refuses a table too small),
    so these are the kernels of the messages ``u`` sends, found in ``u``'s own row."""
    lead, (k, d) = table.shape[:-2], table.shape[-2:]
    theirs = jnp.take_along_axis(table, table.reshape(lead + (k * d, 1)), axis=-2)
    match = theirs.reshape(lead + (k, d, d)) == jnp.arange(k)[:, None, None]
    flat = (table * d + jnp.argmax(match, axis=-1)).reshape(lead + (k * d, 1))
    c = kernels.shape[-1]
    kt = jnp.take_along_axis(kernels.reshape(lead + (k * d, c)), flat, axis=-2)
    return jnp.where(jnp.any(match, axis=-1)[..., None], kt.reshape(lead + (k, d, c)), 0.0)


@jax.custom_vjp
def gathered(kernels: jax.Array, kernels_t: jax.Array, table: jax.Array, h: jax.Array) -> jax.Array:
    """The messages ``(..., K, C H)`` over a table of edge slots: kernel by kernel,
    ``sum_d kernels[v, d, c] h[table[v, d]]``, as the dense product orders them. Their
    gradient gathers too, over the same table with the reverse kernels ``kernels_t``
    (:func:`reverse_kernels`) instead of scattering (XLA's gradient of a gather), in about
    the same time on a CPU; the kernels are functions of the observation, so no gradient
    flows into them."""
    return jnp.concatenate(
        [slot_sum(kernels[..., c], table, h) for c in range(kernels.shape[-1])], axis=-1
    )


def _gathered_fwd(kernels, kernels_t, table, h):
    return gathered(kernels, kernels_t, table, h), (kernels, kernels_t, table)


def _gathered_bwd(res, g):
    kernels, kernels_t, table = res
    c = kernels.shape[-1]
    width = g.shape[-1] // c
    parts = [
        slot_sum(kernels_t[..., i], table, g[..., i * width : (i + 1) * width]) for i in range(c)
    ]
    return jnp.zeros_like(kernels), jnp.zeros_like(kernels_t), None, sum(parts)


gathered.defvjp(_gathered_fwd, _gathered_bwd)


class GraphTrunk(nn.Module):
    """Vertex states ``(..., K, H)`` after ``layers`` rounds of message passing, and the
    pooled graph state: the mean and the max of the vertex states and, with ``ego``, the
    current vertex's state (``(..., 3H)``, else ``(..., 2H)``). ``w`` is the weights
    ``(..., K, K)`` or a table of edge slots ``(neighbours, weights)``."""

    width: int = 32
    layers: int = 2
    ego: bool = True

    @nn.compact
    def __call__(self, x: jax.Array, w: Any, real: jax.Array):
        c, k = len(KERNEL_SCALES), x.shape[-2]
        lead = x.shape[:-2]
        if isinstance(w, tuple):
            table, slots = w[0], slot_kernels(*w, real)
            slots_t = reverse_kernels(slots, table)

            def messages(h: jax.Array) -> jax.Array:
                return gathered(slots, slots_t, table, h)
        else:
            kernels, kernels_t = edge_kernels(w, real)

            def messages(h: jax.Array) -> jax.Array:
                # One batched (K C, K) @ (K, H) product per graph, whose rows (vertex,
                # kernel) make the messages (..., K, C H) without a transposing copy.
                return aggregate(kernels, kernels_t, h).reshape(lead + (k, c * self.width))

        keep = real[..., None].astype(x.dtype)
        embed = VertexDense(self.width, orthogonal(np.sqrt(2)), name="embed")
        h = nn.tanh(embed(x)) * keep
        for layer in range(self.layers):
            upd = MessageUpdate(self.width, orthogonal(1.0), name=f"update_{layer}")(h, messages(h))
            h = (h + nn.tanh(upd)) * keep
        count = jnp.maximum(jnp.sum(keep, axis=-2), 1.0)
        mean = jnp.sum(h, axis=-2) / count
        top = jnp.max(jnp.where(keep > 0, h, -1e9), axis=-2)
        if not self.ego:
            return h, jnp.concatenate([mean, top], axis=-1)
        # The current vertex's state: the patroller stands there (the "current" feature,
        # column 1, is largest there whether or not the features are normalized).
        here = jax.nn.one_hot(jnp.argmax(jnp.where(real, x[..., 1], -jnp.inf), axis=-1), k)
        ego = jnp.einsum("...k,...kh->...h", here.astype(h.dtype), h)
        return h, jnp.concatenate([mean, top, ego], axis=-1)


class VertexGraphDense(nn.Module):
    """``Dense([h_v, g])`` for every vertex ``v`` of vertex states ``h (..., K, A)`` and one
    graph state ``g (..., B)``, without broadcasting ``g`` to every vertex: its share, ``g``
    times the lower block of the kernel, is computed once per graph. The parameters are
    ``nn.Dense``'s over the concatenation (``kernel (A + B, features)``, ``bias``)."""

    features: int
    kernel_init: Callable[..., jax.Array] = nn.initializers.lecun_normal()

    @nn.compact
    def __call__(self, h: jax.Array, g: jax.Array) -> jax.Array:
        a = h.shape[-1]
        kernel = self.param("kernel", self.kernel_init, (a + g.shape[-1], self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        shared = g @ kernel[a:] + bias
        own = (rows(h) @ kernel[:a]).reshape(h.shape[:-1] + (self.features,))
        return own + shared[..., None, :]


class GraphActorCritic(nn.Module):
    """``(logits (..., K), value (...))`` of flat graph observations of ``num_features``
    features per vertex (and a table of ``degree`` edge slots, 0: the weights);
    ``action_mask`` (optional) is applied on top of the padding mask. The last
    ``critic_inputs`` entries (the game's hidden state, after the graph) are the critic's:
    its head reads them beside the pooled graph state, and the actor never does."""

    num_features: int
    width: int = 32
    layers: int = 2
    ego: bool = True
    degree: int = 0
    critic_inputs: int = 0

    @nn.compact
    def __call__(self, obs: jax.Array, action_mask: jax.Array | None = None):
        graph = actor_view(obs, self.critic_inputs)
        x, w = split_graph_observation(graph, self.num_features, self.degree)
        real = x[..., 0] > 0.5
        h, pooled = GraphTrunk(self.width, self.layers, self.ego, name="trunk")(x, w, real)

        def dense(name: str, width: int, scale: float = np.sqrt(2)) -> nn.Dense:
            return nn.Dense(width, kernel_init=orthogonal(scale), name=name)

        g = nn.tanh(dense("actor_pool", self.width)(pooled))
        head = VertexGraphDense(self.width, orthogonal(np.sqrt(2)), name="actor_head")
        z = nn.tanh(head(h, g))
        logits = VertexDense(1, orthogonal(0.01), name="actor_out")(z)[..., 0]
        allowed = real if action_mask is None else real & action_mask
        logits = jnp.where(allowed, logits, -1e9)

        seen = critic_view(pooled, obs, self.critic_inputs)
        v = nn.tanh(dense("critic_head", 2 * self.width)(seen))
        value = dense("critic_out", 1, 1.0)(v)[..., 0]
        return logits, value
