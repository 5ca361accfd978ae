"""The reproduction pipeline: table rendering, and the ablation end to end on a tiny budget."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from patrolrl.experiments.reproduce import reproduce_ablation
from patrolrl.experiments.tables import (
    WITH_BR,
    normalize_by_specialists,
    table2,
    table_csv,
    table_md,
)
from patrolrl.training.config import TrainConfig
from patrolrl.training.run import read_run

ROWS = {
    "A": [1.0, 5.0, 3.0, 0.0, 2.0, 2.0],
    "B": [2.0, 1.0, 3.0, 1.0, 1.0, 1.0],
}


def test_table1_markdown_bolds_the_best_of_each_column():
    md = table_md(ROWS).splitlines()
    assert md[0] == "| patroller | MIA | AIA | MISA | SIA | MVA | PA |"
    assert md[2] == "| A | 1.0 | **5.0** | **3.0** | 0.0 | **2.0** | **2.0** |"
    assert md[3] == "| B | **2.0** | 1.0 | **3.0** | **1.0** | 1.0 | 1.0 |"


def test_table2_is_average_worst_case_and_minnormalize_by_specialists():
    norm = {"A": [0.5] * 6, "B": [0.25] + [1.0] * 5}
    text, md = table2(ROWS, norm, {"A": 0.25, "B": 0.0})
    rows = list(csv.DictReader(text.splitlines()))
    assert rows[0] == {
        "patroller": "A",
        "average": "2.1667",
        "worst_case": "0.0000",
        "worst_attacker": "SIA",
        "min_normalized": "0.5000",
        "vs_br": "0.2500",
    }
    assert rows[1]["worst_case"] == "1.0000" and rows[1]["worst_attacker"] == "AIA"
    assert "| A | **2.2** | 0.0 (SIA) | **0.50** | 0.25 |" in md
    assert "| B | 1.5 | **1.0** (AIA) | 0.25 | 0.00 |" in md


def test_table1_has_a_best_response_column():
    rows = {n: [*v, 0.5] for n, v in ROWS.items()}
    md = table_md(rows, columns=WITH_BR).splitlines()
    assert md[0] == "| patroller | MIA | AIA | MISA | SIA | MVA | PA | BR |"
    assert md[2].endswith("| **0.5** |")
    assert table_csv(rows, columns=WITH_BR).splitlines()[0] == "patroller," + ",".join(WITH_BR)


def test_normalized_table_divides_by_the_best_specialist_of_each_column():
    means = {
        "PPO-MIA": [10.0, 1.0, 2.0, 2.0, 2.0, 2.0],
        "PPO-AIA": [5.0, 4.0, 2.0, 2.0, 2.0, 1.0],
        "MI-P": [20.0, 2.0, 1.0, 0.0, 4.0, 1.0],
    }
    norm = normalize_by_specialists(means)
    assert norm["PPO-MIA"] == [1.0, 0.25, 1.0, 1.0, 1.0, 1.0]
    assert norm["MI-P"] == [2.0, 0.5, 0.5, 0.0, 2.0, 0.5]


@pytest.mark.slow
def test_ablation_quick_end_to_end(tmp_path):
    run = reproduce_ablation(
        tmp_path, vertices=5, quick=True, episodes=20, show_progress=False, command="test"
    )
    with open(tmp_path / "ablation.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["attacker"], r["state"]) for r in rows] == [
        ("MIA", "full"),
        ("PA", "full"),
        ("MIA", "no-history"),
        ("PA", "no-history"),
        ("MIA", "no-idleness"),
        ("PA", "no-idleness"),
    ]
    assert all(float(r["mean_return"]) >= 0 for r in rows)
    for a in ("MIA", "PA"):
        assert (tmp_path / f"ablation_{a}.png").stat().st_size > 10_000
    cfg, _ = read_run(tmp_path / "runs" / "MIA-no-history")
    assert isinstance(cfg, TrainConfig) and not cfg.include_history and cfg.include_idleness
    saved = json.loads((tmp_path / "run.json").read_text())
    assert saved["command"] == "test" and set(saved["stage_seconds"]) == set(run["stage_seconds"])
    # A second call finds the trainings done and only re-evaluates.
    again = reproduce_ablation(tmp_path, vertices=5, quick=True, episodes=20, show_progress=False)
    assert again["stage_seconds"]["train_full"] < run["stage_seconds"]["train_full"]
    # run.json keeps the first call's time beside the second's, added up
    assert again["invocations"] == 2
    assert again["all_runs_wall_seconds"] == pytest.approx(
        run["wall_seconds"] + again["wall_seconds"]
    )
    with open(tmp_path / "ablation.csv") as fh:
        assert list(csv.DictReader(fh)) == rows


def test_group_rejects_runs_of_different_shapes(tmp_path):
    from patrolrl.errors import PatrolError
    from patrolrl.instances import generate_instance
    from patrolrl.training.group import train_group

    configs = {"a": TrainConfig(num_envs=8), "b": TrainConfig(num_envs=16)}
    with pytest.raises(PatrolError, match="num_envs"):
        train_group(configs, generate_instance(4, 0), tmp_path, show_progress=False)


def test_table2_without_best_responses_has_no_br_column():
    text, md = table2(ROWS, {"A": [0.5] * 6, "B": [0.25] * 6}, None)
    assert text.splitlines()[0] == "patroller,average,worst_case,worst_attacker,min_normalized"
    assert text.splitlines()[1] == "A,2.1667,0.0000,SIA,0.5000"
    assert md.splitlines()[0] == "| patroller | average | worst case (attacker) | min normalized |"
    assert "| B | 1.5 | **1.0** (AIA) | 0.25 |" in md


def test_multi_instance_summary_has_min_normalized_and_each_instance_worst_case(tmp_path):
    from patrolrl.experiments.tables import summarize

    def means(spec: float, dr: list[float]) -> dict[str, list[float]]:
        return {"PPO-MIA": [spec] * 6, "DR-PPO": dr}

    results = {
        1: {"means": means(10.0, [5.0, 10.0, 10.0, 10.0, 10.0, 10.0])},
        2: {"means": means(4.0, [8.0, 8.0, 8.0, 8.0, 8.0, 2.0])},
    }
    summarize(tmp_path, results, [1, 2])
    md = (tmp_path / "table1_summary.md").read_text().splitlines()
    header = "| patroller | average | worst case | min normalized | worst case per instance "
    assert header + "(seed 1, seed 2) |" in md
    # DR-PPO: averages 9.17 and 7.0; worst 5 and 2; min normalized 0.5 and 0.5.
    assert "| DR-PPO | 8.1 ± 1.5 | 3.5 ± 2.1 | 0.50 ± 0.00 | 5.0 / 2.0 |" in md
    assert "| PPO-MIA | 7.0 ± 4.2 | 7.0 ± 4.2 | 1.00 ± 0.00 | **10.0** / **4.0** |" in md
    mean_csv = (tmp_path / "table1_mean.csv").read_text().splitlines()
    assert mean_csv[2] == "DR-PPO,6.5000,9.0000,9.0000,9.0000,9.0000,6.0000"


@pytest.mark.slow
def test_table1_skips_parts_and_resumes_its_evaluation_from_each_rows_cells(tmp_path):
    from patrolrl.errors import PatrolError
    from patrolrl.experiments.table1 import SKIPPABLE, reproduce_table1

    skip = [n for n in SKIPPABLE if n != "DR-PPO-uniform"]
    kwargs = dict(vertices=4, quick=True, episodes=10, show_progress=False, command="t")
    reproduce_table1(tmp_path, skip=skip, **kwargs)  # the specialists on DR-PPO's blocks
    with open(tmp_path / "table1.csv") as fh:
        rows = list(csv.DictReader(fh))
    names = [f"PPO-{m}" for m in ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")]
    assert [r["patroller"] for r in rows] == [*names, "MI-P", "DR-PPO", "DR-PPO-uniform"]
    assert "BR" not in rows[0] and not (tmp_path / "best_responses").exists()
    assert not (tmp_path / "runs" / "DR-PPO-distilled").exists()
    saved = json.loads((tmp_path / "run.json").read_text())
    assert saved["skipped"] == sorted(skip) and "best_responses" not in saved["stage_seconds"]
    # The steps that ran are the budget's; the base config's total_steps never runs.
    assert saved["budget"]["specialist_steps"] == 8192 and "total_steps" not in saved["config"]
    # The specialists read DR-PPO's blocks; the paper's DR row does not.
    spec, _ = read_run(tmp_path / "runs" / "PPO-MIA")
    uniform, _ = read_run(tmp_path / "runs" / "DR-PPO-uniform")
    assert spec.belief and spec.last_capture and saved["specialist_obs"] == "dr"
    assert not uniform.belief and not uniform.last_capture
    # The second run trains nothing and reads each row's cells back: a changed cell shows.
    cells = tmp_path / "cells" / "MI-P-10games-seed0.json"
    stored = json.loads(cells.read_text())
    assert len(list((tmp_path / "cells").iterdir())) == 9 and len(stored["cells"]) == 6
    stored["cells"][0]["mean_return"] = 123.0
    cells.write_text(json.dumps(stored))
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "cells").iterdir()}
    again = reproduce_table1(tmp_path, skip=skip, **kwargs)
    with open(tmp_path / "table1.csv") as fh:
        assert next(r for r in csv.DictReader(fh) if r["patroller"] == "MI-P")["MIA"] == "123.0000"
    # Nothing trained, nothing evaluated again: every cells file is as it was.
    training = again["results"][0]["run"]["training"]
    assert training["specialists"] == {"skipped": True} and training["dr"] == {"skipped": True}
    assert training["dr_beyond_paper"]["DR-PPO-belief"] == {"skipped": True}
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "cells").iterdir()} == stamps
    # Table II's unseen columns: two attackers no row trained against. Only their specialists
    # train, and each row's cells against them are new; Table I's cells are as they were.
    unseen = [n for n in skip if n != "unseen"]
    reproduce_table1(tmp_path, skip=unseen, unseen=["Z-SECOND", "Z-LEAST"], **kwargs)
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "cells").iterdir()} == stamps
    with open(tmp_path / "unseen" / "unseen.csv") as fh:
        means = {r.pop("patroller"): [float(v) for v in r.values()] for r in csv.DictReader(fh)}
    assert list(means) == [*names, "DR-PPO-uniform", "DR-PPO-belief", "MI-P", "specialist"]
    ceiling = np.array(means.pop("specialist"))
    with open(tmp_path / "table2.csv") as fh:
        table = {r["patroller"]: r for r in csv.DictReader(fh)}
    for name, vals in means.items():
        row = table["DR-PPO" if name == "DR-PPO-belief" else name]
        kept = (np.array(vals) / ceiling)[ceiling >= 1.0]  # a specialist under 1: no reference
        expect = (kept.mean(), kept.min()) if kept.size else (np.nan, np.nan)
        got = (float(row["unseen_mean"]), float(row["unseen_min"]))
        assert np.allclose(got, expect, atol=1e-4, equal_nan=True), (name, got, expect)
    saved = json.loads((tmp_path / "run.json").read_text())
    stages = saved["stage_seconds"]
    assert saved["unseen"] == ["Z-SECOND", "Z-LEAST"] and "train_unseen_specialists" in stages
    assert saved["training"]["specialists"] == {"skipped": True}
    assert len(list((tmp_path / "unseen" / "cells").glob("*.json"))) == len(means)
    assert len(list((tmp_path / "unseen" / "specialists").iterdir())) == 2
    # Specialists of another observation are not read as these: a one-line refusal.
    with pytest.raises(PatrolError, match=r"PPO-MIA: holds a run with belief=True, not False"):
        reproduce_table1(tmp_path, skip=skip, specialist_obs="paper", **kwargs)
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "cells").iterdir()} == stamps


def test_table1_refuses_an_unknown_part_to_skip(tmp_path):
    from patrolrl.errors import PatrolError
    from patrolrl.experiments.table1 import reproduce_table1

    with pytest.raises(PatrolError, match="--skip: unknown part 'DR-PPO'"):
        reproduce_table1(tmp_path, quick=True, skip=["DR-PPO"])
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_cached_cells_evaluate_again_when_the_policy_changes(tmp_path):
    import shutil

    from patrolrl.experiments.stages import cached_cells
    from patrolrl.instances import generate_instance
    from patrolrl.training.run import train_run

    inst = generate_instance(4, 0)
    cfg = TrainConfig(attacker="MIA", total_steps=512, num_envs=8, num_steps=16, seed=0)
    for name, seed in (("run", 0), ("other", 1)):
        train_run(cfg.replace(seed=seed), inst, tmp_path / name, show_progress=False)
    path = tmp_path / "cells.json"
    args = (inst, cfg, 10, 0, False, ("MIA",))
    cached_cells(path, tmp_path / "run", *args)
    saved = json.loads(path.read_text())
    saved["cells"][0]["mean_return"] = -1.0  # a marker: read back while the policy is the same
    path.write_text(json.dumps(saved))
    assert cached_cells(path, tmp_path / "run", *args)[0]["mean_return"] == -1.0
    assert (
        cached_cells(path, tmp_path / "run", inst, cfg, 10, 1, False, ("MIA",))[0]["mean_return"]
        >= 0
    )  # another seed: evaluated again
    path.write_text(json.dumps(saved))
    # The run trained again (another policy): evaluated again, the marker is gone.
    shutil.copy(tmp_path / "other" / "policy.msgpack", tmp_path / "run" / "policy.msgpack")
    assert cached_cells(path, tmp_path / "run", *args)[0]["mean_return"] >= 0
    assert json.loads(path.read_text())["policy"] != saved["policy"]


def test_run_json_names_the_commit_it_started_on(tmp_path, monkeypatch):
    from patrolrl.experiments import stages

    commits = iter(["aaa", "bbb", "bbb", "bbb"])
    monkeypatch.setattr(stages, "git_commit", lambda: next(commits))
    runner = stages.Stages("patrolrl reproduce x")  # starts on aaa; the checkout then moves
    record = runner.record(tmp_path)
    assert record["commit"] == "aaa" and record["commit_at_end"] == "bbb"
    again = stages.Stages("patrolrl reproduce x").record(tmp_path)  # bbb from start to end
    assert again["commit"] == "bbb" and "commit_at_end" not in again
    assert json.loads((tmp_path / "run.json").read_text())["invocations"] == 2
