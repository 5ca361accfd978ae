"""A team's graph layout (``teammates``): the graph network's view of the other patrollers is
the team's vector layout's, feature by feature."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support import jit_reset, jit_step

from patrolrl.errors import PatrolError
from patrolrl.game import make_params
from patrolrl.game.graph_obs import graph_feature_names, split_graph_observation
from patrolrl.game.types import TEAMMATE_FEATURES, ObsConfig
from patrolrl.instances import generate_instance

GRAPH = ObsConfig(layout="graph", last_capture=True, teammates=True)


def _play(params, moves=(2, 5, 1, 4, 3, 0, 6)):
    obs, state = jit_reset(jax.random.key(3), params)
    seen = [(obs, state)]
    for i, a in enumerate(moves):
        obs, state, *_ = jit_step(jax.random.key(50 + i), state, jnp.asarray(a), params)
        seen.append((obs, state))
    return seen


def test_the_team_graph_layout_shows_the_teammates_as_the_team_layout_does():
    inst = generate_instance(8, 1)
    names = graph_feature_names(GRAPH)
    assert names[-3:] == TEAMMATE_FEATURES
    cols = [names.index(n) for n in TEAMMATE_FEATURES]
    graph = _play(make_params(inst, obs=GRAPH, patrollers=3))
    flat = _play(make_params(inst, patrollers=3))
    k, m = inst.num_vertices, inst.mean_distance
    deciders = set()
    for (g_obs, g_state), (f_obs, f_state) in zip(graph, flat, strict=True):
        assert np.array_equal(g_state.positions, f_state.positions)  # the same games
        deciders.add(int(g_state.decider))
        x, _ = split_graph_observation(g_obs, len(names))
        at, heading, soonest = np.asarray(f_obs[1 + 2 * k :]).reshape(3, k)
        assert np.array_equal(x[:, cols[0]], at) and np.array_equal(x[:, cols[1]], heading)
        assert np.allclose(x[:, cols[2]], soonest / m, rtol=1e-5)
        assert int(np.argmax(x[:, 1])) == int(g_state.pos)  # current: the decider's vertex
    assert len(deciders) > 1 and any(np.any(np.asarray(o)[1 + 2 * k :] > 0) for o, _ in flat)
    # Alone, the features are there and zero; a team's graph layout must have them.
    (obs, _), *_ = _play(make_params(inst, obs=GRAPH))
    x, _ = split_graph_observation(obs, len(names))
    assert np.all(np.asarray(x[:, cols]) == 0)
    with pytest.raises(PatrolError, match="teammates"):
        make_params(inst, obs=ObsConfig(layout="graph"), patrollers=2)
    with pytest.raises(PatrolError, match="teammates"):
        ObsConfig(teammates=True)
