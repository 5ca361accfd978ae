"""Attacker models are data of the game: a model registered after a policy was trained
changes nothing for that policy, and a cached program never plays a stale model."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import pytest
from support import jit_reset

from patrolrl.errors import PatrolError
from patrolrl.experiments.evaluate import evaluate
from patrolrl.game import (
    ObsConfig,
    argmax_allowed,
    attacker_names,
    attacker_set,
    make_params,
    register_attacker,
    unregister_attacker,
)
from patrolrl.game.attackers import SPEC_MODELS
from patrolrl.instances import generate_instance
from patrolrl.patrollers import get_patroller
from patrolrl.training.config import TrainConfig

ROOT = Path(__file__).resolve().parents[1]
# Committed runs: an MLP with the belief block, a GRU with it, and the shipped graph network.
TRAINED = {
    "mlp-belief": str(ROOT / "results/table1/runs/DR-PPO-belief"),
    "gru-belief": str(ROOT / "results/dr_variants/runs/gru-belief"),
    "pretrained": "pretrained",
}


def _least_value(view):
    return argmax_allowed(-view.values, view.allowed)


@pytest.fixture
def seventh():
    """A seventh model, registered for one test only."""
    register_attacker("LVA", "Least Value: the least valuable vertex")(_least_value)
    yield "LVA"
    unregister_attacker("LVA")


def _game(spec):
    # Short games (200 time units): the checks are bit-for-bit equality, whatever the length.
    return make_params(spec.instance, "dr", obs=spec.obs, horizon=200)


def _play(spec, episodes=16):
    params = _game(spec)
    cells = evaluate(spec, params, list(SPEC_MODELS), episodes, 0, show_progress=False)
    return params.observation_size, [c.mean_return for c in cells], [c.stderr for c in cells]


@pytest.mark.slow
@pytest.mark.parametrize("run", list(TRAINED))
def test_a_model_registered_after_training_changes_nothing_for_the_policy(run, seventh):
    spec = get_patroller(TRAINED[run])
    unregister_attacker(seventh)
    before = _play(spec)
    register_attacker(seventh)(_least_value)
    assert attacker_names()[-1] == seventh
    after = _play(spec)
    assert before == after  # the same length and the same returns, bit for bit
    assert max(before[1]) > 0  # of games that caught attacks, not only empty ones
    # The policy also plays the new model, its observation unchanged.
    params = _game(spec)
    assert params.num_models == 7 and len(params.known) == 6
    assert params.observation_size == before[0]
    (cell,) = evaluate(spec, params, [seventh], 16, 0, show_progress=False)
    assert cell.attacker == seventh and cell.episodes == 16


def test_the_belief_weighs_the_layouts_models_not_the_registry(seventh):
    inst = generate_instance(6, seed=0)
    six = ObsConfig(belief=True, known=SPEC_MODELS)
    params = make_params(inst, "dr", obs=six)
    assert params.models.names[-1] == seventh and len(params.known) == 6
    obs, state = jit_reset(jax.random.key(0), params)
    assert obs.shape == (params.observation_size,) == (1 + 6 + 6 + 6 + 6,)
    assert state.belief.log_evidence.shape == (6,)
    # Without a named set the belief weighs the game's models, all seven.
    seven = make_params(inst, "dr", obs=ObsConfig(belief=True))
    assert seven.observation_size == params.observation_size + 1


def test_a_run_records_its_models_and_old_runs_read_as_the_six(tmp_path, seventh):
    cfg = TrainConfig()
    assert cfg.models == () and cfg.with_models().models == (*SPEC_MODELS, seventh)
    assert TrainConfig.from_dict(cfg.with_models().to_dict()).models[-1] == seventh
    from patrolrl.training.policy import read_run

    saved, _ = read_run(ROOT / "results/table1/runs/DR-PPO-belief")  # saved without models
    assert saved.models == SPEC_MODELS


def test_registry_errors_are_one_line():
    with pytest.raises(PatrolError, match="unknown attacker 'NOPE'"):
        attacker_set(["MIA", "nope"])
    with pytest.raises(PatrolError, match="one of the six"):
        unregister_attacker("MIA")
    with pytest.raises(PatrolError, match="not registered"):
        unregister_attacker("LVA")


def test_an_attacker_sets_digest_follows_its_code(tmp_path):
    one, two = tmp_path / "one.py", tmp_path / "two.py"
    body = "def pick(view):\n    return view.pos, {}\n"
    one.write_text(body.format("True"))
    two.write_text(body.format("False"))
    fns = []
    for path in (one, two):
        scope: dict = {}
        exec(compile(path.read_text(), str(path), "exec"), scope)
        fns.append(scope["pick"])
    from patrolrl.game.attackers import AttackerSet

    a, b = (AttackerSet(("USR",), (f,), (None,)) for f in fns)
    assert repr(a) != repr(b) and a.digest != b.digest
    assert repr(a) == repr(AttackerSet(("USR",), (fns[0],), (None,)))


MODEL_FILE = """
import jax.numpy as jnp
from patrolrl.game import argmax_allowed, register_attacker

@register_attacker("USR", "a user's model")
def users_model(view):
    return argmax_allowed({score}, view.allowed)
"""

TRAIN = """
import sys
sys.path.insert(0, {folder!r})
import users_model  # registers USR
from patrolrl.cache import enable_compile_cache
from patrolrl.instances import generate_instance
from patrolrl.training.config import TrainConfig
from patrolrl.training.run import train_run

enable_compile_cache({cache!r})
cfg = TrainConfig(attacker="USR", belief=False, total_steps=2048, num_envs=32, num_steps=32)
train_run(cfg, generate_instance(5, seed=0), {out!r}, show_progress=False)
"""


def _returns(run: Path) -> list[str]:
    with (run / "metrics.csv").open() as fh:
        return [row["return/USR"] for row in csv.DictReader(fh)]


@pytest.mark.slow
def test_a_cached_program_trains_against_the_edited_model(tmp_path):
    """The same model name, its body edited between two processes with the cache on: the
    second trains against the new body, as it does with the cache off."""
    cache = tmp_path / "cache"
    env = dict(os.environ)
    env.pop("PATROLRL_NO_CACHE", None)
    env.pop("PATROLRL_NO_EXPORT", None)
    runs = {}
    for name, score in (("idle", "view.idle"), ("value", "-view.values"), ("again", "view.idle")):
        (tmp_path / "users_model.py").write_text(MODEL_FILE.format(score=score))
        out = tmp_path / name
        code = TRAIN.format(folder=str(tmp_path), cache=str(cache), out=str(out))
        done = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(code)],
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert done.returncode == 0, done.stderr[-2000:]
        runs[name] = _returns(out)
    assert runs["idle"] == runs["again"]  # the cache still serves the same model
    assert runs["idle"] != runs["value"]  # and never the stale one
    assert len(os.listdir(tmp_path / "cache-exported")) == 4  # one module for each body


@pytest.mark.slow
def test_an_evaluation_plays_the_model_it_was_given():
    """Evaluations of two bodies under one name, in one process: each plays its own."""
    inst = generate_instance(6, seed=0)
    spec = get_patroller("mip")
    means = []
    for score in (lambda v: v.idle, lambda v: -v.values):
        register_attacker("USR")(lambda view, s=score: argmax_allowed(s(view), view.allowed))
        try:
            params = make_params(inst, "USR", models=["USR"])
            (cell,) = evaluate(spec, params, ["USR"], 200, 0, show_progress=False)
        finally:
            unregister_attacker("USR")
        means.append(cell.mean_return)
    mia = make_params(inst, "MIA", models=["MIA"])  # model 0 too: the same draws
    idle = evaluate(spec, mia, ["MIA"], 200, 0, show_progress=False)[0]
    assert means[0] != means[1]
    assert means[0] == idle.mean_return  # the first body is MIA's rule
