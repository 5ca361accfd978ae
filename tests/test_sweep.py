"""Sweeps: the YAML and its errors, the trials it expands to, one trial's resume, and a 2x2 grid
on a local Ray with its resume."""

from __future__ import annotations

import json
import time

import pytest

from patrolrl.cli.main import main
from patrolrl.errors import PatrolError
from patrolrl.experiments.sweep import RESULT, expand, metric_value, parse_sweep, run_trial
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


def test_grid_random_and_seeds_expand_to_every_combination():
    sweep = parse_sweep(
        {
            "base": TINY,
            "grid": {"lr": [0.0003, 0.001], "clip_eps": [0.1, 0.2]},
            "random": {"samples": 3, "ent_coef": {"loguniform": [0.001, 0.05]}},
            "seeds": [0, 1],
            "metric": "return/mean",
        }
    )
    trials = expand(sweep)
    assert len(trials) == 2 * 2 * 3 * 2
    assert len({t.name for t in trials}) == len(trials)
    assert all(0.001 <= t.settings["ent_coef"] <= 0.05 for t in trials)
    assert {t.seed for t in trials} == {0, 1}
    # the same YAML gives the same trials (an interrupted sweep resumes the same ones)
    assert [t.name for t in expand(sweep)] == [t.name for t in trials]


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"base": TINY, "gird": {}}, "unknown key 'gird'"),
        ({"base": {**TINY, "learning_rate": 1}}, "base: unknown setting 'learning_rate'"),
        ({"base": TINY, "grid": {"lr": []}}, "grid: lr needs a non-empty list"),
        ({"base": TINY, "grid": {"lr": 0.1}}, "grid: lr needs a non-empty list"),
        ({"base": TINY, "random": {"lr": {"normal": [0, 1]}}}, "random: lr must be"),
        ({"base": TINY, "random": {"lr": {"loguniform": [0, 1]}}}, "0 < low < high"),
        ({"base": TINY, "random": {"samples": 0, "lr": {"uniform": [0, 1]}}}, "samples"),
        ({"base": TINY, "seeds": "0,1"}, "seeds"),
        ({"base": TINY, "metric": "return/best"}, "metric: 'return/best'"),
        ({"base": TINY, "metric": "normalized/min"}, "needs reference"),
        ({"base": TINY, "scheduler": "hyperband"}, "scheduler"),
        ({"base": TINY, "grid": {"clip_eps": [-1.0]}}, "clip_eps"),
        ([1, 2], "expected a mapping"),
    ],
)
def test_bad_sweeps_name_the_key(data, message):
    with pytest.raises(PatrolError, match=message.replace("(", r"\(")):
        parse_sweep(data, "s.yaml")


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


def test_an_interrupted_trial_resumes_from_its_checkpoint(tmp_path):
    sweep = parse_sweep({"base": {**TINY, "checkpoint_every_steps": 1024}, "episodes": 20})
    (trial,) = expand(sweep)
    from patrolrl.experiments.sweep import trial_config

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


def test_a_2x2_grid_on_a_local_ray_and_its_resume(tmp_path, capsys):
    pytest.importorskip("ray.tune")
    spec = tmp_path / "sweep.yaml"
    spec.write_text(
        "base:\n"
        + "".join(f"  {k}: {v}\n" for k, v in TINY.items())
        + "grid:\n  lr: [0.0003, 0.001]\n  clip_eps: [0.1, 0.2]\n"
        + "seeds: [0]\nmetric: return/worst\nepisodes: 20\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--json", "--no-progress"]) == 0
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
    start = time.perf_counter()
    assert main(["sweep", str(spec), "--out", str(out), "--resume", "--json"]) == 0
    assert time.perf_counter() - start < 60
    assert json.loads(capsys.readouterr().out) == results
    assert {p: p.stat().st_mtime for p in out.glob("trials/*/result.json")} == stamps
