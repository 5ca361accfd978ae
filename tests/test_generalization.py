"""`patrolrl reproduce generalization`: rows, specialists, normalized cells, and a rerun that
resumes instead of training again."""

from __future__ import annotations

import csv
import json
import math

import pytest

from patrolrl.cli.main import main
from patrolrl.experiments.generalization import MIN_CEILING


def _table(path):
    with open(path) as f:
        return {r["patroller"]: r for r in csv.DictReader(f)}


@pytest.mark.slow
def test_generalization_quick_writes_normalized_cells_and_resumes(tmp_path, capsys):
    out = tmp_path / "gen"
    argv = [
        "reproduce", "generalization", "--out", str(out), "--quick", "--vertices", "5",
        "--rows", "DR-family-particles", "--attackers", "MIA,Z-SECOND", "--episodes", "32",
        "--leave-one-out", "mia", "--no-progress",
    ]  # fmt: skip
    assert main(argv) == 0
    capsys.readouterr()
    means = _table(out / "generalization.csv")
    normalized = _table(out / "generalization_normalized.csv")
    assert set(means) == {"DR-family-particles", "MI-P", "specialist"}
    for row in means:
        for col in ("MIA", "Z-SECOND"):
            spec = float(means["specialist"][col])
            if spec < MIN_CEILING:  # no reference: the column is left out
                assert math.isnan(float(normalized[row][col]))
                continue
            ratio = float(means[row][col]) / spec  # of the rounded means in the CSV
            assert float(normalized[row][col]) == pytest.approx(ratio, rel=1e-3, abs=1e-3)
    first = _table(out / "first_catch.csv")  # the first attack's catch rate, from the cells
    assert set(first) == set(means)
    cell = json.loads((out / "cells" / "MI-P.json").read_text())["cells"][1]
    assert float(first["MI-P"]["Z-SECOND"]) == pytest.approx(cell["first_catch_rate"], abs=1e-4)
    summary = json.loads((out / "summary.json").read_text())
    kept = [c for c in ("MIA", "Z-SECOND") if float(means["specialist"][c]) >= MIN_CEILING]
    assert summary["MI-P"]["columns"] == len(kept)
    assert (out / "specialists" / "01-Z-SECOND" / "policy.msgpack").exists()
    record = json.loads((out / "run.json").read_text())
    assert record["columns"] == ["MIA", "Z-SECOND"] and record["leave_one_out"] == ["MIA"]
    # Leave one out: DR-PPO's settings without MIA, in its games and in its belief.
    without = json.loads((out / "leave-one-out" / "without-MIA" / "config.json").read_text())[
        "config"
    ]
    assert without["models"] == ["AIA", "MISA", "SIA", "MVA", "PA"] and without["belief"]
    with open(out / "leave_one_out.csv") as f:
        (loo,) = list(csv.DictReader(f))
    assert loo["held_out"] == "MIA" and float(loo["specialist"]) == pytest.approx(
        float(means["specialist"]["MIA"]), abs=1e-3
    )
    if float(loo["specialist"]) >= MIN_CEILING:
        ratio = float(loo["mean_return"]) / float(loo["specialist"])
        assert float(loo["normalized"]) == pytest.approx(ratio, rel=1e-6)
        assert summary["leave-one-out"]["MIA"] == pytest.approx(ratio, rel=1e-6)
    else:
        assert math.isnan(float(loo["normalized"]))

    assert main(argv) == 0  # everything is on disk: nothing trains or plays again
    again = json.loads((out / "run.json").read_text())
    assert again["stage_seconds"]["train_specialists"] < 5
    assert _table(out / "generalization.csv") == means


def test_generalization_bad_input_is_one_line(tmp_path, capsys):
    for argv, needle in (
        (["--run", "foo"], "--run"),
        (["--run", f"a={tmp_path}"], "not a run directory"),
        (["--rows", "bogus"], "unknown row"),
        (["--rows", "none", "--attackers", "MIA,NOPE"], "unknown attacker"),
        (["--rows", "none", "--leave-one-out", "Z-SECOND"], "one of the six"),
        (["--rows", "none", "--attackers", "MIA", "--leave-one-out", "AIA"], "of the columns"),
        (["--rows", "none", "--leave-one-out", "MIA", "--leave-one-out-rows", "X"], "unknown row"),
    ):
        code = main(["reproduce", "generalization", "--out", str(tmp_path / "o"), *argv])
        err = capsys.readouterr().err
        assert code != 0 and needle in err and "Traceback" not in err


def test_table_csv_quotes_a_family_member_s_name():
    from patrolrl.experiments.tables import table_csv

    text = table_csv({"DR-PPO": [1.0, 2.5]}, columns=["MIA", "score:idle=2,value=-1,beta=3"])
    (row,) = list(csv.DictReader(text.splitlines()))
    assert row == {"patroller": "DR-PPO", "MIA": "1.0000", "score:idle=2,value=-1,beta=3": "2.5000"}


def test_leave_one_out_of_a_row_that_names_its_attackers():
    from patrolrl.experiments.generalization import leave_one_out_config
    from patrolrl.training.config import TrainConfig

    base = TrainConfig()
    dr = leave_one_out_config(base, "MVA", 1000)
    assert dr.models == ("MIA", "AIA", "MISA", "SIA", "PA") and dr.attacker == "dr"
    pairs = leave_one_out_config(base, "MVA", 1000, "DR-priority-pairs")
    assert pairs.attacker == "MIA,AIA,MISA,SIA,PA,priority" and pairs.pair_hypotheses
    # the intruders drawn per game stay in its games, and its belief knows the other five
    assert pairs.model_names == ["MIA", "AIA", "MISA", "SIA", "PA", "PRIORITY"]
    assert pairs.known_models == ["MIA", "AIA", "MISA", "SIA", "PA"]


def test_rows_train_against_the_six_whatever_is_registered():
    from patrolrl.experiments.generalization import ROWS, row_config
    from patrolrl.game import argmax_allowed, register_attacker, unregister_attacker
    from patrolrl.training.config import TrainConfig

    six = ["MIA", "AIA", "MISA", "SIA", "MVA", "PA"]
    register_attacker("USR7", "a user's model, loaded to be a column")(
        lambda view: argmax_allowed(-view.values, view.allowed)
    )
    try:
        assert TrainConfig(attacker="dr").with_models().models[-1] == "USR7"  # dr's default
        expected = {"DR-PPO": six, "GRU-belief": six, "DR-family-particles": [*six, "FAMILY"]}
        for row in ("DR-priority-pairs", "DR-worst-priority", "DR-worst-priority-pairs"):
            expected[row] = [*six, "PRIORITY"]
        for row, models in expected.items():
            cfg = row_config(TrainConfig(), row, 1024).validate()
            assert list(cfg.models) == models and cfg.total_steps == 1024
            assert cfg.with_models() == cfg  # what its config.json records
            assert cfg.attacker == ROWS[row]["attacker"]
    finally:
        unregister_attacker("USR7")
