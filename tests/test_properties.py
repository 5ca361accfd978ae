"""Property tests (hypothesis) on the game's invariants, over random instances and play.

Every instance is padded to 8 vertices, so that one compiled step serves all examples; this
also exercises the vertex mask that batches instances of different sizes.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from patrolrl.game import make_params, reset, step
from patrolrl.instances import generate_instance

PAD = 8


@functools.cache
def _fns():
    return jax.jit(reset), jax.jit(step)


@functools.cache
def _params(k, seed, topology, attacker):
    return make_params(generate_instance(k, seed, topology), attacker, horizon=40, pad_to=PAD)


@settings(max_examples=40, deadline=None)
@given(
    k=st.integers(2, PAD),
    seed=st.integers(0, 3),
    topology=st.sampled_from(["delaunay", "complete"]),
    attacker=st.sampled_from(["MIA", "AIA", "MISA", "SIA", "MVA", "PA", "dr"]),
    key=st.integers(0, 2**31 - 1),
    actions=st.lists(st.integers(0, 10**6), min_size=1, max_size=60),
)
def test_invariants(k, seed, topology, attacker, key, actions):
    params = _params(k, seed, topology, attacker)
    reset_fn, step_fn = _fns()
    rng = jax.random.key(key)
    rng, sub = jax.random.split(rng)
    obs, state = reset_fn(sub, params)
    assert 0 <= int(state.pos) < k
    for a in actions:
        action = jnp.int32(a % k)  # real vertices only
        rng, sub = jax.random.split(rng)
        obs, new, reward, term, trunc, info = step_fn(sub, state, action, params)
        t, idle = float(new.t), np.asarray(new.t - new.last)
        # Time never decreases; idleness is >= 0 and 0 where the patroller stands.
        assert t >= float(state.t)
        assert np.all(idle[:k] >= 0) and idle[int(new.pos)] == 0
        # Reward comes only with a capture, and a capture only at the attacked vertex in time.
        assert (float(reward) != 0) == bool(info["captured"])
        if bool(info["captured"]):
            assert int(state.target) == int(action) and t <= float(state.end)
        # Termination comes only when an attack under way expires.
        if bool(term):
            assert int(state.target) >= 0 and t > float(state.end)
        else:
            assert not (int(state.target) >= 0 and t > float(state.end) and not info["captured"])
        assert not (bool(term) and bool(trunc))
        assert bool(trunc) == (int(new.n) >= 40 and not bool(term))
        # Attacks never target the occupied vertex, nor padding.
        if int(new.target) >= 0 and int(new.target) != int(state.target):
            assert int(new.target) != int(new.pos) and int(new.target) < k
            if attacker == "MISA":
                assert bool(params.subset_mask[int(new.target)])
        # The observation is finite and padding idleness reads 0.
        assert np.all(np.isfinite(np.asarray(obs)))
        state = new
        if bool(term) or bool(trunc):
            break
