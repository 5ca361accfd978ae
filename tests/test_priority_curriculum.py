"""The worst-case curriculum within the intruders of fixed priorities (``priority``): the
favourites' weights by hand, games drawing their favourite by them, the settings it refuses,
and a tiny training that logs it, resumes and repeats itself."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization
from support import jit_resets
from test_training import TINY, _rows

from patrolrl.errors import PatrolError
from patrolrl.game import make_params
from patrolrl.game.attackers import SPEC_MODELS
from patrolrl.game.family import THETA_SIZE, priority_pair
from patrolrl.instances import generate_instance
from patrolrl.training.checkpoint import load_tree
from patrolrl.training.config import TrainConfig
from patrolrl.training.curriculum import FavouriteStats, ModelStats, model_statistics
from patrolrl.training.logger import FAVOURITES
from patrolrl.training.rollouts import favourite_of
from patrolrl.training.run import train_run

SEVEN = [*SPEC_MODELS, "priority"]


def test_a_favourite_is_drawn_by_the_weights():
    # u[2] >= 1/4: a fallback; the first by the weights, cumulative (0.5, 0.5, 1.0, 1.0)
    for u0, first in ((0.1, 0), (0.49, 0), (0.51, 2), (0.99, 2)):
        pair = priority_pair(jnp.asarray([u0, 0.0, 0.9]), 4, jnp.asarray([0.5, 0, 0.5, 0]))
        assert int(pair[0]) == first and int(pair[1]) != first
    # without weights: uniform, as before
    assert int(priority_pair(jnp.asarray([0.6, 0.0, 0.9]), 4)[0]) == 2


def test_games_draw_their_favourite_from_the_params():
    inst = generate_instance(6, seed=1)
    params = make_params(inst, "priority", models=SEVEN)
    keys = jax.random.split(jax.random.key(0), 3000)
    weights = jnp.asarray([0.0, 0.0, 0.0, 0.0, 0.8, 0.2])
    _, state = jit_resets(keys, params.replace(priority_weights=weights))
    firsts = np.bincount(np.asarray(state.theta[:, THETA_SIZE]).astype(int), minlength=6)
    np.testing.assert_allclose(firsts / len(keys), weights, atol=0.03)


def _traj(favourite, done, captures):
    return {
        "favourite": jnp.asarray(favourite, jnp.int32),
        "done": jnp.asarray(done, bool),
        "ep_captures": jnp.asarray(captures, jnp.int32),
        "attacker": jnp.where(jnp.asarray(favourite) >= 0, 1, 0),
        "ep_return": jnp.zeros(np.shape(favourite)),
        "ep_length": jnp.ones(np.shape(favourite), jnp.int32),
    }


def test_the_favourites_weights_by_hand():
    stats = ModelStats.create(2, jnp.asarray([True, True, True, False]))
    np.testing.assert_allclose(stats.favourites.weights, [1 / 3, 1 / 3, 1 / 3, 0])
    # Two steps of three games. Favourite 0: two games end, one had a capture (0.5);
    # favourite 1: one ends with captures (1.0); favourite 2: none ends (counts as 0); the
    # game of another model (-1) and a game still running are not counted.
    traj = _traj(
        favourite=[[0, 1, -1], [0, 2, 0]],
        done=[[True, True, True], [False, False, True]],
        captures=[[0, 3, 5], [9, 9, 2]],
    )
    statistics = jax.jit(model_statistics, static_argnums=(2, 3, 4))
    new, metrics = statistics(stats, traj, 2, 2.0, 0.1)
    fav = new.favourites
    np.testing.assert_allclose(fav.catch, [0.5, 1.0, 0.0, 0.0])
    assert fav.seen.tolist() == [True, True, False, False]
    tilt = np.exp(-2.0 * np.asarray([0.5, 1.0, 0.0]))
    expected = 0.9 * tilt / tilt.sum() + 0.1 / 3
    np.testing.assert_allclose(fav.weights, [*expected, 0.0], rtol=1e-6)
    assert float(metrics["priority_worst_first_catch"]) == 0.5
    assert float(metrics["priority_top_weight"]) == pytest.approx(1 / 3)
    # The next rollout moves the moving averages (weight 0.1): favourite 1 is caught 0 of 1.
    again, _ = statistics(new, _traj([[1]], [[True]], [[0]]), 2, 2.0, 0.1)
    np.testing.assert_allclose(again.favourites.catch, [0.5, 0.9, 0.0, 0.0], rtol=1e-6)
    # Without the curriculum, no favourites and no metrics of theirs.
    plain, m = model_statistics(ModelStats.create(2), traj, 2)
    assert plain.favourites is None and "priority_top_weight" not in m
    assert isinstance(fav, FavouriteStats)


def test_the_settings_it_refuses():
    for spec in ("dr", "MIA,USERPRIORITY"):  # a name that only contains it is not it
        with pytest.raises(PatrolError, match="needs 'priority' among the attackers"):
            TrainConfig(attacker=spec, priority_temperature=5.0).validate()
    for bad in (-1.0, float("inf"), float("nan")):
        with pytest.raises(PatrolError, match="must be a number >= 0"):
            TrainConfig(attacker="MIA,priority", priority_temperature=bad).validate()
    with pytest.raises(PatrolError, match="one instance"):
        TrainConfig(attacker="MIA,priority", priority_temperature=5.0, instances="8:0-3").validate()
    TrainConfig(attacker="MIA,priority", priority_temperature=5.0).validate()
    TrainConfig(attacker="dr+priority", priority_temperature=5.0).validate()


def test_each_game_reports_its_favourite_only_against_priority():
    inst = generate_instance(6, seed=1)
    params = make_params(inst, {"MIA": 1, "priority": 1}, models=SEVEN)
    _, state = jit_resets(jax.random.split(jax.random.key(1), 200), params)
    fav = np.asarray(favourite_of(state, params))
    against = np.asarray(state.attacker) == SEVEN.index("priority")
    assert 0 < against.sum() < 200
    assert np.all(fav[~against] == -1)
    np.testing.assert_array_equal(fav[against], np.asarray(state.theta[against, THETA_SIZE]))
    assert np.all((fav[against] >= 0) & (fav[against] < 6))
    # a game without priority among its models reports none
    plain = make_params(inst, "MIA")
    _, s2 = jit_resets(jax.random.split(jax.random.key(1), 5), plain)
    assert np.all(np.asarray(favourite_of(s2, plain)) == -1)


def test_a_checkpoint_written_before_the_curriculum_loads(tmp_path):
    # a learner's statistics as an earlier release saved them: no favourites field
    stats = ModelStats.create(3)
    old = {"model_stats": serialization.to_state_dict(stats), "updates": np.int32(7)}
    del old["model_stats"]["favourites"]
    (tmp_path / "old.msgpack").write_bytes(serialization.msgpack_serialize(old))
    loaded = load_tree(tmp_path / "old.msgpack", {"model_stats": stats, "updates": np.int32(0)})
    assert loaded["model_stats"].favourites is None and int(loaded["updates"]) == 7
    # a field that is not None in the template is still required
    with pytest.raises(PatrolError, match="not a checkpoint of this run"):
        load_tree(tmp_path / "old.msgpack", {"model_stats": stats, "updates": 0, "more": 1})


@pytest.mark.slow
def test_a_tiny_training_logs_resumes_and_repeats_itself(tmp_path):
    cfg = TrainConfig(attacker="MIA,priority", priority_temperature=5.0, **{**TINY, "horizon": 30})
    inst = generate_instance(5, 2)
    train_run(cfg, inst, tmp_path / "full", show_progress=False)
    full = _rows(tmp_path / "full")
    assert all(k in full[0] for k in FAVOURITES)
    top = [float(r["priority_top_weight"]) for r in full]
    assert top[0] == pytest.approx(1 / 5) and all(1 / 5 - 1e-6 <= t <= 1 for t in top)
    assert max(top) > 1 / 5 + 1e-3  # the favourites' weights moved
    assert np.isfinite(float(full[-1]["priority_worst_first_catch"]))  # games were counted
    train_run(cfg, inst, tmp_path / "split", show_progress=False, stop_after_steps=512)
    train_run(None, None, tmp_path / "split", resume=True, show_progress=False)
    assert _rows(tmp_path / "split") == full  # the favourites' statistics were checkpointed
