"""vmap over games and over params; padding instances of different sizes; a seventh attacker."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support import jit_reset

from patrolrl.game import make_params, reset, stack_params, step
from patrolrl.instances import generate_instance

batch_reset = jax.jit(jax.vmap(reset))  # games of stacked params, each its own


@pytest.mark.slow
def test_vmap_over_params_gives_each_game_its_own_attacker_and_instance():
    small, large = generate_instance(4, 0), generate_instance(7, 1)
    plist = [
        make_params(small, "MIA", pad_to=7),
        make_params(large, "PA", pad_to=7),
        make_params(small, "MVA", pad_to=7),
    ]
    params = stack_params(plist)
    keys = jax.random.split(jax.random.key(0), 3)
    obs, state = batch_reset(keys, params)
    assert state.attacker.tolist() == [0, 5, 4]
    assert obs.shape == (3, 1 + 7 + 7)
    # Games on the 4-vertex instance never start on, or attack, a padding vertex.
    v_step = jax.jit(jax.vmap(step))
    rng = np.random.default_rng(0)
    for i in range(200):
        sizes = np.array([4, 7, 4])
        action = jnp.asarray(rng.integers(0, sizes))
        keys = jax.random.split(jax.random.key(i + 1), 3)
        obs, state, reward, term, trunc, info = v_step(keys, state, action, params)
        target = np.asarray(state.target)
        assert np.all(target < sizes)
        assert np.all(np.asarray(obs)[[0, 2], 1 + 7 + 4 :] == 0)  # padding idleness reads 0
        state = jax.tree.map(
            lambda new, fresh, d=np.asarray(term | trunc): jnp.where(
                d.reshape((-1,) + (1,) * (new.ndim - 1)), fresh, new
            ),
            state,
            batch_reset(keys, params)[1],
        )
    # The same params and key, unbatched, give the same reset as batched.
    keys = jax.random.split(jax.random.key(5), 1)
    o1, _ = jit_reset(keys[0], plist[1])
    ob, _ = batch_reset(keys, stack_params([plist[1]]))
    np.testing.assert_array_equal(o1, ob[0])


@pytest.mark.slow
def test_a_seventh_attacker_is_one_function_and_one_registration():
    code = textwrap.dedent("""
        import jax, jax.numpy as jnp
        from patrolrl.game import argmax_allowed, make_params, register_attacker, attacker_names
        from patrolrl.game import reset_from_draws, transition, ResetDraws, StepDraws
        from patrolrl.instances import make_instance

        @register_attacker("LVA", "Least Value: the least valuable vertex")
        def least_value(view):
            return argmax_allowed(-view.values, view.allowed)

        assert attacker_names()[-1] == "LVA"
        inst = make_instance(edges=[[0, 1, 10.0], [1, 2, 10.0]], values=[1.5, 1.0, 2.0],
                             attack_times=[50, 50, 50], deadlines=[5], subset=[0],
                             preference=[0.2, 0.3, 0.5])
        p = make_params(inst, "LVA")
        s = reset_from_draws(ResetDraws(*(jnp.float32(0),) * 3), p)
        d = StepDraws(*(jnp.float32(0.5),) * 4)
        s, *_ = transition(s, 2, d, p)   # t = 20 >= 5: attacks vertex 1, the least valuable
        print(int(s.target))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"
