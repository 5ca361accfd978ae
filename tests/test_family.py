"""The scoring family of attackers (SPEC section 3): the six models as members, draw for draw;
exact picks on hand-made instances; names; the prior; the family as data of a batch."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support import Game, jit_resets, line, triangle

from patrolrl.errors import PatrolError
from patrolrl.game import ObsConfig, make_params, step_autoreset
from patrolrl.game.attackers import SPEC_MODELS, AttackerView, canonical_name
from patrolrl.game.family import (
    SIX,
    member_distribution,
    member_name,
    member_pick,
    parse_member,
    prior_theta,
)
from patrolrl.game.numpy_engine import NumpyGame
from patrolrl.instances import generate_instance, make_instance

PREF3 = (0.2, 0.3, 0.5)


def _play(params, games, steps, seed):
    """``(targets, ends, rewards)``, each ``(steps, games)``, of ``games`` random-walk games,
    every transition."""
    keys = jax.random.split(jax.random.key(seed), games)
    _, state = jit_resets(keys, params)
    moves = np.random.default_rng(seed).integers(params.num_vertices, size=(steps, games))
    out = _walk(state, jnp.asarray(moves, jnp.int32), jax.random.key(seed + 1), params)
    return tuple(np.asarray(x) for x in out)


@jax.jit
def _walk(state, moves, key, params):
    def one(carry, actions):
        state, key = carry
        key, sub = jax.random.split(key)
        keys = jax.random.split(sub, actions.shape[0])
        _, state, reward, *_ = jax.vmap(step_autoreset, in_axes=(0, 0, 0, None))(
            keys, state, actions, params
        )
        return (state, key), (state.target, state.end, reward)

    return jax.lax.scan(one, (state, key), moves)[1]


@pytest.mark.slow
@pytest.mark.parametrize("model", SPEC_MODELS)
def test_each_model_is_a_member_that_plays_its_game_draw_for_draw(model):
    inst = generate_instance(8, seed=3)
    name = member_name(SIX[model])
    as_model = _play(make_params(inst, model, models=[model]), 64, 300, seed=5)
    as_member = _play(make_params(inst, name, models=[name]), 64, 300, seed=5)
    for a, b in zip(as_model, as_member, strict=True):  # targets, ends, rewards
        np.testing.assert_array_equal(a, b)
    assert as_model[2].sum() > 0  # the games had captures


def test_the_numpy_engine_plays_a_member_at_a_models_point_as_the_model():
    # Near-ties and boundaries where float32 and float64 differ: a member at one of the six
    # points takes its model's picker, so the numpy engine's float64 game is the same.
    from patrolrl.game.numpy_engine import PICKERS, numpy_picker

    assert all(numpy_picker(member_name(SIX[m])) is PICKERS[m] for m in SIX)
    assert numpy_picker("score:idle=1,beta=inf") is PICKERS["MIA"]
    assert numpy_picker("score:idle=2") is None and numpy_picker("LVA") is None

    def target(edges, name, start, moves, u_target, pref=(0.25,) * 4):
        inst = make_instance(
            edges=edges, values=(1, 1.5, 1.2, 1.1), attack_times=(500,) * 4,
            deadlines=(80.0 if len(moves) > 1 else 1.0,), subset=(1, 2), preference=pref,
        )  # fmt: skip
        game = NumpyGame(make_params(inst, name, models=[name]))
        game.reset(0.0, 0.0, 0.0)
        game.place(start)
        for a in moves:
            game.step(a, 0.0, 0.5, 0.0, u_target)
        return game.target

    # vertices 2 and 1 are 1e-6 apart: at t = 90.000001 their idleness is 60.000001 and 60,
    # the same in float32; MIA (in float64) picks 2
    close = [[0, 2, 30], [2, 1, 1e-6], [1, 0, 30], [0, 3, 30]]
    assert target(close, "MIA", 0, [2, 1, 0, 3], 0.0) == 2
    assert target(close, "score:idle=1", 0, [2, 1, 0, 3], 0.0) == 2
    # PA's draw just under a quarter (a quarter in float32) is vertex 0
    ring = [[0, 1, 10], [1, 2, 10], [2, 3, 10], [3, 0, 10]]
    pa = "score:pref=1,beta=1,occupied=wait"
    assert target(ring, "PA", 3, [2], 0.25 - 1e-9) == 0 == target(ring, pa, 3, [2], 0.25 - 1e-9)


def test_names_read_and_write():
    assert parse_member("score:idle=1") == SIX["MIA"]
    assert parse_member("score:pref=1,beta=1,occupied=wait") == SIX["PA"]
    assert parse_member("score:value=1, occupied=wait") == SIX["MVA"]
    assert member_name(SIX["MISA"]) == "score:idle=1,subset=yes"
    for theta in SIX.values():
        assert parse_member(member_name(theta)) == theta
    assert canonical_name("SCORE:beta=inf,idle=1.0") == "score:idle=1"
    for bad, what in [
        ("score:idle=x", "bad value 'x' for idle"),
        ("score:speed=1", "unknown key 'speed'"),
        ("score:idle=-1", "idle and avg weights must be >= 0"),
        ("score:beta=0", "bad value '0' for beta"),
        ("score:subset=maybe", "bad value 'maybe' for subset"),
        ("score:idle=1,idle=2", "idle is given twice"),
        ("score:idle", "not key=value"),
    ]:
        with pytest.raises(PatrolError, match=what):
            parse_member(bad)


def test_least_value_member_by_hand():
    # 0 -10- 1 -10- 2, values 1.5, 1, 2: the least valuable vertex is 1.
    inst = line(
        weights=(10.0, 10.0), values=(1.5, 1.0, 2.0), attack_times=(50, 50, 50), preference=PREF3
    )
    g = Game(inst, "score:value=-1", start=0)
    g.move(2)  # t = 20 >= 5: attacks vertex 1
    assert g.target == 1 and g.end == pytest.approx(70.0)
    g.move(1)  # t = 30: caught
    assert g.target == -1


def test_a_member_that_waits_on_the_occupied_vertex_by_hand():
    # MVA's rule written as a member: values 1, 3, 2 on a triangle, the patroller sits on the
    # most valuable vertex: it waits; once the patroller leaves, it attacks vertex 1.
    inst = triangle(values=(1.0, 3.0, 2.0))
    g = Game(inst, "score:value=1,occupied=wait", start=1)
    g.move(1, stay=0.5)  # a stay on 1: t = 10 >= 5 but 1 is occupied
    assert g.target == -1
    g.move(0)
    assert g.target == 1
    # With occupied=avoid the same member attacks the next best, vertex 2, at once.
    g = Game(inst, "score:value=1", start=1)
    g.move(1, stay=0.5)
    assert g.target == 2


def test_a_finite_beta_draws_in_proportion_to_the_score():
    # Idleness 20 and 10 on the two other vertices (0 -10- 1 -10- 2, at 2 after 0 -> 1 -> 2),
    # beta 2: odds 400 : 100, so a draw below 0.8 picks vertex 0 and above it vertex 1.
    inst = line(
        weights=(10.0, 10.0),
        values=(1.0, 1.0, 1.0),
        attack_times=(99, 99, 99),
        deadlines=(15,),
        preference=PREF3,
    )
    for u, expect in ((0.79, 0), (0.81, 1)):
        g = Game(inst, "score:idle=1,beta=2", start=0)
        g.move(1)
        g.move(2, target=u)
        assert g.target == expect


def test_a_zero_preference_under_a_negative_weight_is_never_a_candidate():
    inst = triangle(preference=(0.0, 0.4, 0.6))
    g = Game(inst, "score:pref=-1", start=2)
    g.move(2, stay=0.5)  # vertex 0 has preference 0: the least preferred candidate is 1
    assert g.target == 1


def test_the_prior_matches_the_spec():
    u = jax.random.uniform(jax.random.key(0), (40_000, 9))
    theta = np.asarray(jax.jit(jax.vmap(prior_theta))(u))
    on = theta[:, :4] > 0
    assert on.any(axis=1).all()
    # Each feature on with probability 1/2, given that one is: 8/15.
    np.testing.assert_allclose(on.mean(axis=0), 8 / 15, atol=0.01)
    w = theta[:, :4][on]
    assert w.min() >= 0.5 and w.max() <= 2.0 and abs(w.mean() - 1.25) < 0.01
    assert abs(theta[:, 4].mean() - 0.25) < 0.01 and abs(theta[:, 6].mean() - 0.25) < 0.01
    finite = np.isfinite(theta[:, 5])
    assert abs(finite.mean() - 0.5) < 0.01
    beta = theta[finite, 5]
    assert beta.min() >= 0.5 and beta.max() <= 20.0
    # Log-uniform: log beta is uniform on [log 0.5, log 20].
    assert abs(np.log(beta).mean() - (math.log(0.5) + math.log(20)) / 2) < 0.02


@pytest.mark.slow
def test_family_games_each_face_their_own_member():
    inst = generate_instance(6, seed=0)
    params = make_params(inst, "family")
    assert params.models.names[-1] == "FAMILY" and params.attacker_weights[-1] == 1.0
    keys = jax.random.split(jax.random.key(0), 32)
    _, state = jit_resets(keys, params)
    assert state.theta.shape == (32, 7)
    assert len({tuple(t) for t in np.asarray(state.theta).tolist()}) == 32
    # dr+family: half the six, half the family.
    w = np.asarray(make_params(inst, "dr+family").attacker_weights)
    np.testing.assert_allclose(w, [1 / 12] * 6 + [0.5], rtol=1e-6)


def F32(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(low, high, width=32, allow_subnormal=False)


@jax.jit
def _pick_and_odds(theta, idle, avg, values, pref, subset, pos, draw):
    view = AttackerView(pos, idle, avg, values, subset, pref, jnp.ones(6, bool), draw)
    return (*member_pick(theta, view), member_distribution(theta, view))


@settings(max_examples=200, deadline=None)
@given(
    # weights as the engine holds them: float32, without subnormals (which XLA flushes to 0)
    st.lists(F32(0.0, 3.0), min_size=2, max_size=2),
    st.lists(F32(-2.0, 2.0), min_size=2, max_size=2),
    st.booleans(),
    st.one_of(st.just(math.inf), F32(0.125, 20.0)),
    st.booleans(),
    st.integers(0, 2**32 - 1),
)
def test_a_member_picks_only_candidates(w_pos, w_any, subset, beta, wait, seed):
    """Whatever the member and the view, a pick is a candidate (SPEC section 3): a real
    vertex, in the subset when ``subset``, never the occupied one (a pick of it under
    ``occupied = wait`` is a wait), never a zero preference under a negative weight; the
    odds the belief reads put no mass elsewhere and sum to at most 1."""
    rng = np.random.default_rng(seed)
    theta = jnp.asarray((*w_pos, *w_any, float(subset), beta, float(wait)), jnp.float32)
    idle = rng.choice([0.0, 3.0, 50.0], 6) * rng.random(6)
    pref = rng.dirichlet(np.ones(6)) * (rng.random(6) < 0.8)
    pref = pref / pref.sum() if pref.sum() > 0 else np.full(6, 1 / 6)
    sub = rng.random(6) < 0.5
    pos = int(rng.integers(6))
    args = (idle, idle * rng.random(6), 1 + rng.random(6), pref, sub)
    target, ok, odds = _pick_and_odds(
        theta, *(jnp.asarray(x, jnp.float32) for x in args[:4]), jnp.asarray(sub), pos,
        jnp.float32(rng.random()),
    )  # fmt: skip
    target, ok, odds = int(target), bool(ok), np.asarray(odds)
    allowed = np.ones(6, bool)
    if subset:
        allowed &= sub
    if float(theta[3]) < 0:  # as the member holds it, in float32
        allowed &= pref > 0
    allowed[pos] = False
    if ok:
        assert allowed[target]
    assert np.all(odds[~allowed] == 0) and odds.sum() <= 1 + 1e-5
    if not allowed.any():
        assert not ok


def test_engines_and_the_belief_refuse_what_they_cannot_play():
    inst = generate_instance(6, seed=0)
    with pytest.raises(PatrolError, match="JAX engine"):
        NumpyGame(make_params(inst, "family"))
    NumpyGame(make_params(inst, "score:idle=1,beta=2"))  # a named member is fine
    with pytest.raises(PatrolError, match="weighs models whose rules it knows"):
        make_params(inst, "family", models=["FAMILY"], obs=ObsConfig(belief=True))
    # Beside the six, the belief weighs the six and not the family under its prior.
    params = make_params(inst, "dr+family", obs=ObsConfig(belief=True))
    assert params.known.names == SPEC_MODELS and params.num_models == 7


@pytest.mark.slow
def test_a_run_trains_over_the_family_and_names_it(tmp_path):
    from patrolrl.training.config import TrainConfig
    from patrolrl.training.policy import read_run
    from patrolrl.training.run import train_run

    cfg = TrainConfig(
        attacker="dr+family", belief=True, total_steps=1024, num_envs=32, num_steps=32
    )
    assert cfg.model_names == [*SPEC_MODELS, "FAMILY"] and cfg.known_models == list(SPEC_MODELS)
    train_run(cfg, generate_instance(5, 0), tmp_path / "run", show_progress=False)
    saved, _ = read_run(tmp_path / "run")
    assert saved.models == (*SPEC_MODELS, "FAMILY")
    header = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "return/FAMILY" in header and "first_catch/FAMILY" in header
