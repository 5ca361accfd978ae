"""The persistent compilation cache: a second process reuses the programs and writes the same
results (its speed is measured in benchmarks/startup.py, not here)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

TIMING = {"wall_time", "sps"}


def _train(out, cache, *extra, instance_seed=0):
    env = dict(os.environ, PATROLRL_CACHE_DIR=str(cache))
    env.pop("PATROLRL_NO_CACHE", None)
    env.pop("PATROLRL_NO_EXPORT", None)  # the suite's own cache leaves the modules out
    cmd = [sys.executable, "-m", "patrolrl.cli.main", *extra, "train", "--vertices", "5"]
    cmd += ["--instance-seed", str(instance_seed)]
    # without the belief block, whose filter is most of the default program's compile
    cmd += ["--steps", "4096", "--no-belief", "--out", str(out), "--no-progress"]
    subprocess.run(cmd, check=True, env=env, capture_output=True, timeout=600)
    with (out / "metrics.csv").open() as fh:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(fh)]


@pytest.mark.slow
def test_second_process_hits_the_cache_and_gives_the_same_results(tmp_path):
    cache = tmp_path / "cache"
    first = _train(tmp_path / "a", cache)
    entries = set(os.listdir(cache))
    assert entries  # the first process wrote compiled programs
    second = _train(tmp_path / "b", cache)
    assert set(os.listdir(cache)) == entries  # the second compiled nothing new
    assert first == second
    # --no-cache leaves the folder alone and changes nothing either.
    third = _train(tmp_path / "c", tmp_path / "unused", "--no-cache")
    assert not (tmp_path / "unused").exists() and third == first
    # The update was kept as an exported module beside the cache, and reused.
    kept = os.listdir(tmp_path / "cache-exported")
    assert len(kept) == 2 and sum(k.endswith(".bin") for k in kept) == 1
    assert not (tmp_path / "unused-exported").exists()
    # Another instance of the same size is data for the same programs: nothing new is
    # compiled or kept, and it trains on its own game.
    other = _train(tmp_path / "d", cache, instance_seed=1)
    assert set(os.listdir(cache)) == entries and os.listdir(tmp_path / "cache-exported") == kept
    assert other != first


def _toy_update(calls):
    import jax.numpy as jnp

    def update(state, data):
        calls.append(1)  # counts the traces
        new = {"w": state["w"] * data + 1.0, "n": state["n"] + 1}
        return new, {"loss": jnp.sum(new["w"] ** 2), "n": new["n"]}

    return update


def test_exported_update_is_the_same_program_and_is_not_traced_again(tmp_path, monkeypatch):
    monkeypatch.delenv("PATROLRL_NO_EXPORT", raising=False)
    import jax
    import jax.numpy as jnp
    import numpy as np

    from patrolrl.exported import cached_update, export_dir, forget_programs

    state = {"w": jnp.arange(3.0), "n": jnp.asarray(0)}
    before = jax.config.jax_compilation_cache_dir
    plain = jax.jit(_toy_update([]))(state, jnp.asarray(2.0))
    try:
        jax.config.update("jax_compilation_cache_dir", str(tmp_path / "jax"))
        calls: list[int] = []
        first = cached_update(_toy_update(calls), "toy", {"a": 1})
        out = first(state, jnp.asarray(2.0))
        assert len(calls) == 1 and len(os.listdir(tmp_path / "jax-exported")) == 2
        for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(plain), strict=True):
            assert np.array_equal(a, b)
        again: list[int] = []
        same = cached_update(_toy_update(again), "toy", {"a": 1})
        same(state, jnp.asarray(2.0))  # in this process: the first one's program
        assert again == [] and len(os.listdir(tmp_path / "jax-exported")) == 2
        forget_programs()  # a new process: the module is read back, nothing traced
        second = cached_update(_toy_update(again), "toy", {"a": 1})
        out2 = second(state, jnp.asarray(2.0))
        assert again == [] and set(out2[1]) == {"loss", "n"}
        for a, b in zip(jax.tree.leaves(out2), jax.tree.leaves(plain), strict=True):
            assert np.array_equal(a, b)
        other = cached_update(_toy_update(again), "toy", {"a": 2})  # other settings
        other(state, jnp.asarray(2.0))
        assert again == [1] and len(os.listdir(tmp_path / "jax-exported")) == 4
        jax.config.update("jax_compilation_cache_dir", None)  # the cache off: a plain jit
        assert export_dir() is None
        cached_update(_toy_update(again), "toy", {"a": 1})(state, jnp.asarray(2.0))
        assert again == [1, 1] and len(os.listdir(tmp_path / "jax-exported")) == 4
        jax.config.update("jax_compilation_cache_dir", str(tmp_path / "jax"))
        monkeypatch.setenv("PATROLRL_NO_EXPORT", "1")  # the cache on, the modules off
        assert export_dir() is None
    finally:
        jax.config.update("jax_compilation_cache_dir", before)


def test_a_first_state_from_init_runs_the_program_the_later_updates_run(tmp_path, monkeypatch):
    """A first state is weakly typed and uncommitted where it comes from a jitted ``init``
    (Flax's ``TrainState.create`` counts from a Python 0); the updates after it return strong,
    committed leaves. All of them run one compiled program."""
    monkeypatch.delenv("PATROLRL_NO_EXPORT", raising=False)
    import jax
    import jax.numpy as jnp

    from patrolrl import exported

    state = jax.jit(lambda: {"w": jnp.arange(3.0), "n": 0})()
    assert state["n"].weak_type and not state["n"].committed
    before = jax.config.jax_compilation_cache_dir
    try:
        jax.config.update("jax_compilation_cache_dir", str(tmp_path / "jax"))
        exported.forget_programs()
        update = exported.cached_update(_toy_update([]), "toy-init", {})
        for _ in range(3):
            state, metrics = update(state, jnp.asarray(0.5))
        assert int(metrics["n"]) == 3
        ((program, names),) = exported._PROGRAMS.values()
        assert names is not None and program._cache_size() == 1
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
        exported.forget_programs()


def test_program_settings_digest_what_the_update_closes_over():
    from types import SimpleNamespace

    import jax.numpy as jnp

    from patrolrl.game.env import make_params
    from patrolrl.instances import generate_instance
    from patrolrl.training.config import TrainConfig
    from patrolrl.training.distill import Teachers
    from patrolrl.training.run import program_settings

    cfg = TrainConfig()
    params = make_params(generate_instance(5, 0))

    def teachers(w):
        mia = SimpleNamespace(config=TrainConfig(attacker="MIA"), tree={"w": jnp.asarray(w)})
        return Teachers((mia, None, None, None, None, None))

    base = program_settings(cfg, params, teachers([1.0, 2.0]))
    assert base == program_settings(cfg.replace(seed=7), params, teachers([1.0, 2.0]))
    assert base != program_settings(cfg, params, teachers([1.0, 3.0]))
    assert base != program_settings(cfg, make_params(generate_instance(5, 1)), teachers([1.0, 2.0]))
    assert base != program_settings(cfg.replace(lr=1e-3), params, teachers([1.0, 2.0]))


def test_a_process_keeps_its_programs_by_settings_structure_and_shapes():
    import jax
    import jax.numpy as jnp
    from flax import struct

    from patrolrl.exported import cached_jit, forget_programs

    @struct.dataclass
    class Game:
        w: jax.Array
        rule: object = struct.field(pytree_node=False)  # static, as the attacker functions

    traces: list[str] = []

    def program(tag):
        def fn(game, x):
            traces.append(tag)  # counts the traces
            return game.rule(x) * game.w

        return fn

    double, triple = (lambda x: 2 * x), (lambda x: 3 * x)
    forget_programs()
    x, game = jnp.ones(3), Game(jnp.asarray(1.0), double)
    assert float(cached_jit(program("a"), "toy", {"lr": 1})(game, x)[0]) == 2.0
    # another closure of the same settings, on other data of the same shapes: a's program
    assert float(cached_jit(program("b"), "toy", {"lr": 1})(game.replace(w=2.0), x)[0]) == 4.0
    assert traces == ["a"]
    cached_jit(program("c"), "toy", {"lr": 2})(game, x)  # other settings
    cached_jit(program("d"), "toy", {"lr": 1})(game, jnp.ones(4))  # other shapes
    # another function in the static field (a model registered again under its name): another
    # program, never the stale one
    assert float(cached_jit(program("e"), "toy", {"lr": 1})(Game(game.w, triple), x)[0]) == 3.0
    assert traces == ["a", "c", "d", "e"]
    forget_programs()


@pytest.mark.slow
def test_trainings_that_differ_only_in_their_numeric_settings_run_one_update_program(tmp_path):
    """lr, clip_eps and the other :data:`TUNABLE` settings are data of the update: a second
    training under other values runs the first one's program, and trains as a program built
    for its own config does (bit for bit)."""
    import jax
    import numpy as np
    from flax.serialization import msgpack_restore

    from patrolrl import exported
    from patrolrl.instances import generate_instance
    from patrolrl.training.config import TrainConfig
    from patrolrl.training.run import POLICY, read_run, train_run
    from patrolrl.training.tunables import TUNABLE

    inst = generate_instance(5, 0)
    base = TrainConfig(
        attacker="MIA", num_envs=8, num_steps=16, num_minibatches=2, update_epochs=2,
        total_steps=384, horizon=50, hidden=(16,),
    )  # fmt: skip
    other = base.replace(lr=1e-3, clip_eps=0.1, ent_coef=0.0, gamma=0.9, max_grad_norm=2.0)
    assert {k for k in TUNABLE if getattr(base, k) != getattr(other, k)} == {
        "lr", "clip_eps", "ent_coef", "gamma", "max_grad_norm"
    }  # fmt: skip

    def trained(cfg, name):
        train_run(cfg, inst, tmp_path / name, show_progress=False)
        saved = msgpack_restore((tmp_path / name / POLICY).read_bytes())
        return jax.tree.leaves(saved)

    exported.forget_programs()
    try:
        first = trained(base, "a")
        kept = dict(exported._PROGRAMS)
        second = trained(other, "b")
        assert exported._PROGRAMS.keys() == kept.keys()  # no program built for the second
        ((update, _),) = [v for k, v in exported._PROGRAMS.items() if k[0] == "ppo-update-tuned"]
        assert update._cache_size() == 1  # and the one there traced once
        exported.forget_programs()
        alone = trained(other, "c")  # a program built for the second config
    finally:
        exported.forget_programs()
    assert any(not np.array_equal(x, y) for x, y in zip(first, second, strict=True))
    for x, y in zip(second, alone, strict=True):
        np.testing.assert_array_equal(x, y)
    assert read_run(tmp_path / "b")[0].lr == 1e-3
