"""The PPO trainer: GAE, the clipped objective, normalization, checkpoints, runs and resume."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from patrolrl.errors import PatrolError
from patrolrl.instances import generate_instance
from patrolrl.training.checkpoint import load_tree, save_tree
from patrolrl.training.config import TrainConfig
from patrolrl.training.config_files import resolve_config
from patrolrl.training.curriculum import DRSetting, ModelStats, sampling_weights
from patrolrl.training.factories import env_params_for
from patrolrl.training.gae import compute_gae
from patrolrl.training.normalization import RewardScaler, RunningStats
from patrolrl.training.ppo import clipped_surrogate, make_learner, value_loss
from patrolrl.training.run import read_run, train_run

TINY = dict(
    num_envs=8,
    num_steps=16,
    num_minibatches=2,
    update_epochs=2,
    total_steps=1024,
    checkpoint_every_steps=256,
    horizon=50,
)


def test_gae_bootstraps_truncation_and_cuts_termination():
    # Step 0 ordinary, step 1 truncated (final obs valued 9), step 2 terminated.
    r = jnp.array([1.0, 2.0, 3.0])
    v = jnp.array([0.5, 0.6, 0.7])
    nv = jnp.array([0.6, 9.0, 0.8])
    term = jnp.array([False, False, True])
    done = jnp.array([False, True, True])
    adv, ret = compute_gae(r, v, nv, term, done, gamma=0.9, lam=0.8)
    # d0 = 1 + .9*.6 - .5 = 1.04; d1 = 2 + .9*9 - .6 = 9.5; d2 = 3 - .7 = 2.3
    # A2 = 2.3; A1 = 9.5 (the game ended there); A0 = 1.04 + .72 * 9.5 = 7.88
    np.testing.assert_allclose(adv, [7.88, 9.5, 2.3], rtol=1e-6)
    np.testing.assert_allclose(ret, [8.38, 10.1, 3.0], rtol=1e-6)
    # Treating the truncation as a termination would have lost the bootstrap.
    adv_wrong, _ = compute_gae(r, v, nv, done, done, gamma=0.9, lam=0.8)
    assert float(adv_wrong[1]) == pytest.approx(1.4)


def test_gae_batched_over_games():
    r = jnp.ones((4, 2))
    z = jnp.zeros((4, 2), bool)
    adv, _ = compute_gae(r, jnp.zeros((4, 2)), jnp.zeros((4, 2)), z, z, gamma=1.0, lam=1.0)
    np.testing.assert_allclose(adv[:, 0], [4, 3, 2, 1])


def test_clipped_surrogate_and_value_loss():
    ratio = jnp.array([0.5, 1.5, 1.0, 1.5])
    adv = jnp.array([1.0, -1.0, 2.0, 1.0])
    # terms: min(.5, .8) = .5; min(-1.5, -1.2) = -1.5; 2; min(1.5, 1.2) = 1.2
    assert float(clipped_surrogate(ratio, adv, 0.2)) == pytest.approx(-(0.5 - 1.5 + 2 + 1.2) / 4)
    v, old, target = jnp.array([2.0]), jnp.array([1.0]), jnp.array([3.0])
    assert float(value_loss(v, old, target, 0.2, clip=False)) == pytest.approx(0.5)
    # clipped value 1.2: error max(1, 3.24) = 3.24
    assert float(value_loss(v, old, target, 0.2, clip=True)) == pytest.approx(0.5 * 3.24)


def test_running_stats_match_numpy():
    rng = np.random.default_rng(0)
    a, b = rng.normal(3, 2, (500, 3)), rng.normal(-1, 0.5, (300, 3))
    s = RunningStats.create((3,)).update(jnp.asarray(a)).update(jnp.asarray(b))
    both = np.concatenate([a, b])
    np.testing.assert_allclose(s.mean, both.mean(0), rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(s.var, both.var(0), rtol=1e-3)
    x = s.normalize(jnp.asarray(both))
    np.testing.assert_allclose(np.asarray(x).mean(0), 0, atol=1e-3)


def test_reward_scaler_tracks_discounted_returns():
    rewards = jnp.ones((3, 1))
    dones = jnp.array([[False], [False], [True]])
    sc = RewardScaler.create(1).update(rewards, dones, gamma=0.5)
    # returns seen: 1, 1.5, 1.75; then reset to 0 after the done
    assert float(sc.returns[0]) == 0.0
    assert float(sc.stats.mean) == pytest.approx(np.mean([1, 1.5, 1.75]), rel=1e-3)


def test_sampling_weights_balance_steps():
    dr = DRSetting.from_config(
        TrainConfig(attacker="MIA,MVA", dr_mode="balanced", adaptive_floor=0.0)
    )
    stats = ModelStats(
        jnp.zeros(6),
        jnp.array([10.0, 0, 0, 0, 1000.0, 0]),
        jnp.array([True, False, False, False, True, False]),
        jnp.zeros(6),
        jnp.zeros(6),
    )
    w = np.asarray(sampling_weights(dr, stats))
    # Games against MVA are 100 times longer, so they are drawn 100 times less often.
    assert w[0] / w[4] == pytest.approx(100.0) and w.sum() == pytest.approx(1.0)
    assert np.all(w[[1, 2, 3, 5]] == 0)
    uniform = DRSetting.from_config(TrainConfig(attacker="MIA,MVA", dr_mode="uniform"))
    np.testing.assert_allclose(sampling_weights(uniform, stats), [0.5, 0, 0, 0, 0.5, 0])
    adaptive = DRSetting.from_config(
        TrainConfig(attacker="MIA,MVA", dr_mode="adaptive", adaptive_floor=0.0)
    )
    stats2 = stats.replace(returns=jnp.array([1.0, 0, 0, 0, 400.0, 0]))
    wa = np.asarray(sampling_weights(adaptive, stats2))
    assert wa[0] / wa[4] > 100.0  # tilted further towards the weak model


def test_catch_weights_follow_the_first_catch_share():
    # Equal game lengths; MIA's first attack is caught in 90% of its games, MVA's in 20%:
    # MVA is drawn exp(3 * 0.7) times as often, whatever the returns say.
    stats = ModelStats.create(6).replace(
        returns=jnp.array([50.0, 0, 0, 0, 400.0, 0]),
        lengths=jnp.array([10.0, 0, 0, 0, 10.0, 0]),
        seen=jnp.array([True, False, False, False, True, False]),
        first_catch=jnp.array([0.9, 0, 0, 0, 0.2, 0]),
    )
    cfg = TrainConfig(
        attacker="MIA,MVA", dr_mode="catch", adaptive_temperature=3.0, adaptive_floor=0.0
    )
    w = np.asarray(sampling_weights(DRSetting.from_config(cfg), stats))
    assert w[4] / w[0] == pytest.approx(np.exp(3 * 0.7), rel=1e-5)
    assert w.sum() == pytest.approx(1.0) and np.all(w[[1, 2, 3, 5]] == 0)
    # The share is a moving average of the finished games' (a capture in the game or not).
    from patrolrl.training.curriculum import EMA, model_statistics

    traj = {
        "attacker": jnp.array([[0, 4, 4]]),
        "done": jnp.array([[True, True, True]]),
        "ep_return": jnp.array([[5.0, 0.0, 5.0]]),
        "ep_length": jnp.array([[3, 3, 3]]),
        "ep_captures": jnp.array([[1, 0, 2]]),
    }
    new, _ = model_statistics(stats, traj, 6)
    expect = [(1 - EMA) * 0.9 + EMA * 1.0, (1 - EMA) * 0.2 + EMA * 0.5]
    np.testing.assert_allclose(np.asarray(new.first_catch)[[0, 4]], expect, rtol=1e-6)
    fresh, _ = model_statistics(ModelStats.create(6), traj, 6)  # the first value as it is
    np.testing.assert_allclose(np.asarray(fresh.first_catch)[[0, 4]], [1.0, 0.5])


def test_the_progress_line_names_the_model_whose_first_attack_is_caught_least():
    from patrolrl.training.logger import lowest_first_catch

    row = {"first_catch/MIA": 0.9, "first_catch/MVA": 0.22, "first_catch/PA": float("nan")}
    assert lowest_first_catch(row, ["MIA", "MVA", "PA"]) == "  first catch 0.22 (MVA, the lowest)"
    # PA finished no game in this update: not counted; alone, or none finished: nothing.
    assert lowest_first_catch(row, ["MIA", "PA"]) == "  first catch 0.90 (MIA, the lowest)"
    assert lowest_first_catch(row, ["MVA"]) == "" and lowest_first_catch(row, ["PA", "X"]) == ""


def test_regret_weights_follow_the_normalized_return():
    # Equal game lengths; MIA returns 50 of a reference 250 (0.2), MVA 400 of 500 (0.8).
    stats = ModelStats(
        jnp.array([50.0, 0, 0, 0, 400.0, 0]),
        jnp.array([10.0, 0, 0, 0, 10.0, 0]),
        jnp.array([True, False, False, False, True, False]),
        jnp.array([60.0, 0, 0, 0, 800.0, 0]),
        jnp.zeros(6),
    )
    ref = (250.0, 1.0, 1.0, 1.0, 500.0, 1.0)
    cfg = TrainConfig(
        attacker="MIA,MVA", dr_mode="regret", adaptive_temperature=2.0, adaptive_floor=0.0
    )
    w = np.asarray(sampling_weights(DRSetting.from_config(cfg.replace(dr_reference=ref)), stats))
    # exp(-2 * (0.2 - 0.2)) : exp(-2 * (0.8 - 0.2)) for MIA : MVA.
    assert w[0] / w[4] == pytest.approx(np.exp(1.2), rel=1e-5)
    assert w.sum() == pytest.approx(1.0) and np.all(w[[1, 2, 3, 5]] == 0)
    # Without a reference, the running best: 50 / 60 against 400 / 800.
    w2 = np.asarray(sampling_weights(DRSetting.from_config(cfg), stats))
    assert w2[0] / w2[4] == pytest.approx(np.exp(-2 * (50 / 60 - 0.5)), rel=1e-5)
    # The floor mixes in the base weights.
    floored = DRSetting.from_config(cfg.replace(dr_reference=ref, adaptive_floor=0.5))
    w3 = np.asarray(sampling_weights(floored, stats))
    np.testing.assert_allclose(w3, 0.5 * w + 0.5 * np.array([0.5, 0, 0, 0, 0.5, 0]), rtol=1e-6)
    with pytest.raises(PatrolError, match="dr_reference"):
        cfg.replace(dr_reference=(1.0, 2.0)).validate()


@pytest.mark.slow
def test_checkpoint_round_trip(tmp_path):
    cfg = TrainConfig(attacker="dr", **TINY)
    params = env_params_for(cfg, generate_instance(5, 0))
    init, update = make_learner(cfg, params)
    dr = DRSetting.from_config(cfg)
    learner, _ = jax.jit(update)(jax.jit(init)(jax.random.key(1), dr), dr)
    save_tree(tmp_path / "c.msgpack", learner)
    back = load_tree(tmp_path / "c.msgpack", jax.jit(init)(jax.random.key(2), dr))
    for a, b in zip(jax.tree.leaves(learner), jax.tree.leaves(back), strict=True):
        if jax.dtypes.issubdtype(a.dtype, jax.dtypes.prng_key):
            a, b = jax.random.key_data(a), jax.random.key_data(b)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    (tmp_path / "bad.msgpack").write_bytes(b"garbage")
    with pytest.raises(PatrolError, match="not a checkpoint"):
        load_tree(tmp_path / "bad.msgpack", learner)
    # A checkpoint written before the learner kept each model's first-catch share resumes
    # with the share as a fresh run's, and the rest as it was.
    stats = learner.model_stats.replace(first_catch=jnp.full(6, 0.5))
    before = learner.replace(model_stats=stats.replace(first_catch=None))
    save_tree(tmp_path / "old.msgpack", before)
    old = load_tree(tmp_path / "old.msgpack", learner.replace(model_stats=stats))
    np.testing.assert_array_equal(old.model_stats.first_catch, stats.first_catch)
    np.testing.assert_array_equal(old.model_stats.returns, learner.model_stats.returns)


def _rows(run_dir):
    with open(run_dir / "metrics.csv") as fh:
        return [
            {k: v for k, v in r.items() if k not in ("wall_time", "sps")}
            for r in csv.DictReader(fh)
        ]


@pytest.mark.slow
def test_smoke_run_resume_and_determinism(tmp_path):
    cfg = TrainConfig(attacker="dr", **TINY)
    inst = generate_instance(6, 1)
    full = train_run(cfg, inst, tmp_path / "full", show_progress=False)
    assert full.finished and full.env_steps == 1024
    rows = _rows(tmp_path / "full")
    assert len(rows) == 8 and all(np.isfinite(float(r["loss"])) for r in rows)
    assert (tmp_path / "full" / "policy.msgpack").exists()
    assert list((tmp_path / "full" / "checkpoints").glob("step_*.msgpack"))
    assert list((tmp_path / "full" / "tb").iterdir())
    # Same seed, same metrics.
    train_run(cfg, inst, tmp_path / "again", show_progress=False)
    assert _rows(tmp_path / "again") == rows
    # Stop half-way, then resume: the step count continues and the numbers are the same.
    part = train_run(cfg, inst, tmp_path / "split", show_progress=False, stop_after_steps=512)
    assert not part.finished and part.env_steps == 512
    rest = train_run(None, None, tmp_path / "split", resume=True, show_progress=False)
    assert rest.finished and rest.env_steps == 1024
    assert _rows(tmp_path / "split") == rows
    with pytest.raises(PatrolError, match="already holds a run"):
        train_run(cfg, inst, tmp_path / "full", show_progress=False)
    with pytest.raises(PatrolError, match="has finished"):
        train_run(None, None, tmp_path / "full", resume=True, show_progress=False)
    assert read_run(tmp_path / "full")[0] == cfg.with_models()  # the run names its models


@pytest.mark.slow
def test_learned_patroller_plays(tmp_path):
    from patrolrl.experiments.evaluate import evaluate
    from patrolrl.game import make_params
    from patrolrl.patrollers import get_patroller
    from patrolrl.patrollers.learned import load_policy

    cfg = TrainConfig(attacker="MVA", **TINY)
    inst = generate_instance(5, 2)
    train_run(cfg, inst, tmp_path / "run", show_progress=False)
    spec = get_patroller(tmp_path / "run")
    params = make_params(inst, "MVA", obs=spec.obs, horizon=50)
    cells = evaluate(spec.act, params, ["MVA", "PA"], episodes=20, show_progress=False)
    assert [c.attacker for c in cells] == ["MVA", "PA"]
    greedy = get_patroller(tmp_path / "run", greedy=True)
    g1 = evaluate(greedy.act, params, ["MVA"], episodes=20, seed=1, show_progress=False)
    assert g1 == evaluate(greedy.act, params, ["MVA"], episodes=20, seed=1, show_progress=False)
    import gymnasium as gym

    policy = load_policy(tmp_path / "run")
    paper = gym.make("patrolrl/Patrol-v0", instance=inst, attacker="MVA", horizon=50)
    with pytest.raises(PatrolError, match="make the env with obs=policy.obs"):
        policy(paper.reset(seed=0)[0])  # the paper's state: not the run's layout
    env = gym.make(
        "patrolrl/Patrol-v0",
        instance=inst,
        attacker="MVA",
        horizon=50,
        obs=policy.obs,
        backend="auto",
    )
    obs, _ = env.reset(seed=0)
    action = policy(obs)
    assert 0 <= action < inst.num_vertices
    env.step(action)


def test_config_presets_and_validation(tmp_path):
    paper = resolve_config("paper")
    assert (paper.clip_eps, paper.lr, paper.lr_schedule, paper.gamma, paper.num_envs) == (
        0.01,
        1e-4,
        "exponential",
        0.99,
        30,
    )
    assert resolve_config("default", {"lr": 1e-3}, lr=None).lr == 1e-3
    with pytest.raises(PatrolError, match="unknown setting 'lrr'"):
        resolve_config("default", {"lrr": 1})
    with pytest.raises(PatrolError, match="num_minibatches"):
        resolve_config("default", num_envs=3, num_steps=3, num_minibatches=2)
    with pytest.raises(PatrolError, match="--preset"):
        resolve_config("fast")
    assert TrainConfig.from_dict(TrainConfig().to_dict()) == TrainConfig()
    for bad in ({"team_sizes": "2,4"}, {"hidden": 200}, {"hidden": ["x"]}):  # not digit by digit
        with pytest.raises(PatrolError, match="must be a list of whole numbers"):
            TrainConfig.from_dict(bad)


def _wait_for_rows(metrics, rows: int, deadline: float) -> None:
    """Until ``metrics`` (a run's metrics.csv) holds more than ``rows`` lines, or the deadline."""
    while time.time() < deadline:
        if metrics.exists() and len(metrics.read_text().splitlines()) > rows:
            return
        time.sleep(0.5)


@pytest.mark.slow
def test_ctrl_c_saves_a_checkpoint_that_resumes(tmp_path):
    out = tmp_path / "run"
    small = tmp_path / "small.json"  # small updates without the belief block (most of a
    # compile): this checks the plumbing, not learning
    small.write_text('{"num_envs": 32, "num_steps": 32, "num_minibatches": 2, "belief": false}')
    cmd = [
        sys.executable,
        "-m",
        "patrolrl.cli.main",
        "train",
        "--vertices",
        "5",
        "--attacker",
        "MIA",
        "--steps",
        "20000000",
        "--config",
        str(small),
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    _wait_for_rows(out / "metrics.csv", 3, deadline)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    status = (out / "status.json").read_text()
    assert '"finished": false' in status
    assert (out / "checkpoint.msgpack").exists()
    steps_done = int(json.loads(status)["env_steps"])
    assert steps_done > 0 and os.path.getsize(out / "checkpoint.msgpack") > 1000
    more = train_run(
        None, None, out, resume=True, show_progress=False, stop_after_steps=steps_done + 1
    )
    assert more.env_steps > steps_done and not more.finished
    # SIGTERM (kill, a job scheduler) stops it the same way, with status 143.
    resumed = subprocess.Popen(
        [*cmd[:3], "train", "--resume", str(out), "--no-progress"],
        stderr=subprocess.PIPE,
        text=True,
    )
    rows = len((out / "metrics.csv").read_text().splitlines())
    _wait_for_rows(out / "metrics.csv", rows + 2, deadline + 120)
    resumed.send_signal(signal.SIGTERM)
    _, err = resumed.communicate(timeout=120)
    assert resumed.returncode == 143, err
    assert "--resume" in err and "Traceback" not in err
    assert int(json.loads((out / "status.json").read_text())["env_steps"]) > more.env_steps


def test_regret_reference_is_a_tables_specialist_diagonal(tmp_path):
    from patrolrl.training.config_files import reference_from_table

    table = tmp_path / "table1.csv"
    rows = ["patroller,MIA,AIA,MISA,SIA,MVA,PA"]
    for i, m in enumerate(["MIA", "AIA", "MISA", "SIA", "MVA", "PA"]):
        rows.append(f"PPO-{m}," + ",".join(str(10 * (i + 1) if j == i else 1) for j in range(6)))
    rows.append("MI-P,99,99,99,99,99,99")
    table.write_text("\n".join(rows) + "\n")
    assert reference_from_table(table) == (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
    table.write_text("\n".join(rows[:3]) + "\n")
    with pytest.raises(PatrolError, match="no positive PPO-MISA entry"):
        reference_from_table(table)


def test_a_run_folder_of_other_settings_is_refused_not_reused(tmp_path):
    from patrolrl.training.policy import check_same_run

    run = tmp_path / "run"
    run.mkdir()
    generate_instance(4, 0).save(run / "instance.json")
    cfg = TrainConfig(teachers=("/old/place/PPO-MIA",), log_every=1)
    (run / "config.json").write_text(json.dumps({"config": cfg.to_dict()}))
    check_same_run(tmp_path / "absent", cfg)  # nothing there yet: nothing to refuse
    # Bookkeeping and the teachers' parent folder (a copied results folder) do not count.
    check_same_run(run, cfg.replace(log_every=5, teachers=("/new/place/PPO-MIA",)))
    with pytest.raises(PatrolError, match=r"run: holds a run with seed=0, not 1; move it away"):
        check_same_run(run, cfg.replace(seed=1))
    with pytest.raises(PatrolError, match=r"holds a run with teachers=\['PPO-MIA'\], not \[\]"):
        check_same_run(run, cfg.replace(teachers=()))


def test_a_model_that_pays_nothing_keeps_its_small_advantages_under_a_floor():
    from patrolrl.training.curriculum import normalized_advantages

    # Model 0's games pay (advantages of +-1); model 1's pay nothing: the critic's errors.
    adv = jnp.array([1.0, -1.0, 1.0, -1.0, 0.001, -0.001])
    attacker = jnp.array([0, 0, 0, 0, 1, 1])

    def normalized(**settings):
        dr = DRSetting.from_config(TrainConfig(attacker="MIA,AIA", **settings))
        return np.asarray(normalized_advantages(adv, attacker, 2, dr))

    # Each model over its own steps: model 1's noise is blown up to model 0's scale.
    np.testing.assert_allclose(normalized(), [1, -1, 1, -1, 1, -1], rtol=1e-4)
    # With the floor, each model is divided by at least floor x the rollout's std.
    pooled = float(np.std(np.asarray(adv)))
    got = normalized(advantage_floor=1.0)
    np.testing.assert_allclose(got[:4], [1, -1, 1, -1], rtol=1e-6)  # its own std is larger
    np.testing.assert_allclose(got[4:], [0.001 / pooled, -0.001 / pooled], rtol=1e-4)
    # The floor only ever raises a divisor: 0 is the plain per-model normalization.
    assert np.array_equal(normalized(advantage_floor=0.0), normalized())
    with pytest.raises(PatrolError, match="advantage_floor"):
        TrainConfig(advantage_floor=-1.0).validate()


def test_a_signal_in_the_loop_is_noted_and_raised_again_after_it():
    """Ctrl-C or SIGTERM inside the training loop raises nothing there (an exception at an
    arbitrary point could leave the checkpoint's save waiting on a lock): it is noted, and
    raised again for the handler before once the loop is left; an ignored one stays ignored."""
    from patrolrl.training.loop import deferred_stop

    seen = []
    before = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(signum))
    ignored = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with deferred_stop() as got:
            os.kill(os.getpid(), signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGINT)  # ignored before: ignored in it too
            time.sleep(0.05)
            assert got == [signal.SIGTERM] and seen == []
        assert seen == [signal.SIGTERM]  # raised again, for the handler before
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, before)
        signal.signal(signal.SIGINT, ignored)
