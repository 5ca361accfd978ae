"""Intruders of fixed priorities (``priority``): a favourite vertex and a fallback drawn per
game; exact picks on a hand-made instance, the draw's invariants, ``dr`` never drawing them,
and the particles belief's pair hypotheses."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support import Game, jit_resets, line

from patrolrl.errors import PatrolError
from patrolrl.game import ObsConfig, make_params, step_autoreset
from patrolrl.game.attackers import SPEC_MODELS
from patrolrl.game.belief import belief_posterior, hypothesis_names, pair_distributions
from patrolrl.game.family import THETA_SIZE, is_member_name, priority_pair
from patrolrl.game.numpy_engine import NumpyGame
from patrolrl.game.params import attacker_weights
from patrolrl.instances import generate_instance

SEVEN = [*SPEC_MODELS, "priority"]


def _line3():
    """0 -10- 1 -10- 2, deadline 5, attack time 50 everywhere."""
    return line(
        weights=(10.0, 10.0),
        values=(1.0, 2.0, 3.0),
        attack_times=(50, 50, 50),
        preference=(0.2, 0.3, 0.5),
    )


PAIRS = ObsConfig(belief=True, belief_mode="particles", particles=4, pair_hypotheses=True)


def _with_pair(g: Game, first: int, second: int) -> Game:
    theta = g.state.theta.at[THETA_SIZE:].set(jnp.asarray([first, second], g.state.theta.dtype))
    g.state = g.state.replace(theta=theta)
    return g


def test_first_then_the_fallback_by_hand():
    # The intruder prefers 2, then 0.
    g = _with_pair(Game(_line3(), "priority", start=0), 2, 0)
    g.move(2)  # t = 20 >= 5, on 2: its fallback, 0
    assert g.target == 0 and g.end == pytest.approx(70.0)
    g.move(0)  # t = 40: caught; it respawns with deadline t + 5
    assert g.target == -1
    g.move(1)  # t = 50, the patroller on 1: its favourite, 2
    assert g.target == 2


def test_a_fixed_target_waits_while_it_is_occupied():
    g = _with_pair(Game(_line3(), "priority", start=0), 1, -1)
    g.move(1)  # t = 10 on 1: no fallback, it waits
    assert g.target == -1
    g.move(1, stay=0.5)
    assert g.target == -1
    g.move(0)
    assert g.target == 1


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0, 0.999999), min_size=3, max_size=3), st.integers(1, 12))
def test_the_pair_is_two_distinct_real_vertices_or_a_fixed_target(u, n):
    first, second = (int(x) for x in priority_pair(jnp.asarray(u), n))
    assert 0 <= first < n
    assert second == -1 or (0 <= second < n and second != first)
    assert (second == -1) == (u[2] < 0.25 or n < 2)


def test_games_draw_their_own_pairs_and_dr_draws_none():
    inst = generate_instance(6, seed=1)
    params = make_params(inst, "priority", models=SEVEN)
    keys = jax.random.split(jax.random.key(0), 4000)
    _, state = jit_resets(keys, params)
    pairs = np.asarray(state.theta[:, THETA_SIZE:]).astype(int)
    firsts = np.bincount(pairs[:, 0], minlength=6) / len(pairs)
    np.testing.assert_allclose(firsts, 1 / 6, atol=0.03)
    assert abs(np.mean(pairs[:, 1] < 0) - 0.25) < 0.03
    assert is_member_name("priority") and is_member_name("PRIORITY")
    w = attacker_weights("dr", params.models)
    assert w[-1] == 0 and np.allclose(w[:6], 1 / 6)
    np.testing.assert_allclose(attacker_weights("dr+priority", params.models)[-1], 0.5)
    # the belief weighs the six beside it, not the intruders drawn per game
    assert make_params(inst, "dr", models=SEVEN, obs=ObsConfig(belief=True)).known.names == (
        SPEC_MODELS
    )


def test_engines_and_settings_refuse_what_they_cannot_play():
    inst = generate_instance(6, seed=0)
    with pytest.raises(PatrolError, match="JAX engine"):
        NumpyGame(make_params(inst, "priority", models=SEVEN))
    with pytest.raises(PatrolError, match="particles"):
        ObsConfig(belief=True, pair_hypotheses=True)


def test_pair_distributions_by_hand():
    allowed = jnp.asarray([1.0, 0.0, 1.0])  # the patroller is on 1
    probs = np.asarray(pair_distributions(allowed)).reshape(3, 3, 3)
    assert probs[0, 1].tolist() == [1, 0, 0]  # its favourite is free
    assert probs[1, 2].tolist() == [0, 0, 1]  # its favourite is occupied: the fallback
    assert probs[1, 0].tolist() == [1, 0, 0]
    assert probs[1, 1].tolist() == [0, 0, 0]  # (a diagonal pair is never weighed)


@pytest.mark.slow
def test_the_pair_belief_keeps_only_pairs_that_explain_the_captures():
    inst = generate_instance(6, seed=2)
    params = make_params(inst, "priority", models=SEVEN, obs=PAIRS)
    names = hypothesis_names(params)
    pair_rows = [i for i, n in enumerate(names) if n.startswith("pair/")]
    assert len(pair_rows) == 36
    games = 96
    keys = jax.random.split(jax.random.key(3), games)
    _, state = jit_resets(keys, params)
    step = jax.jit(jax.vmap(step_autoreset, in_axes=(0, 0, 0, None)))
    post = jax.jit(jax.vmap(lambda b: belief_posterior(b, params)[0]))
    rng = np.random.default_rng(0)
    checked = 0
    key = jax.random.key(4)
    for _ in range(40):
        key, sub = jax.random.split(key)
        actions = jnp.asarray(rng.integers(6, size=games), jnp.int32)
        _, state, _, term, trunc, info = step(jax.random.split(sub, games), state, actions, params)
        caught = np.asarray(info["captured"]) & ~np.asarray(term | trunc)
        if not caught.any():
            continue
        p = np.asarray(post(state.belief))[:, pair_rows].reshape(games, 6, 6)
        truth = np.asarray(state.theta[:, THETA_SIZE:]).astype(int)
        for g in np.flatnonzero(caught):
            v = int(state.v_cap[g])
            x, y = np.nonzero(p[g] > 1e-6)
            assert np.all((x == v) | (y == v))  # a pair that fits puts the capture first or second
            first, second = truth[g]
            if second >= 0:
                assert p[g, first, second] > 0  # the intruder's own pair is never ruled out
            checked += 1
    assert checked >= 5
