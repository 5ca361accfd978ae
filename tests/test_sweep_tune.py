"""Sweeps in Tune's own terms: the search space Tune expands, an Optuna search with its progress
bar in a terminal (a command that connects to a running Ray) and a population-based training,
on one local Ray."""

from __future__ import annotations

import json
import os
import pty
import subprocess
import sys
import threading

import numpy as np
import pytest

from patrolrl.cli.main import main

TINY = {
    "vertices": 5,
    "attacker": "MIA",
    "steps": 4096,
    "num_envs": 32,
    "num_steps": 32,
    "num_minibatches": 2,
    "update_epochs": 2,
    "log_every": 1,
}


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray for this file's sweeps, as a user's own: the in-process sweeps use it and
    leave it running, and a command connects to it by its address (which it yields).
    Starting one takes about 7 s. Its workers are not niced, as the sweep's own Ray's are
    not (``integrations.ray_tune.start_ray``)."""
    import ray

    os.environ.setdefault("RAY_worker_niceness", "0")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


def _yaml(path, extra, base=TINY):
    path.write_text(
        "base:\n" + "".join(f"  {k}: {v}\n" for k, v in base.items()) + extra + "episodes: 20\n"
    )
    return path


def test_tune_expands_the_grid_the_draws_and_the_seeds():
    from ray.tune.search.variant_generator import generate_variants

    from patrolrl.experiments.sweep_schema import parse_sweep
    from patrolrl.integrations.ray_tune import search_space

    sweep = parse_sweep(
        {
            "base": TINY,
            "grid": {"lr": [0.0003, 0.001], "clip_eps": [0.1, 0.2]},
            "random": {"samples": 3, "ent_coef": {"loguniform": [0.001, 0.05]}},
            "seeds": [0, 1],
        }
    )
    space = search_space(sweep)
    rng = np.random.default_rng(sweep.sample_seed)  # as Tune's basic variant generator does
    configs = [
        c
        for _ in range(sweep.samples)  # Tune's num_samples
        for _, c in generate_variants(space, constant_grid_search=True, random_state=rng)
    ]
    assert len(configs) == sweep.trial_count() == 2 * 2 * 3 * 2
    assert all(0.001 <= c["ent_coef"] <= 0.05 for c in configs)
    assert {(c["lr"], c["clip_eps"], c["seed"]) for c in configs} == {
        (lr, e, s) for lr in (0.0003, 0.001) for e in (0.1, 0.2) for s in (0, 1)
    }
    # each draw is shared by the grid's combinations and the seeds: 3 draws in all
    assert len({c["ent_coef"] for c in configs}) == 3
    optuna = parse_sweep(
        {"base": TINY, "search": "optuna", "random": {"samples": 4, "lr": {"choice": [0.1]}}}
    )
    assert search_space(optuna)["seed"] == 0 and optuna.trial_count() == 4


@pytest.mark.slow
def test_an_optuna_search_with_its_progress_bar_in_a_terminal(tmp_path, local_ray):
    """An Optuna search, run by a command in a terminal that connects to a running Ray."""
    import optuna  # noqa: F401  (the dev extra brings it)

    from patrolrl.experiments.sweep import read_results

    spec = _yaml(
        tmp_path / "s.yaml",
        "search: optuna\nrandom:\n  samples: 2\n  lr: {loguniform: [0.0001, 0.01]}\n"
        "  clip_eps: {choice: [0.1, 0.2]}\nmetric: return/MIA\n",
    )
    out = tmp_path / "out"
    leader, follower = pty.openpty()
    cmd = ["sweep", str(spec), "--out", str(out), "--address", local_ray]  # a running cluster
    proc = subprocess.Popen(
        [sys.executable, "-m", "patrolrl.cli.main", *cmd],
        stdout=subprocess.PIPE,
        stderr=follower,
        env={**os.environ, "COLUMNS": "120"},
    )
    os.close(follower)
    terminal = []

    def drain():
        while True:
            try:
                data = os.read(leader, 4096)
            except OSError:
                return
            if not data:
                return
            terminal.append(data.decode(errors="replace"))

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    stdout, _ = proc.communicate(timeout=600)
    reader.join(timeout=10)
    os.close(leader)
    text = "".join(terminal)
    assert proc.returncode == 0, text[-3000:]
    assert "pickle" not in text and "2/2" in text  # the bar, at its end
    assert stdout.decode().count("| lr=") == 2  # the table, a row per trial
    names = json.loads((out / "sweep.json").read_text())["trials"]
    results = read_results(out, names)
    assert len(results) == 2 and all(r["status"] == "finished" for r in results)
    assert all(1e-4 <= r["settings"]["lr"] <= 1e-2 for r in results)
    assert all(r["settings"]["clip_eps"] in (0.1, 0.2) for r in results)
    assert len({r["settings"]["lr"] for r in results}) == len({r["trial"] for r in results}) == 2
    assert list((out / "ray" / "tune").glob("searcher-state-*.pkl"))  # Optuna's, saved by Tune
    lines = (out / "sweep.csv").read_text().splitlines()
    assert lines[0].startswith("trial,lr,clip_eps,seed,metric") and len(lines) == 3


@pytest.mark.slow
def test_a_population_based_training(tmp_path, capsys, local_ray):
    spec = _yaml(
        tmp_path / "s.yaml",
        "scheduler: pbt\npbt: {interval: 4096, quantile: 0.5, synch: true}\n"
        "random:\n  samples: 2\n  lr: {loguniform: [0.0001, 0.01]}\n",
        {**TINY, "steps": 6144},  # PBT decides once, when both trials reach 4 updates
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--json", "--no-progress"]) == 0
    results = json.loads(capsys.readouterr().out)
    assert len(results) == 2 and all(r["status"] == "finished" for r in results)
    names = json.loads((out / "sweep.json").read_text())["trials"]
    assert names == [r["trial"] for r in results] and len(set(names)) == 2
    assert {p.name for p in (out / "trials").iterdir()} == set(names)
    tune_dir = out / "ray" / "tune"
    assert (tune_dir / "pbt_global.txt").exists()
    # every trial handed Tune a snapshot of its run at each interval
    assert len(list(tune_dir.glob("*/checkpoint_*/run/checkpoint.msgpack"))) >= 2
    for r in results:
        saved = json.loads((out / "trials" / r["trial"] / "run" / "config.json").read_text())
        assert saved["config"]["lr"] == pytest.approx(r["settings"]["lr"])
        assert 1e-4 <= r["settings"]["lr"] <= 1e-2  # PBT's perturbations stay in the range
    for policy in tune_dir.glob("pbt_policy_*.txt"):  # a trial PBT restarted from another's
        name = policy.stem.removeprefix("pbt_policy_")
        saved = json.loads((out / "trials" / name / "run" / "config.json").read_text())
        assert "continued by PBT from" in saved["command"]
