"""The graph network's sparse messages (``gnn_degree``): each vertex's edges as a table of
``D`` slots in the observation instead of the ``K x K`` weights, the same network on it."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support import jit_reset, jit_step

from patrolrl.errors import PatrolError
from patrolrl.game import make_params
from patrolrl.game.graph_obs import graph_feature_names, split_graph_observation
from patrolrl.game.types import ObsConfig
from patrolrl.instances import generate_instance, make_instance
from patrolrl.training.graph_networks import GraphActorCritic
from patrolrl.training.normalization import ObsNormalizer

DENSE = ObsConfig(layout="graph", last_capture=True, mean_idleness=True)
F = len(graph_feature_names(DENSE))


def _games(params, n=5):
    """Observations of ``n`` games a few fixed moves in, stacked."""
    out = []
    for g in range(n):
        obs, state = jit_reset(jax.random.key(g), params)
        for i, a in enumerate((3, 1, 4, 1, 5)[: g + 1]):
            obs, state, *_ = jit_step(jax.random.key(100 + i), state, jnp.asarray(a), params)
        out.append(obs)
    return jnp.stack(out)


def _star():
    """A star around vertex 1 (degree 3) with a tail: 0 - 1 - 2, 1 - 3."""
    return make_instance(
        edges=[[0, 1, 1.0], [1, 2, 2.0], [1, 3, 1.5]],
        values=[1.0, 2.0, 3.0, 4.0],
        attack_times=[9.0, 9.0, 9.0, 9.0],
        deadlines=[4.0],
        subset=[0],
        preference=[0.25] * 4,
    )


def sparse_obs(degree: int) -> ObsConfig:
    return dataclasses.replace(DENSE, graph_degree=degree)


def test_the_table_holds_each_vertexs_edges_in_order_and_its_weights():
    inst = _star()
    params = make_params(inst, obs=sparse_obs(4), pad_to=6)
    assert params.obs.size(6, params.num_models) == 6 * (F + 2 * 4)
    x, (nbr, w) = split_graph_observation(_games(params, 1)[0], F, 4)
    m = inst.mean_distance
    assert x.shape == (6, F) and nbr.dtype == jnp.int32
    assert np.asarray(nbr[1, :3]).tolist() == [0, 2, 3]
    assert np.allclose(w[1], np.array([1.0, 2.0, 1.5, 0.0]) / m, rtol=1e-6)
    assert np.asarray(nbr[0, :1]).tolist() == [1] and np.allclose(w[0, 1:], 0.0)
    assert np.all(np.asarray(w[4:]) == 0.0)  # padding vertices have no edges
    with pytest.raises(PatrolError, match="graph_degree: vertex 1 has 3 edges"):
        make_params(inst, obs=sparse_obs(2))
    with pytest.raises(PatrolError, match="graph_degree"):
        ObsConfig(graph_degree=3)  # a setting of the graph layout


@pytest.mark.slow
@pytest.mark.parametrize("pad_to", [13])
def test_sparse_messages_give_the_dense_networks_outputs_and_gradients(pad_to):
    """One network's parameters, on the dense and the sparse observation of the same games:
    the same logits, value and parameter gradients (up to rounding), padding included."""
    inst = generate_instance(11, 2)
    degree = int(np.max(np.sum(inst.weights > 0, axis=1))) + 1
    dense = _games(make_params(inst, obs=DENSE, pad_to=pad_to))
    sparse = _games(make_params(inst, obs=sparse_obs(degree), pad_to=pad_to))
    k = pad_to or 11
    assert (sparse.shape[-1], dense.shape[-1]) == (k * (F + 2 * degree), k * (F + k))
    net_d, net_s = GraphActorCritic(F, 16, 2), GraphActorCritic(F, 16, 2, degree=degree)
    variables = jax.jit(net_d.init)(jax.random.key(0), dense)  # one program, not one an op

    def loss(net, v, obs):
        logits, value = net.apply(v, obs)
        ranked = jax.nn.log_softmax(logits) * jnp.arange(logits.shape[-1])
        return jnp.sum(ranked) + jnp.sum(value**2)

    (ld, vd), (ls, vs) = (
        jax.jit(net_d.apply)(variables, dense),
        jax.jit(net_s.apply)(variables, sparse),
    )
    real = np.asarray(split_graph_observation(dense, F)[0][..., 0] > 0.5)
    assert np.allclose(np.asarray(ld)[real], np.asarray(ls)[real], atol=1e-5)
    assert np.allclose(vd, vs, atol=1e-5)
    gd = jax.jit(jax.grad(lambda v: loss(net_d, v, dense)))(variables)
    gs = jax.jit(jax.grad(lambda v: loss(net_s, v, sparse)))(variables)
    close = jax.tree.map(lambda a, b: np.allclose(a, b, rtol=1e-4, atol=1e-5), gd, gs)
    assert all(jax.tree.leaves(close))
    # The normalizer scales the features as the dense layout's does, and leaves the table.
    norm, norm_d = ObsNormalizer("graph", F, degree=degree), ObsNormalizer("graph", F)

    @jax.jit
    def normalized(obs):
        return (
            norm.normalize(norm.update(norm.create(obs.shape[-1]), obs), obs),
            norm_d.normalize(norm_d.update(norm_d.create(dense.shape[-1]), dense), dense),
        )

    z, zd = normalized(sparse)
    assert np.array_equal(z[..., k * F :], sparse[..., k * F :])
    xz = split_graph_observation(z, F, degree)[0]
    assert np.allclose(xz, split_graph_observation(zd, F)[0], atol=1e-6)
    assert not np.allclose(xz[..., 1:], split_graph_observation(sparse, F, degree)[0][..., 1:])
