"""The JAX step against the plain-Python reference, transition by transition, on the same draws."""

from __future__ import annotations

from functools import partial

import jax
import numpy as np
import pytest
from support import jit_observation, jit_reset_from_draws, jit_transition

from patrolrl.game import (
    ObsConfig,
    ResetDraws,
    StepDraws,
    make_params,
)
from patrolrl.game.attackers import attacker_names
from patrolrl.game.family import FAMILY, PRIORITY, parse_member
from patrolrl.game.reference import (
    ref_extra_blocks,
    ref_prior,
    ref_priority,
    ref_reset,
    ref_step,
)
from patrolrl.instances import generate_instance, load_instance

# The draws as the engine makes them, one compiled call each (not one dispatch per operation)
split = jax.jit(jax.random.split)
sample_reset, sample_step = jax.jit(ResetDraws.sample), jax.jit(StepDraws.sample)


def _compare(inst, attacker, seed, steps, horizon=1000, x64=True):
    with jax.enable_x64(x64):
        params = make_params(inst, attacker, horizon=horizon)
        blocks = params.replace(obs=ObsConfig(last_capture=True, mean_idleness=True))
        weights = [float(w) for w in params.attacker_weights]
        names = params.models.names
        # The reference's models: names, and members of the scoring family as theta.
        models = tuple(parse_member(n) if n.startswith("score:") else n for n in names)
        step_fn = partial(jit_transition, params=params)
        reset_fn = partial(jit_reset_from_draws, params=params)
        rng = np.random.default_rng(seed)
        key = jax.random.key(seed)
        k = inst.num_vertices
        rtol = 1e-12 if x64 else 1e-6
        ref = None
        games = 0
        for i in range(steps):
            if ref is None or ref.done:
                key, sub = split(key)
                rd = jax.device_get(sample_reset(sub))
                state = reset_fn(rd)
                ref = ref_reset(
                    inst,
                    weights,
                    float(rd.pos),
                    float(rd.deadline),
                    float(rd.attacker),
                    models=models,
                )
                games += 1
                assert int(state.pos) == ref.pos
                assert float(state.deadline) == pytest.approx(ref.deadline, rel=rtol)
                assert models[int(state.attacker)] == ref.attacker
                if ref.attacker == FAMILY:  # a member drawn from the prior, on the same draws
                    ref.attacker = ref_prior([float(u) for u in rd.family])
                    np.testing.assert_allclose(np.asarray(state.theta[:7]), ref.attacker, rtol=rtol)
                elif ref.attacker == PRIORITY:  # an intruder's pair, on the same draws
                    ref.attacker = ref_priority([float(u) for u in rd.family], k)
                    pair = (ref.attacker.first, ref.attacker.second)
                    assert tuple(int(x) for x in state.theta[7:]) == pair
            # A random policy that stays a quarter of the time.
            action = ref.pos if rng.random() < 0.25 else int(rng.integers(k))
            key, sub = split(key)
            d = jax.device_get(sample_step(sub))
            state, reward, term, trunc, info = step_fn(state, action, d)
            obs = np.asarray(jit_observation(state, blocks)[-(2 * k + 2) :])  # float32 by design
            s, reward, term, trunc = jax.device_get((state, reward, term, trunc))
            r_ref, term_ref, trunc_ref = ref_step(
                ref,
                inst,
                action,
                tuple(float(x) for x in (d.neighbour, d.stay, d.deadline, d.target)),
                horizon=horizon,
            )
            ctx = f"step {i}, game {games}"
            assert float(s.t) == pytest.approx(ref.t, rel=rtol, abs=1e-9), ctx
            assert (float(reward), bool(term), bool(trunc)) == (r_ref, term_ref, trunc_ref), ctx
            assert int(s.target) == ref.target, ctx
            if ref.end is not None:
                assert float(s.end) == pytest.approx(ref.end, rel=rtol), ctx
            np.testing.assert_allclose(s.last, ref.last, rtol=rtol, err_msg=ctx)
            np.testing.assert_allclose(s.avg, ref.avg, rtol=max(rtol, 1e-9), atol=1e-6, err_msg=ctx)
            assert s.history.tolist() == ref.history, ctx
            assert int(s.v_cap) == ref.v_cap, ctx
            assert float(s.t_cap) == pytest.approx(ref.t_cap, rel=rtol), ctx
            np.testing.assert_allclose(
                obs,
                ref_extra_blocks(ref, k),
                rtol=1e-6,
                atol=1e-4,
                err_msg=ctx,
            )
            assert int(s.captures) == ref.captures, ctx
            assert float(s.deadline) == pytest.approx(ref.deadline, rel=rtol), ctx
        return games


@pytest.mark.slow
@pytest.mark.parametrize("attacker", attacker_names() + ["dr"])
def test_jax_matches_reference_on_generated_instances(attacker):
    for seed, (k, topo) in enumerate([(5, "delaunay"), (8, "complete"), (10, "delaunay")]):
        inst = generate_instance(k, seed, topo)
        games = _compare(inst, attacker, seed, steps=400, horizon=60)
        assert games >= 2


@pytest.mark.slow
@pytest.mark.parametrize(
    "attacker",
    [
        "family",
        "dr+family",
        "score:idle=1.5,value=-1,beta=3",
        "score:avg=0.7,pref=2,subset=yes,occupied=wait",
        "score:pref=-1,beta=0.5,occupied=wait",
        "priority",
        "dr+priority",
    ],
)
def test_the_scoring_family_matches_the_reference(attacker):
    for seed, (k, topo) in enumerate([(5, "delaunay"), (8, "complete")]):
        inst = generate_instance(k, seed + 10, topo)
        games = _compare(inst, attacker, seed, steps=400, horizon=60)
        assert games >= 2


def test_jax_matches_reference_on_a_real_map():
    _compare(load_instance("1r5", seed=3), "dr", seed=7, steps=500, horizon=200)


def test_float32_engine_matches_reference_on_a_map():
    # The default float32 engine agrees with the float64 reference on a map with integer
    # costs, where the times of moves are exact in float32 too.
    inst = load_instance("grid", seed=1)
    _compare(inst, "MIA", seed=2, steps=200, horizon=50, x64=False)
