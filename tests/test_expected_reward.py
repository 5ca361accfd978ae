"""The belief's expected capture (``game.belief.capture_odds``) and the trainer's
``reward_signal="expected"``, which pays the learner that expectation instead of the sampled
capture."""

from __future__ import annotations

import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support import OPTIMIZED, Game, line

from patrolrl.errors import PatrolError
from patrolrl.game import ObsConfig, make_params
from patrolrl.game.env import reset, step
from patrolrl.instances import generate_instance
from patrolrl.training.config import TrainConfig
from patrolrl.training.run import train_run


def test_capture_odds_by_hand():
    # 0 -10- 1, attack time 15, deadline 5; the belief weighs MIA and PA (preference 1/2).
    obs = ObsConfig(belief=True, known=("MIA", "PA"))
    g = Game(line(), "MIA", obs=obs, models=("MIA", "PA"))
    *_, info = g.move(1)  # t=10: no attack was under way anywhere
    assert float(info["capture_odds"]) == 0.0
    # MIA attacks 0 now (end 25); PA draws 0 with chance 1/2 (else 1, occupied: it waits).
    _, _, _, info = g.move(0)  # t=20
    np.testing.assert_allclose(float(info["capture_odds"]), 0.5 * 1 + 0.5 * 0.5, rtol=1e-6)
    assert bool(info["captured"])  # it faced MIA


def test_capture_odds_without_belief_is_the_capture():
    g = Game(line(), "MIA")
    g.move(1)
    _, _, _, info = g.move(0)
    assert bool(info["captured"]) and float(info["capture_odds"]) == 1.0


@pytest.mark.slow
def test_capture_odds_match_the_captures_on_average():
    # Random play against the six drawn uniformly: the summed odds and the captures agree
    # within the captures' sampling noise (fixed seeds: the check is deterministic).
    params = make_params(generate_instance(10, 3), obs=ObsConfig(belief=True, last_capture=True))

    def play(key):
        obs, s = reset(jax.random.fold_in(key, 0), params)

        def body(carry, _):
            s, key, alive = carry
            key, ka, ks = jax.random.split(key, 3)
            _, s, _, term, trunc, info = step(ks, s, jax.random.randint(ka, (), 0, 10), params)
            odds = jnp.where(alive, info["capture_odds"], 0.0)
            return (s, key, alive & ~term & ~trunc), (odds, alive & info["captured"])

        _, (odds, caps) = jax.lax.scan(body, (s, key, jnp.array(True)), None, 200)
        return odds.sum(), caps.sum()

    keys = jax.random.split(jax.random.PRNGKey(0), 3000)
    odds, caps = jax.jit(jax.vmap(play)).lower(keys).compile(OPTIMIZED)(keys)  # it runs long
    total, captures = float(odds.sum()), float(caps.sum())
    assert captures > 200  # enough captures for the check to mean something
    assert abs(total - captures) < 3 * np.sqrt(captures)


def test_expected_reward_needs_the_belief():
    with pytest.raises(PatrolError, match="reward_signal 'expected' needs the belief"):
        TrainConfig(reward_signal="expected", belief=False).validate()
    with pytest.raises(PatrolError, match="reward_signal: unknown value"):
        TrainConfig(reward_signal="dense", belief=True).validate()


@pytest.mark.slow
def test_expected_reward_trains_and_counts_the_captures(tmp_path):
    # The learner is paid the expectation; the logged returns are still 5 per capture.
    cfg = TrainConfig(
        attacker="dr",
        belief=True,
        last_capture=True,
        reward_signal="expected",
        total_steps=4096,
        num_envs=32,
        num_steps=64,
        num_minibatches=2,
        update_epochs=1,
    )
    result = train_run(cfg, generate_instance(6, 0), tmp_path / "run", show_progress=False)
    assert result.env_steps == 4096
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    for row in rows:
        for m in ("MIA", "PA"):
            if float(row[f"episodes/{m}"]) > 0:
                assert float(row[f"return/{m}"]) == pytest.approx(
                    5.0 * float(row[f"captures/{m}"]), rel=1e-5
                )
