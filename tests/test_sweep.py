"""Sweeps: the YAML's schema and its errors, one trial's resume and pauses, the folder rules, and
a 2x2 grid on a local Ray with its resume (Tune's searches and schedulers: test_sweep_tune.py)."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest

from patrolrl.cli.main import main
from patrolrl.errors import PatrolError
from patrolrl.experiments.sweep import (
    RESULT,
    Trial,
    adopt_run,
    metric_value,
    run_trial,
    snapshot_origin,
    snapshot_run,
    trial_config,
)
from patrolrl.experiments.sweep_schema import parse_sweep
from patrolrl.instances import generate_instance
from patrolrl.training.run import train_run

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


def test_grid_random_and_seeds_count_every_combination():
    sweep = parse_sweep(
        {
            "base": TINY,
            "grid": {"lr": [0.0003, 0.001], "clip_eps": [0.1, 0.2]},
            "random": {"samples": 3, "ent_coef": {"loguniform": [0.001, 0.05]}},
            "seeds": [0, 1],
            "metric": "return/mean",
        }
    )
    assert sweep.trial_count() == 2 * 2 * 3 * 2
    assert sweep.random == {"ent_coef": {"loguniform": [0.001, 0.05]}} and sweep.samples == 3
    assert sweep.swept == ["lr", "clip_eps", "ent_coef"]


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"base": TINY, "gird": {}}, "s.yaml: unknown key 'gird'"),
        ({"base": {**TINY, "learning_rate": 1}}, "base: unknown setting 'learning_rate'"),
        ({"base": {**TINY, "seed": 1}}, "base: unknown setting 'seed' (the training seeds"),
        ({"base": TINY, "grid": {"lr": []}}, "grid: lr: List should have at least 1 item"),
        ({"base": TINY, "grid": {"lr": 0.1}}, "grid: lr: Input should be a valid list"),
        ({"base": TINY, "grid": {"hidden": [[64], [0]]}}, "grid: hidden[1][0]: Input should be"),
        ({"base": TINY, "random": {"lr": {"normal": [0, 1]}}}, "random: lr: must be {KIND"),
        ({"base": TINY, "random": {"lr": {"loguniform": [0, 1]}}}, "0 < low < high"),
        ({"base": TINY, "random": {"samples": 0, "lr": {"uniform": [0, 1]}}}, "samples"),
        ({"base": TINY, "random": {"lr": {"uniform": [0.1]}}}, "random: lr: uniform: List"),
        ({"base": TINY, "random": {"attacker": {"choice": ["MIA", "XY"]}}}, "attacker: unk"),
        ({"base": TINY, "random": {"lr": {"uniform": [0, 1]}}, "grid": {"lr": [1.0]}}, "also in"),
        ({"base": TINY, "seeds": "0,1"}, "seeds: Input should be a valid list"),
        ({"base": TINY, "metric": "return/best"}, "metric: 'return/best'"),
        ({"base": TINY, "metric": "normalized/min"}, "needs reference"),
        ({"base": TINY, "scheduler": "hyperband"}, "scheduler: Input should be 'none'"),
        ({"base": TINY, "search": "hyperopt"}, "search: Input should be 'basic' or 'optuna'"),
        ({"base": TINY, "grid": {"clip_eps": [-1.0]}}, "grid: clip_eps[0]: Input should be"),
        ({"base": TINY, "grid": {"num_minibatches": [2, 7]}}, "num_minibatches=7: config:"),
        ({"base": TINY, "pbt": {"interval": 8}}, "pbt: takes effect with scheduler: pbt"),
        ({"base": TINY, "search": "optuna", "grid": {"lr": [0.1]}}, "grid: search optuna"),
        (
            {"base": TINY, "scheduler": "pbt", "random": {"hidden": {"choice": [[8], [16]]}}},
            "random: hidden: PBT cannot change it",
        ),
        (
            {"base": TINY, "scheduler": "pbt", "random": {"lr": {"uniform": [0.1, 0.2]}}},
            "population of 2 trials or more",
        ),
        ([1, 2], "s.yaml: expected a mapping"),
    ],
)
def test_bad_sweeps_name_the_key(data, message):
    with pytest.raises(PatrolError, match=re.escape(message)):
        parse_sweep(data, "s.yaml")


def _yaml(path, base, extra=""):
    path.write_text(
        "base:\n" + "".join(f"  {k}: {v}\n" for k, v in base.items()) + extra + "episodes: 20\n"
    )
    return path


@pytest.mark.parametrize(
    ("change", "extra", "key"),
    [
        ({"vertices": "ten"}, "", "base: vertices: Input should be a valid integer"),
        ({"attacker": "MIAX"}, "", "attacker: unknown attacker 'MIAX'"),
        ({"hidden": "[64, -3]"}, "", "base: hidden[1]: Input should be greater than 0"),
        ({"topology": "nosuch"}, "", "base: topology: Input should be 'delaunay' or 'complete'"),
        ({"instance": "grid"}, "", "instance (base) and vertices (base) are exclusive"),
        ({}, "seeds: [0, 0]\n", "seeds: seed 0 appears twice"),
        ({}, "grid:\n  instance: [grid]\n", "instance (grid) and vertices (base) are exclusive"),
        ({"vertices": None, "instance": "nosuch"}, "", "instance: nosuch: no such file"),
    ],
)
def test_bad_values_are_refused_before_ray_and_leave_nothing(tmp_path, capsys, change, extra, key):
    base = {k: v for k, v in {**TINY, **change}.items() if v is not None}
    spec = _yaml(tmp_path / "s.yaml", base, extra)
    out = tmp_path / "out"
    start = time.perf_counter()
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 2
    assert time.perf_counter() - start < 20  # no Ray started
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0] and str(spec) in err[0], err
    assert not out.exists()


def test_a_folder_whose_sweep_never_started_a_trial_takes_a_new_one(tmp_path, capsys, monkeypatch):
    import patrolrl.integrations.ray_tune as ray_tune

    calls = []

    def fake_run_sweep(sweep, out, **kw):
        calls.append((sweep.source["base"]["lr"], kw["resume"]))
        raise PatrolError("sweep: stopped here")  # as a sweep that fails before any trial

    monkeypatch.setattr(ray_tune, "run_sweep", fake_run_sweep)
    out = tmp_path / "out"
    first = _yaml(tmp_path / "a.yaml", {**TINY, "lr": 0.001})
    assert main(["sweep", str(first), "--out", str(out), "--no-progress"]) == 2
    assert (out / "sweep.json").exists() and not (out / "trials").exists()
    (out / "ray" / "tune").mkdir(parents=True)  # what a failed Tune start may leave
    second = _yaml(tmp_path / "b.yaml", {**TINY, "lr": 0.002})
    assert main(["sweep", str(second), "--out", str(out), "--no-progress"]) == 2
    assert "stopped here" in capsys.readouterr().err  # not refused: the new sweep ran
    assert calls == [(0.001, False), (0.002, False)] and not (out / "ray").exists()
    assert json.loads((out / "sweep.json").read_text())["file"] == str(second)
    # once a trial has started, the folder is that sweep's: another is refused, named
    (out / "trials" / "x").mkdir(parents=True)
    assert main(["sweep", str(first), "--out", str(out), "--no-progress"]) == 2
    assert "use --resume" in capsys.readouterr().err
    assert main(["sweep", str(first), "--out", str(out), "--resume", "--no-progress"]) == 2
    assert "differs from the sweep" in capsys.readouterr().err
    assert main(["sweep", str(second), "--out", str(out), "--resume", "--no-progress"]) == 2
    assert calls[-1] == (0.002, True)


def test_bad_yaml_is_one_line(tmp_path, capsys):
    bad = tmp_path / "s.yaml"
    bad.write_text("base: [unclosed\n")
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "s.yaml" in err[0] and "YAML" in err[0]
    unsafe = tmp_path / "u.yaml"
    unsafe.write_text("base: !!python/object/apply:os.system ['true']\n")
    assert main(["sweep", str(unsafe), "--out", str(tmp_path / "o")]) == 2  # safe loader


def test_metrics():
    r = {"MIA": 4.0, "PA": 1.0}
    assert metric_value("return/worst", r, None) == 1.0
    assert metric_value("return/mean", r, None) == 2.5
    assert metric_value("return/MIA", r, None) == 4.0
    ref = (8.0, 1.0, 1.0, 1.0, 1.0, 4.0)  # MIA's and PA's references
    assert metric_value("normalized/min", r, ref) == 0.25


@pytest.mark.slow
def test_an_interrupted_trial_resumes_from_its_checkpoint(tmp_path):
    sweep = parse_sweep({"base": {**TINY, "checkpoint_every_steps": 1024}, "episodes": 20})
    trial = Trial("t0", {}, 0)
    config, _ = trial_config(sweep, trial)
    run_dir = tmp_path / trial.name / "run"
    part = train_run(
        config, generate_instance(5, 0), run_dir, show_progress=False, stop_after_steps=2048
    )
    assert not part.finished and part.env_steps == 2048
    reports = []
    result = run_trial(sweep, trial, tmp_path / trial.name, report=reports.append)
    assert result["status"] == "finished" and set(result["returns"]) == {"MIA"}
    steps = [r["env_steps"] for r in reports if not r["final"]]
    assert steps and min(steps) > 2048  # it went on from the checkpoint, not from 0
    assert reports[-1]["final"] and reports[-1]["metric"] == result["metric"]
    assert json.loads((tmp_path / trial.name / RESULT).read_text()) == result


@pytest.mark.slow
def test_a_paused_trial_goes_on_from_another_runs_snapshot_under_new_settings(tmp_path):
    """What PBT does: a trial pauses at every interval and hands over its run (here PBT stops
    it there); another trial continues that run under its own, new, settings."""
    sweep = parse_sweep({"base": {**TINY, "steps": 2048}, "episodes": 20})
    pauses, reports = [], []

    class Stopped(Exception):
        pass

    def on_pause(metrics, run_dir):
        snapshot_run(run_dir, tmp_path / "snap", "a")
        pauses.append(metrics)
        raise Stopped

    with pytest.raises(Stopped):
        run_trial(sweep, Trial("a", {}, 0), tmp_path / "a", reports.append, False, 1024, on_pause)
    assert [p["env_steps"] for p in pauses] == [1024.0] and not pauses[0]["final"]
    assert not reports  # the row it paused at went to on_pause, with the run
    assert snapshot_origin(tmp_path / "snap") == {"trial": "a", "env_steps": 1024}
    taker = Trial("b", {"lr": 0.002}, 0)
    config, _ = trial_config(sweep, taker)
    adopt_run(tmp_path / "b" / "run", tmp_path / "snap", config, "patrolrl sweep (b)")
    result = run_trial(sweep, taker, tmp_path / "b", report=reports.append, pause_every=1024)
    assert [r["env_steps"] for r in reports if not r["final"]] == [2048.0]  # from 1024 on
    saved = json.loads((tmp_path / "b" / "run" / "config.json").read_text())
    assert saved["config"]["lr"] == 0.002 and saved["command"] == "patrolrl sweep (b)"
    assert result["settings"] == {"lr": 0.002} and result["status"] == "finished"


@pytest.mark.slow
def test_a_2x2_grid_on_a_local_ray_and_its_resume(tmp_path, capsys):
    import ray
    import ray.tune  # noqa: F401  (the dev extra brings it)

    spec = tmp_path / "sweep.yaml"
    spec.write_text(
        "base:\n"
        + "".join(f"  {k}: {v}\n" for k, v in TINY.items())
        + "grid:\n  lr: [0.0003, 0.001]\n  clip_eps: [0.1, 0.2]\n"
        + "seeds: [0]\nmetric: return/worst\nepisodes: 20\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--json", "--no-progress"]) == 0
    assert not ray.is_initialized()  # the Ray it started, it shut down
    results = json.loads(capsys.readouterr().out)
    assert len(results) == 4 and all(r["status"] == "finished" for r in results)
    lines = (out / "sweep.csv").read_text().splitlines()
    assert lines[0].startswith("trial,lr,clip_eps,seed,metric,mean,worst,return/MIA")
    assert len(lines) == 5
    md = (out / "sweep.md").read_text()
    assert md.count("| lr=") == 4 and (out / "sweep.png").stat().st_size > 0
    # again: refused without --resume; with it, nothing is trained and it is quick
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err
    stamps = {p: p.stat().st_mtime for p in out.glob("trials/*/result.json")}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)  # a user's own Ray
    try:
        start = time.perf_counter()
        assert main(["sweep", str(spec), "--out", str(out), "--resume", "--json"]) == 0
        assert time.perf_counter() - start < 60
        assert ray.is_initialized()  # the sweep used it and left it running
    finally:
        ray.shutdown()
    assert json.loads(capsys.readouterr().out) == results
    assert {p: p.stat().st_mtime for p in out.glob("trials/*/result.json")} == stamps


def test_the_sweeps_in_the_docs_are_valid():
    import yaml

    docs = Path(__file__).resolve().parents[1] / "docs" / "sweeps.md"
    blocks = re.findall(r"```yaml\n(.*?)```", docs.read_text(), re.S)
    sweeps = [parse_sweep(yaml.safe_load(b), "docs/sweeps.md") for b in blocks]
    assert {(s.search, s.scheduler) for s in sweeps} == {
        ("basic", "none"),
        ("optuna", "none"),
        ("basic", "pbt"),
    }
    assert [s.trial_count() for s in sweeps] == [96, 6, 4]
