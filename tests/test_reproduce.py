"""The reproduction pipeline: table rendering, and the ablation end to end on a tiny budget."""

from __future__ import annotations

import csv
import json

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
    with open(tmp_path / "ablation.csv") as fh:
        assert list(csv.DictReader(fh)) == rows


def test_group_rejects_runs_of_different_shapes(tmp_path):
    from patrolrl.errors import PatrolError
    from patrolrl.instances import generate_instance
    from patrolrl.training.group import train_group

    configs = {"a": TrainConfig(num_envs=8), "b": TrainConfig(num_envs=16)}
    with pytest.raises(PatrolError, match="num_envs"):
        train_group(configs, generate_instance(4, 0), tmp_path, show_progress=False)
