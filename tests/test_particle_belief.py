"""The particle belief (``belief_mode="particles"``): a filter over a bank of hypotheses that
does not assume the six, and a block whose length does not depend on the bank."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support import Game, line

from patrolrl.errors import PatrolError
from patrolrl.game import ObsConfig, make_params
from patrolrl.game.attackers import AttackerView, register_attacker, unregister_attacker
from patrolrl.game.belief import (
    THETA_SIZE,
    belief_block,
    draw_particles,
    hypothesis_names,
    particle_distributions,
)
from patrolrl.game.env import reset, step
from patrolrl.game.family import SIX, member_distribution
from patrolrl.instances import generate_instance

ONLY_MIA = ObsConfig(belief=True, belief_mode="particles", particles=0, known=("MIA",))


jit_block = jax.jit(belief_block)  # one program per game's shapes, not one per operation


def block(g: Game) -> list[np.ndarray]:
    return [np.asarray(x) for x in jit_block(g.state.belief, g.params)]


def test_bank_and_block_by_hand():
    # 0 -10- 1, attack time 15, deadline 5, MIA. Hypotheses: MIA, the catch-all, "always 0"
    # and "always 1", each with prior 1/4.
    g = Game(line(), "MIA", obs=ONLY_MIA)
    assert hypothesis_names(g.params) == ["MIA", "catch-all", "fixed/0", "fixed/1"]
    threat, left, target, fit = block(g)
    assert threat.tolist() == [0, 0] and left.tolist() == [0, 0]
    assert target.tolist() == [0, 1]  # from 0, every attacking hypothesis would pick 1
    np.testing.assert_allclose(fit, [0.25, 1.0], rtol=1e-6)

    g.move(1)  # t=10: MIA attacks 0 (end 25); so do the catch-all and "always 0"
    threat, left, target, fit = block(g)
    np.testing.assert_allclose(threat, [0.75, 0.0], rtol=1e-6)
    np.testing.assert_allclose(left, [1.0, 0.0], rtol=1e-6)  # (25 - 10) / 15
    assert target.tolist() == [1, 0]
    np.testing.assert_allclose(fit, [0.25, 1.0], rtol=1e-6)

    reward, *_ = g.move(0)  # t=20: a capture at 0, which "always 1" cannot explain
    assert reward == 5.0
    threat, left, target, fit = block(g)
    assert threat.tolist() == [0, 0]
    np.testing.assert_allclose(fit, [1 / 3, math.log(3) / math.log(4)], rtol=1e-5)

    g.move(1)  # t=30: past the re-spawn deadline (25), the three left attack 0 (end 45)
    threat, left, _, _ = block(g)
    np.testing.assert_allclose(threat, [1.0, 0.0], rtol=1e-5)
    np.testing.assert_allclose(left, [1.0, 0.0], rtol=1e-5)


def test_padding_vertices_hold_no_hypothesis():
    g = Game(line(), "MIA", obs=ONLY_MIA, pad_to=4)
    assert len(hypothesis_names(g.params)) == 6  # fixed/2 and fixed/3 are padding
    _, _, _, fit = block(g)
    np.testing.assert_allclose(fit, [0.25, 1.0], rtol=1e-6)


@pytest.mark.parametrize("particles", [0, 8, 64])
def test_block_length_does_not_depend_on_the_bank(particles):
    inst = generate_instance(7, 0)
    cfg = ObsConfig(belief=True, belief_mode="particles", particles=particles)
    params = make_params(inst, "dr", obs=cfg)
    obs, _ = jax.eval_shape(reset, jax.random.key(0), params)  # the shape, without playing
    assert obs.shape == (1 + 7 + 7 + 3 * 7 + 2,) == (params.observation_size,)
    assert len(hypothesis_names(params)) == 6 + 1 + 7 + particles


def test_a_seventh_model_changes_nothing_for_a_particle_block():
    inst = generate_instance(7, 0)
    cfg = ObsConfig(belief=True, belief_mode="particles", particles=8)
    before = make_params(inst, "dr", obs=cfg)
    register_attacker("LVA7", "the least valuable vertex")(
        lambda v: (jnp.argmin(jnp.where(v.allowed, v.values, jnp.inf)), jnp.any(v.allowed))
    )
    try:
        after = make_params(inst, "dr", obs=cfg)
        assert after.observation_size == before.observation_size
    finally:
        unregister_attacker("LVA7")


def test_bad_settings_are_one_line_errors():
    with pytest.raises(PatrolError, match="belief_mode"):
        ObsConfig(belief=True, belief_mode="bayes")
    with pytest.raises(PatrolError, match="particles"):
        ObsConfig(belief=True, belief_mode="particles", particles=-1)


def _view(seed: int, k: int = 8) -> AttackerView:
    rng = np.random.default_rng(seed)

    def pos_array(scale):
        return jnp.asarray(rng.random(k) * scale + 0.05, jnp.float32)

    real = np.arange(k) < k - 1
    preference = np.where(real, rng.random(k) + 0.05, 0.0)
    return AttackerView(
        pos=jnp.asarray(rng.integers(k - 2)),
        idle=pos_array(60),
        avg=pos_array(30),
        values=pos_array(1),
        subset_mask=jnp.asarray(rng.random(k) < 0.5),
        preference=jnp.asarray(preference / preference.sum(), jnp.float32),  # PA's odds
        vertex_mask=jnp.asarray(real),
        draw=jnp.asarray(0.5, jnp.float32),
    )


# One compile for every example (the views and banks have one shape).
_bank_distributions = jax.jit(particle_distributions)
_member_distributions = jax.jit(jax.vmap(member_distribution, in_axes=(0, None)))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 3))
def test_the_bank_plays_the_family_s_distributions(view_seed, bank_seed):
    # The bank's log-space product is member_distribution, times 1 - h, on any view whose
    # features are positive (the particles' weights are the prior's, all positive).
    bank = draw_particles(16, bank_seed)
    view = _view(view_seed)
    fast = _bank_distributions(bank, view)
    each = _member_distributions(bank[:, :THETA_SIZE], view)
    np.testing.assert_allclose(fast, each * (1 - bank[:, THETA_SIZE:]), atol=2e-5)


def test_the_six_as_particles_are_the_models():
    bank = jnp.asarray([(*theta, 0.0) for theta in SIX.values()], jnp.float32)
    view = _view(3)
    from patrolrl.game.attackers import attacker_set

    exact = attacker_set(list(SIX)).target_distributions(view)
    np.testing.assert_allclose(particle_distributions(bank, view), exact, atol=1e-6)


def _play(obs: ObsConfig, models, steps: int = 300):
    """A game of MI-P's moves against ``models`` (a uniform draw of one), with every
    transition's belief."""
    params = make_params(generate_instance(8, 1), "dr", obs=obs, models=models)

    @jax.jit
    def run(key):
        _, s = reset(key, params)

        def body(s, k):
            idle = jnp.where(params.vertex_mask, s.t - s.last, -1.0).at[s.pos].set(-1.0)
            o, s2, *_ = step(k, s, jnp.argmax(idle), params)
            return s2, (s2.belief, o)

        return jax.lax.scan(body, s, jax.random.split(key, steps))[1]

    return params, run


DETERMINISTIC = ["MIA", "AIA", "MISA", "SIA", "MVA"]


@pytest.mark.parametrize("seed", [0, 1])
def test_particle_filter_tracks_the_known_models_as_the_exact_filter_does(seed):
    # Merged over deadlines and held in ring slots, each known model's hypotheses carry the
    # mass the per-deadline filter gives them, step for step.
    exact_obs = ObsConfig(belief=True)
    bank_obs = ObsConfig(belief=True, belief_mode="particles", particles=4)
    _, exact = _play(exact_obs, DETERMINISTIC)
    _, bank = _play(bank_obs, DETERMINISTIC)
    key = jax.random.key(seed)
    (b1, _), (b2, _) = exact(key), bank(key)
    a = len(DETERMINISTIC)
    np.testing.assert_allclose(b2.wait[:, :a], b1.wait, atol=1e-6)
    np.testing.assert_allclose(b2.mass[:, :a].sum(axis=(2, 4)), b1.mass.sum(axis=(2, 4)), atol=1e-6)
    np.testing.assert_allclose(b2.log_evidence[:, :a], b1.log_evidence, rtol=1e-6)


def test_an_attacker_outside_the_bank_leaves_the_block_finite_and_in_range():
    from patrolrl.adversaries.zoo import zoo

    names = zoo()[:8]
    cfg = ObsConfig(belief=True, belief_mode="particles", particles=16, known=tuple(SIX))
    _, run = _play(cfg, names, 400)
    for seed in range(3):
        _, obs = run(jax.random.key(seed))
        tail = np.asarray(obs)[:, -(3 * 8 + 2) :]
        assert np.isfinite(tail).all()
        assert (tail >= 0).all() and (tail <= 1 + 1e-6).all()
