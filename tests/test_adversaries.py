"""Learned attackers: decision points and rewards on a hand-made game, the game's own learned
slot against the driver, the attacker's trainer, and `patrolrl exploit`."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support import triangle

from patrolrl.adversaries import AttackerConfig, AttackerGame, train_attacker
from patrolrl.adversaries.learned import (
    LearnedAttacker,
    attacker_logits,
    load_attacker,
    sight_mask,
    with_learned_attackers,
)
from patrolrl.cli.main import main
from patrolrl.errors import PatrolError
from patrolrl.experiments.rollout import make_episode_runner
from patrolrl.game import make_params
from patrolrl.game.attackers import argmax_allowed, attacker_index, attacker_names
from patrolrl.instances import generate_instance
from patrolrl.patrollers import max_idleness_patroller
from patrolrl.patrollers.base import stateless_apply


def cycle(key, obs, state, params):
    """A deterministic patroller: 0 -> 1 -> 2 -> 0 ..."""
    return ((state.pos + 1) % 3).astype(jnp.int32)


def game_for(inst, **options):
    return AttackerGame.create(make_params(inst, "dr", **options), stateless_apply(cycle))


def test_reset_stops_at_the_first_decision():
    game = game_for(triangle())  # moves take 10, the deadline is 5
    obs, allowed, carry = jax.jit(game.reset)(jax.random.key(0))
    s = carry.state
    assert int(s.n) == 1 and float(s.t) == 10.0 and int(s.target) == -1
    assert float(s.t) >= float(s.deadline)
    assert not bool(allowed[s.pos]) and int(allowed.sum()) == 2
    assert obs.shape == (game.observation_size,)
    assert float(obs[0]) == pytest.approx(10.0 - 5.0)  # how long the attacker has waited
    assert int(jnp.argmax(obs[1:4])) == int(s.pos)  # the patroller's vertex, one-hot


@pytest.mark.slow
@pytest.mark.parametrize("ahead", [1, 2])
def test_a_caught_attack_costs_one_capture_and_asks_again(ahead):
    game = game_for(triangle())  # attacks take 30: the cycle catches every one
    _, _, carry = game.reset(jax.random.key(1))
    n0, pos = int(carry.state.n), int(carry.state.pos)
    target = (pos + ahead) % 3
    _, _, carry, reward, ended = jax.jit(game.step)(jax.random.key(2), carry, target)
    assert float(reward) == -5.0
    assert int(carry.captures) == 1 and not bool(ended.done)
    # caught after `ahead` moves; the re-spawn deadline (5) then passes at the next move
    assert int(carry.state.n) - n0 == ahead + 1
    assert int(carry.state.target) == -1 and float(carry.state.t) >= float(carry.state.deadline)


def test_an_attack_that_succeeds_ends_the_game_unpunished():
    game = game_for(triangle(attack_times=(5.0, 5.0, 5.0)))  # shorter than any move
    _, _, carry = game.reset(jax.random.key(3))
    target = (int(carry.state.pos) + 1) % 3
    _, _, carry, reward, ended = game.step(jax.random.key(4), carry, target)
    assert float(reward) == 0.0
    assert bool(ended.done) and bool(ended.failed) and int(ended.captures) == 0


def test_the_failure_penalty_is_the_attackers_reward():
    inst = triangle(attack_times=(5.0, 5.0, 5.0))
    game = game_for(inst, failure_penalty=3.0)
    _, _, carry = game.reset(jax.random.key(3))
    _, _, _, reward, _ = game.step(jax.random.key(4), carry, (int(carry.state.pos) + 1) % 3)
    assert float(reward) == 3.0


@pytest.mark.slow
def test_truncation_is_not_a_failure():
    game = game_for(triangle(), horizon=4)
    _, _, carry = game.reset(jax.random.key(5))
    ended = None
    for i in range(4):
        _, _, carry, _, ended = game.step(
            jax.random.key(10 + i), carry, (int(carry.state.pos) + 1) % 3
        )
        if bool(ended.done):
            break
    assert bool(ended.done) and not bool(ended.failed) and int(carry.state.n) == 4


def test_autoreset_starts_a_fresh_game_at_its_first_decision():
    game = game_for(triangle(attack_times=(5.0, 5.0, 5.0)))
    _, _, carry = game.reset(jax.random.key(6))
    _, allowed, carry, _, ended = jax.jit(game.step_autoreset)(jax.random.key(7), carry, 0)
    assert bool(ended.done)
    assert int(carry.state.n) == 1 and not bool(carry.done) and int(carry.captures) == 0
    assert int(carry.state.target) == -1 and int(allowed.sum()) == 2


def _mia_policy(policy, obs, allowed):
    """Logits that put all the mass on MIA's pick, read from the attacker's observation."""
    k = allowed.shape[-1]
    idle = obs[1 + k : 1 + 2 * k]
    best, _ = argmax_allowed(idle, allowed)
    return jnp.where(jnp.arange(k) == best, 0.0, -1e9)


@pytest.mark.slow
def test_a_learned_slot_plays_the_same_game_as_the_model_it_imitates():
    inst = generate_instance(8, 3)
    params = make_params(inst, "dr")
    fake = LearnedAttacker("MIA-as-policy", _mia_policy, {"w": jnp.zeros(1)}, 8, {})
    learned = with_learned_attackers(params, [fake])
    assert learned.attacker_weights.shape == (len(attacker_names()) + 1,)
    init, advance = make_episode_runner(stateless_apply(max_idleness_patroller), 64, 64)
    key = jax.random.key(11)
    results = []
    for idx, p in ((attacker_index("MIA"), params), (len(attacker_names()), learned)):
        carry = init(key, idx, p)
        for _ in range(20):
            carry = advance(carry, p, None)
        assert bool(carry.done.all())
        results.append(np.asarray(carry.returns))
    np.testing.assert_array_equal(results[0], results[1])
    assert results[0].sum() > 0


@pytest.mark.slow
def test_a_learned_slot_without_a_policy_never_attacks_by_itself():
    params = make_params(triangle(attack_times=(5.0, 5.0, 5.0)), "dr", horizon=50)
    init, advance = make_episode_runner(stateless_apply(cycle), 16, 64)
    carry = advance(init(jax.random.key(0), len(attacker_names()), params), params, None)
    assert bool(carry.done.all()) and np.all(np.asarray(carry.lengths) == 50)  # all truncated


def test_sight_masks():
    k = 4
    assert sight_mask(k, "all").sum() == 1 + 7 * k
    static = sight_mask(k, "static")
    assert static[0] == 1 and static[1 : 1 + 3 * k].sum() == 0 and static[1 + 3 * k :].all()
    with pytest.raises(PatrolError, match="attacker-sees"):
        sight_mask(k, "x-ray")


@pytest.mark.slow
def test_training_writes_a_loadable_attacker_and_resumes(tmp_path):
    inst = generate_instance(5, 0)
    game = AttackerGame.create(make_params(inst, "dr"), stateless_apply(max_idleness_patroller))
    cfg = AttackerConfig(total_steps=4 * 256, num_envs=32, num_steps=8, checkpoint_every=2)
    status = train_attacker(cfg, game, tmp_path / "a", show_progress=False)
    assert status["finished"] and status["steps"] == 4 * 256
    att = load_attacker(tmp_path / "a")
    assert att.policy is attacker_logits(5, cfg.hidden, cfg.activation, cfg.obs_clip, False)
    rows = (tmp_path / "a" / "metrics.csv").read_text().splitlines()
    assert len(rows) == 1 + 4
    # a finished training is not run again
    again = train_attacker(cfg, game, tmp_path / "a", show_progress=False)
    assert again["wall_time"] == status["wall_time"]
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "checkpoint.msgpack").write_bytes(b"x")
    with pytest.raises(PatrolError, match="resume"):
        train_attacker(cfg, game, tmp_path / "b", show_progress=False)


@pytest.mark.slow
def test_exploit_cli_json_keys_and_resume(tmp_path, capsys):
    out = tmp_path / "ex"
    args = ["exploit", "mip", "--vertices", "5", "--steps", "2048", "--episodes", "40"]
    assert main([*args, "--out", str(out), "--json", "--no-progress", "--watchdog", "0"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert list(summary) == [
        "patroller",
        "best_response_return",
        "best_response_stderr",
        "worst_model",
        "worst_model_return",
        "episodes",
    ]
    assert summary["patroller"] == "MI-P" and summary["episodes"] == 40
    assert summary["worst_model"] in attacker_names()
    doc = json.loads((out / "exploit.json").read_text())
    assert len(doc["cells"]) == 1 + len(attacker_names())
    # run again without --resume: refused; with it: read back, nothing trained
    assert main([*args, "--out", str(out), "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--out", str(out), "--json", "--resume", "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out) == summary


def test_exploit_cli_bad_options(tmp_path, capsys):
    base = ["exploit", "mip", "--vertices", "5", "--out", str(tmp_path / "x")]
    assert main([*base, "--attacker-sees", "x-ray"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--attacker-sees" in err[0]
    assert main([*base, "--steps", "0"]) == 2
    assert "--steps" in capsys.readouterr().err


def test_sure_wins_on_a_hand_made_instance():
    # moves take 10; vertex 2's attack takes 5 (uncatchable from anywhere else), the others 30
    inst = triangle(attack_times=(30.0, 30.0, 5.0))
    wins = inst.sure_wins
    np.testing.assert_array_equal(wins, [[False, False, True], [False, False, True], [False] * 3])
    assert inst.watched_value == pytest.approx(2 / 3)
    assert inst.summary()["sure_win_vertices"] == pytest.approx(2 / 3)


@pytest.mark.slow
def test_a_watching_attacker_wins_every_game_where_it_has_a_sure_win_everywhere():
    inst = generate_instance(10, 0)
    assert inst.watched_value == 1.0
    params = make_params(inst, "dr")
    game = AttackerGame.create(params, stateless_apply(max_idleness_patroller))
    wins = jnp.asarray(inst.sure_wins)
    n = 256
    _, _, carry = jax.jit(jax.vmap(game.reset))(jax.random.split(jax.random.key(0), n))
    target = jnp.argmax(wins[carry.state.pos], axis=1)  # a sure win from where it stands
    _, _, carry, reward, ended = jax.jit(jax.vmap(game.step))(
        jax.random.split(jax.random.key(1), n), carry, target
    )
    assert bool(ended.failed.all()) and float(jnp.abs(reward).sum()) == 0.0


@pytest.mark.slow
def test_best_response_column_reads_a_row_back_and_retrains_a_changed_policy(tmp_path):
    from patrolrl.experiments.exploit import DIGEST, best_response_column

    game = {"MI-P": (max_idleness_patroller, make_params(generate_instance(4, 0), "dr"))}
    cfg = AttackerConfig(total_steps=256, num_envs=32, num_steps=8)
    kwargs = dict(episodes=10, show_progress=False)
    first = best_response_column(game, tmp_path, cfg, digests={"MI-P": "a"}, **kwargs)
    assert (tmp_path / "MI-P" / DIGEST).read_text().strip() == "a"
    done = tmp_path / "MI-P" / "exploit.json"
    doc = json.loads(done.read_text())
    doc["best_response_return"] = -1.0  # a marker: read back while the policy is the same
    done.write_text(json.dumps(doc))
    again = best_response_column(game, tmp_path, cfg, digests={"MI-P": "a"}, **kwargs)
    assert again["MI-P"]["best_response_return"] == -1.0
    # Another policy: the row is trained afresh, and the marker is gone.
    other = best_response_column(game, tmp_path, cfg, digests={"MI-P": "b"}, **kwargs)
    assert other["MI-P"] == first["MI-P"]  # the same patroller and seed: the same result
    assert (tmp_path / "MI-P" / DIGEST).read_text().strip() == "b"
