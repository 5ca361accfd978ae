"""The optional observation blocks (SPEC section 4) and the belief block, on hand-made games."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from support import Game, jit_posterior, jit_reset, jit_step, line

from patrolrl.errors import PatrolError
from patrolrl.game import ObsConfig, make_params, observation
from patrolrl.game.attackers import attacker_names
from patrolrl.game.belief import belief_block, belief_posterior, hypothesis_names
from patrolrl.instances import generate_instance
from patrolrl.training.config import TrainConfig

BLOCKS = ObsConfig(last_capture=True, mean_idleness=True)
MODELS = attacker_names()


def test_last_capture_and_mean_idleness_blocks_by_hand():
    # 0 -10- 1, start at 0, deadline 5, MIA. Layout: [t, hist(2), idle(2), t - t_cap,
    # captures, one-hot(v_cap)(2), avg(2)].
    g = Game(line(attack_times=(10.0, 10.0)), "MIA", obs=BLOCKS)
    obs0 = np.asarray(observation(g.state, g.params))
    assert obs0.tolist() == [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    g.move(1)  # t=10: MIA attacks 0, end 20. idle [10, 0]; avg = [10, 0] / 2.
    obs1 = np.asarray(observation(g.state, g.params))
    assert obs1.tolist() == [10, 0, 1, 10, 0, 10, 0, 0, 0, 5, 0]
    reward, *_ = g.move(0)  # t=20: capture at 0. idle [0, 10]; avg += (idle - avg) / 3.
    assert reward == 5.0
    obs2 = np.asarray(observation(g.state, g.params))
    np.testing.assert_allclose(obs2, [20, 1, 0, 0, 10, 0, 1, 1, 0, 10 / 3, 10 / 3], rtol=1e-6)
    g.move(1)  # t=30: the block counts from the capture.
    obs3 = np.asarray(observation(g.state, g.params))
    assert obs3[5:9].tolist() == [10, 1, 1, 0]


def test_capture_count_is_capped():
    g = Game(line(attack_times=(10.0, 10.0)), "MIA", obs=ObsConfig(last_capture=True))
    g.move(1)
    g.move(0)
    g.state = g.state.replace(captures=g.state.captures + 99)
    assert float(observation(g.state, g.params)[6]) == 50.0


@pytest.mark.slow
def test_blocks_hold_nothing_hidden():
    # The same patroller trajectory against two models gives the same observation while no
    # capture has happened: the blocks do not reveal the model or the attack under way.
    inst = generate_instance(6, 2)
    cfg = ObsConfig(last_capture=True, mean_idleness=True, belief=True)
    obs = {}
    for model in ("MIA", "PA"):
        params = make_params(inst, model, obs=cfg)
        o, s = jit_reset(jax.random.key(0), params)
        o, s, r, *_ = jit_step(jax.random.key(1), s, (int(s.pos) + 1) % 6, params)
        assert float(r) == 0.0
        obs[model] = np.asarray(o)
    np.testing.assert_array_equal(obs["MIA"], obs["PA"])


def test_belief_after_a_capture_by_hand():
    # 0 -10- 1, values (1, 2), MISA's subset {1}, PA's preference (0.5, 0.5), deadline 5.
    # From 0 to 1 (t=10): MIA, AIA and SIA attack 0; MISA and MVA cannot (their vertex is
    # occupied); PA draws 0 with probability 0.5. Back at 0 (t=20): a capture.
    g = Game(line(attack_times=(10.0, 10.0)), "MIA", obs=ObsConfig(belief=True))
    g.move(1)
    post, threat = (np.asarray(x) for x in belief_posterior(g.state.belief, g.params))
    np.testing.assert_allclose(post, np.full(6, 1 / 6), rtol=1e-6)
    np.testing.assert_allclose(threat, [(1 + 1 + 1 + 0.5) / 6, 0.0], rtol=1e-6)
    reward, *_ = g.move(0)
    assert reward == 5.0
    post, threat = (np.asarray(x) for x in belief_posterior(g.state.belief, g.params))
    likelihood = dict(MIA=1, AIA=1, MISA=0, SIA=1, MVA=0, PA=0.5)
    expected = np.array([likelihood[m] for m in MODELS]) / 3.5
    np.testing.assert_allclose(post, expected, rtol=1e-5, atol=1e-12)
    assert threat.tolist() == [0.0, 0.0]  # every hypothesis waits again after the re-spawn


def test_a_switching_belief_mixes_the_prior_in_at_each_capture():
    # The game of the test above, with the odds 0.2 that the attacker redraws its rule as it
    # re-spawns: before the capture nothing differs; after it, 0.8 of the exact posterior
    # and 0.2 of the uniform prior.
    g = Game(line(attack_times=(10.0, 10.0)), "MIA", obs=ObsConfig(belief=True, belief_switch=0.2))
    g.move(1)
    post, threat = (np.asarray(x) for x in belief_posterior(g.state.belief, g.params))
    np.testing.assert_allclose(post, np.full(6, 1 / 6), rtol=1e-6)
    np.testing.assert_allclose(threat, [3.5 / 6, 0.0], rtol=1e-6)
    g.move(0)
    post = np.asarray(belief_posterior(g.state.belief, g.params)[0])
    likelihood = dict(MIA=1, AIA=1, MISA=0, SIA=1, MVA=0, PA=0.5)
    exact = np.array([likelihood[m] for m in MODELS]) / 3.5
    np.testing.assert_allclose(post, 0.8 * exact + 0.2 / 6, rtol=1e-5)


def test_hesitant_copies_of_the_models_by_hand():
    # The same game with a hesitant copy of each model (h = 0.5: at each chance it starts
    # with odds 1/2). At t=10 the copies of MIA, AIA and SIA attack 0 with half their mass
    # and PA's with a quarter; the block still has one entry per model (a model and its copy
    # summed) and the observation keeps its length.
    obs = ObsConfig(belief=True, belief_hesitation=0.5)
    g = Game(line(attack_times=(10.0, 10.0)), "MIA", obs=obs)
    assert hypothesis_names(g.params) == MODELS + [f"{m}~hesitant" for m in MODELS]
    plain = make_params(line(attack_times=(10.0, 10.0)), "MIA", obs=ObsConfig(belief=True))
    assert g.params.observation_size == plain.observation_size
    g.move(1)
    post, threat = (np.asarray(x) for x in belief_posterior(g.state.belief, g.params))
    np.testing.assert_allclose(post, np.full(12, 1 / 12), rtol=1e-6)
    np.testing.assert_allclose(threat, [(3.5 + 1.75) / 12, 0.0], rtol=1e-6)
    g.move(0)  # t=20: a capture at 0; each copy's likelihood is half its model's
    post, _ = (np.asarray(x) for x in belief_posterior(g.state.belief, g.params))
    likelihood = np.array([dict(MIA=1, AIA=1, MISA=0, SIA=1, MVA=0, PA=0.5)[m] for m in MODELS])
    np.testing.assert_allclose(post, np.concatenate([likelihood, likelihood / 2]) / 5.25, atol=1e-7)
    block = np.asarray(belief_block(g.state.belief, g.params)[0])
    np.testing.assert_allclose(block, likelihood / 3.5, rtol=1e-5, atol=1e-7)


def test_belief_switch_and_hesitation_refuse_odds_outside_their_range():
    with pytest.raises(PatrolError, match="belief_switch must be in"):
        ObsConfig(belief=True, belief_switch=1.5)
    with pytest.raises(PatrolError, match="belief_hesitation in"):
        TrainConfig(belief_hesitation=1.0).validate()
    with pytest.raises(PatrolError, match="need the belief block"):
        TrainConfig(belief=False, belief_switch=0.1).validate()


def _true_hypothesis_alive(state, params, model: int) -> bool:
    b = jax.device_get(state.belief)  # numpy: indexing it dispatches nothing
    d = np.asarray(params.deadlines)[: int(params.num_deadlines)]
    j = int(np.argmin(np.abs(float(b.spawn) + d - float(state.deadline))))
    if int(state.target) < 0:
        return float(b.wait[model, j]) > 0
    slots = np.asarray(b.mass[model, j, int(state.target)])
    ends = np.asarray(b.end[model, j, int(state.target)])
    return bool(np.any((slots > 0) & (ends == float(state.end))))


@pytest.mark.parametrize("model", MODELS)
def test_belief_never_rules_out_the_truth(model):
    # Whatever the patroller does, the true (model, deadline) hypothesis stays alive with the
    # true attack, and the true model keeps a positive posterior.
    inst = generate_instance(7, 3)
    params = make_params(inst, model, obs=ObsConfig(belief=True))
    m = MODELS.index(model)
    rng = np.random.default_rng(m)
    key = jax.random.key(m)
    captures = 0
    _, state = jit_reset(key, params)
    for i in range(600):
        u = rng.random()  # mostly the idlest vertex (to make captures), sometimes a stay
        idle = np.where(np.arange(7) == int(state.pos), -1.0, np.asarray(state.idleness))
        action = int(np.argmax(idle)) if u < 0.7 else int(rng.integers(7))
        key, sub = jax.random.split(key)
        _, state, reward, term, trunc, _ = jit_step(sub, state, action, params)
        if bool(term | trunc):
            key, sub = jax.random.split(key)
            _, state = jit_reset(sub, params)
            continue
        captures += int(float(reward) > 0)
        assert _true_hypothesis_alive(state, params, m), f"step {i}"
        post, _ = jit_posterior(state.belief, params)
        assert float(post[m]) > 1e-9, f"step {i}"
    assert captures >= 3  # the check saw captures, not only waiting


@pytest.mark.parametrize("mode", ["always", "after-first-capture"])
def test_oracle_model_block_by_hand(mode):
    # 0 -10- 1, MIA (model 0): the block is MIA's one-hot, before the first capture only
    # when shown "always".
    cfg = ObsConfig(include_history=False, include_idleness=False, oracle_model=mode)
    g = Game(line(attack_times=(10.0, 10.0)), "MIA", obs=cfg)
    a = len(MODELS)
    assert cfg.size(2, a) == 1 + a
    mia = [1.0] + [0.0] * (a - 1)
    before = np.asarray(observation(g.state, g.params))[1:].tolist()
    assert before == (mia if mode == "always" else [0.0] * a)
    g.move(1)
    reward, *_ = g.move(0)  # the capture
    assert reward == 5.0
    assert np.asarray(observation(g.state, g.params))[1:].tolist() == mia


@pytest.mark.slow
def test_oracle_runs_are_refused_outside_training(tmp_path, capsys):
    from patrolrl.cli.main import main
    from patrolrl.errors import PatrolError
    from patrolrl.gym_env import PatrolEnv

    run = tmp_path / "oracle"
    args = ["train", "--vertices", "5", "--attacker", "dr", "--steps", "2048", "--oracle-model"]
    tiny = ["--config", str(tmp_path / "tiny.json"), "--no-progress", "--watchdog", "0"]
    (tmp_path / "tiny.json").write_text(
        '{"num_envs": 32, "num_steps": 32, "num_minibatches": 2, "update_epochs": 1}'
    )
    assert main([*args, "after-first-capture", "--out", str(run), *tiny]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--patroller", str(run), "--episodes", "5"]) == 2
    assert "--oracle-model" in capsys.readouterr().err
    with pytest.raises(PatrolError, match="oracle_model"):
        PatrolEnv(obs={"oracle_model": "always"})
    assert main([*args, "sometimes", "--out", str(tmp_path / "x"), *tiny]) == 2
    assert "--oracle-model: unknown value 'sometimes'" in capsys.readouterr().err
