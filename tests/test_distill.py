"""Distillation from specialist teachers: the KL term, the choice of teacher, its weights."""

from __future__ import annotations

import csv
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from support import jit_observation, jit_resets
from test_training import TINY

from patrolrl.errors import PatrolError
from patrolrl.game import make_params
from patrolrl.game.attackers import attacker_index
from patrolrl.instances import generate_instance
from patrolrl.training.config import PAPER_SETTINGS, TrainConfig
from patrolrl.training.distill import distill_weight, kl_to_teacher, teacher_log_probs
from patrolrl.training.policy import load_teachers
from patrolrl.training.ppo import env_params_for
from patrolrl.training.run import train_run


@pytest.fixture(scope="module")
def specialists(tmp_path_factory):
    """Two tiny specialist runs (MIA, PA) on the paper's state, on the 6-vertex instance of
    seed 1."""
    root = tmp_path_factory.mktemp("teachers")
    inst = generate_instance(6, 1)
    for model in ("MIA", "PA"):
        cfg = TrainConfig(attacker=model, **PAPER_SETTINGS, **TINY)
        train_run(cfg, inst, root / f"PPO-{model}", show_progress=False)
    return root, inst


def test_kl_to_a_known_teacher():
    teacher = jnp.log(jnp.array([[0.5, 0.5, 0.0], [1.0, 0.0, 0.0]]))
    student = jnp.log(jnp.array([[0.25, 0.25, 0.5], [0.5, 0.25, 0.25]]))
    # KL = 0.5 log 2 + 0.5 log 2 = log 2; and 1 * log(1 / 0.5) = log 2.
    np.testing.assert_allclose(kl_to_teacher(teacher, student), [np.log(2), np.log(2)], rtol=1e-6)
    assert float(kl_to_teacher(teacher, teacher)[0]) == pytest.approx(0.0, abs=1e-7)


@pytest.mark.slow
def test_each_game_reads_its_own_models_teacher(specialists):
    root, inst = specialists
    cfg = TrainConfig(attacker="dr", last_capture=True, belief=True, **TINY)
    env_params = env_params_for(cfg, inst)
    teachers = load_teachers([root], inst, env_params)
    assert teachers.present.tolist() == [True, False, False, False, False, True]
    # Four games: MIA, PA, SIA (no teacher), MIA.
    models = jnp.array([attacker_index(m) for m in ("MIA", "PA", "SIA", "MIA")])
    keys = jax.random.split(jax.random.key(0), 4)
    _, state = jit_resets(keys, env_params)
    state = state.replace(attacker=models)
    logp, has = jax.jit(lambda s: teacher_log_probs(teachers, s, env_params))(state)
    assert has.tolist() == [True, True, False, True]
    game_of = jax.jit(lambda s, g: jax.tree.map(lambda x: x[g], s))
    for g, model in enumerate(("MIA", "PA")):
        p = teachers.policies[attacker_index(model)]
        # The teacher reads the paper's state, not the student's longer one.
        one = game_of(state, g)
        obs = jit_observation(one, env_params.replace(obs=p.env_params.obs))
        assert obs.shape[0] < env_params.observation_size
        expected = jax.jit(
            lambda o, p=p: jax.nn.log_softmax(p.logits(p.tree["params"], p.tree["obs_stats"], o))
        )(obs)
        np.testing.assert_allclose(logp[g], expected, rtol=1e-5, atol=1e-6)
    # After the first capture only (and never without a teacher).
    state = state.replace(captures=jnp.array([0, 2, 3, 1]))
    weight = jax.jit(distill_weight, static_argnums=0)
    w = weight("after-first-capture", state, has, env_params)
    assert w.tolist() == [0.0, 1.0, 0.0, 1.0]
    assert weight("always", state, has, env_params).tolist() == [1.0, 1.0, 0.0, 1.0]
    # At reset the belief is uniform over the six models.
    np.testing.assert_allclose(
        weight("belief", state, has, env_params), [1 / 6, 1 / 6, 0, 1 / 6], rtol=1e-5
    )


@pytest.mark.slow
def test_teachers_must_fit_the_student(specialists, tmp_path):
    root, inst = specialists
    other = generate_instance(6, 2)
    cfg = TrainConfig(attacker="dr", **TINY)
    with pytest.raises(PatrolError, match="not on the student's instance"):
        load_teachers([root], other, env_params_for(cfg, other))
    with pytest.raises(PatrolError, match="no such run directory"):
        load_teachers([tmp_path / "nothing"], inst, env_params_for(cfg, inst))
    dr = tmp_path / "dr"
    train_run(cfg, inst, dr, show_progress=False)
    with pytest.raises(PatrolError, match="single-model specialist"):
        load_teachers([dr], inst, env_params_for(cfg, inst))


@pytest.mark.slow
def test_a_teacher_with_a_belief_needs_the_students_belief_settings(specialists, tmp_path):
    """A teacher reads its belief block from the student's filter, so the filters must be
    alike."""
    _, inst = specialists
    teacher = tmp_path / "teachers" / "PPO-MIA"
    blocks = dict(last_capture=True, belief=True)
    train_run(TrainConfig(attacker="MIA", **blocks, **TINY), inst, teacher, show_progress=False)
    student = TrainConfig(attacker="dr", **blocks, **TINY)
    teachers = load_teachers([teacher.parent], inst, env_params_for(student, inst))
    assert teachers.present.tolist() == [True, False, False, False, False, False]
    for other, named in (
        (dict(belief=False), "give --belief"),
        (dict(belief_hesitation=0.3), "its belief_hesitation=0.0"),
        (dict(belief_mode="particles", particles=8), "its belief_mode='models'"),
        (dict(models=("MIA", "AIA")), "its models=MIA,AIA,MISA,SIA,MVA,PA"),
    ):
        params = env_params_for(student.replace(**other), inst)
        with pytest.raises(PatrolError, match=re.escape(named)):
            load_teachers([teacher.parent], inst, params)


@pytest.mark.slow
def test_a_distilled_run_trains_and_logs_the_term(specialists, tmp_path):
    root, inst = specialists
    cfg = TrainConfig(
        attacker="dr",
        teachers=(str(root),),
        distill_when="always",
        dr_mode="balanced",
        **dict(TINY, total_steps=2048),
    )
    result = train_run(cfg, inst, tmp_path / "student", show_progress=False)
    assert result.finished
    with (tmp_path / "student" / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    share = [float(r["distill_share"]) for r in rows]
    loss = [float(r["distill_loss"]) for r in rows]
    # Two of the six models have a teacher, so about a third of the steps distill.
    assert all(0 < s < 1 for s in share) and all(v > 0 for v in loss)
    assert "first_catch/MIA" in rows[0]


def test_distill_when_belief_needs_the_belief_block():
    with pytest.raises(PatrolError, match="needs the belief block"):
        TrainConfig(teachers=("x",), distill_when="belief", belief=False).validate()
    with pytest.raises(PatrolError, match="distill_when"):
        TrainConfig(distill_when="sometimes").validate()
    assert make_params(generate_instance(4, 0)).observation_size == 9


@pytest.mark.parametrize(
    "flags, belief, last_capture, dr_mode",
    [
        ([], True, True, "adaptive"),  # the recommended DR variant: --attacker dr's default
        (["--attacker", "dr", "--no-belief"], False, True, "adaptive"),
        (["--attacker", "dr", "--dr-mode", "uniform"], True, True, "uniform"),
        (["--attacker", "MIA"], True, True, "adaptive"),  # TrainConfig()'s, for any attacker
        (["--preset", "paper"], False, False, "uniform"),
    ],
)
def test_train_defaults_for_dr(tmp_path, capsys, monkeypatch, flags, belief, last_capture, dr_mode):
    from test_cli import run

    import patrolrl.training.run as run_module
    from patrolrl.training.run import RunResult

    seen = {}

    def fake_train_run(cfg, inst, out, **kw):  # the resolved config is what is checked
        seen["cfg"] = cfg
        return RunResult(out, 0, 0.0, True, {})

    monkeypatch.setattr(run_module, "train_run", fake_train_run)
    code, _, err = run(
        capsys,
        "train",
        "--vertices",
        "4",
        *flags,
        "--out",
        str(tmp_path / "run"),
        "--no-progress",
    )
    assert code == 0, err
    cfg = seen["cfg"]
    assert (cfg.belief, cfg.last_capture, cfg.dr_mode) == (belief, last_capture, dr_mode)
    if not flags:  # the command's defaults are TrainConfig's: the recommended DR patroller
        assert cfg == TrainConfig().replace(total_steps=cfg.total_steps)
        assert cfg.total_steps >= TrainConfig().total_steps == 24_000_000
