"""`patrolrl reproduce robustness`: the DR patroller on new instances, MI-P beside it,
specialists on a sample, the normalized summary, and a rerun that resumes."""

from __future__ import annotations

import csv
import json
import math

import pytest

from patrolrl.cli.common import parse_seeds
from patrolrl.cli.main import main
from patrolrl.errors import PatrolError
from patrolrl.experiments.generalization import MIN_CEILING
from patrolrl.experiments.robustness import FLOOR, PARTS, _summary, factors


def _table(path):
    with open(path) as f:
        return {r["patroller"]: r for r in csv.DictReader(f)}


def test_seeds_take_ranges_and_say_what_is_wrong():
    assert parse_seeds("100-103,7") == [100, 101, 102, 103, 7]
    assert parse_seeds("-1,2") == [-1, 2]
    for bad, needle in (("a", "expected integers"), ("1,1", "distinct"), ("", "distinct")):
        with pytest.raises(PatrolError, match=needle):
            parse_seeds(bad)


def test_summary_by_hand():
    rows = {"a": [1.0, 0.5, 0.05, 1, 1, 1], "b": [0.2, 0.4, math.nan, 1, 1, 1]}
    s = _summary(rows)
    assert s["min normalized"] == {"a": 0.05, "b": 0.2}  # a nan column is left out
    assert s["median min normalized"] == pytest.approx(0.125)
    assert s["worst"] == 0.05
    assert s[f"columns under {FLOOR:g}"] == ["a/MISA"]


def test_factors_by_hand():
    def cell(first, after):  # a cell's first-catch rate and captures given a first catch
        return {"first_catch_rate": first, "captures_given_first": after}

    dr = [cell(0.5, 10.0), cell(0.2, 3.0), cell(0.0, 0.0)]
    spec = [cell(1.0, 40.0), cell(0.0, 0.0), cell(0.8, 5.0)]
    first, after = factors(dr, spec)
    assert first[0] == 0.5 and after[0] == 0.25  # half the first catches, a quarter after
    assert math.isnan(first[1]) and math.isnan(after[1])  # a specialist that never caught one
    assert first[2] == 0.0 and after[2] == 0.0
    # the product is the ratio of mean captures: 0.5 * 10 against 1.0 * 40
    assert first[0] * after[0] == (0.5 * 10.0) / (1.0 * 40.0)


def test_robustness_bad_input_is_one_line(tmp_path, capsys):
    unknown = tmp_path / "unknown.json"
    unknown.write_text(json.dumps({"hiden": [64]}))
    for argv, needle in (
        (["--config", str(tmp_path / "none.json")], "--config: "),
        (["--config", str(unknown)], "--config: unknown setting 'hiden'"),
        (["--instance-seeds", "x"], "--instance-seeds"),
        (["--sample", "-1"], "--sample"),
        (["--vertices", "1"], "--vertices"),
        (["--reward-signal", "dense"], "--reward-signal"),
        (["--dr-mode", "greedy"], "--dr-mode"),
        (["--dr-temperature", "-1"], "--dr-temperature"),
        (["--episodes", "0"], "--episodes"),
        (["--attackers", "MIA,NOPE"], "unknown attacker"),
        (["--attackers", "score:idle=1"], "some of the six"),
    ):
        code = main(["reproduce", "robustness", "--out", str(tmp_path / "o"), *argv])
        err = capsys.readouterr().err
        assert code != 0 and needle in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()  # nothing was written


@pytest.mark.slow
def test_robustness_quick_normalizes_the_sample_and_resumes(tmp_path, capsys):
    out = tmp_path / "rob"
    settings = tmp_path / "settings.json"  # over the DR defaults; its steps are the command's
    settings.write_text(json.dumps({"ent_coef": 0.02, "dr_mode": "uniform", "total_steps": 7}))
    argv = [
        "reproduce", "robustness", "--out", str(out), "--quick", "--vertices", "5",
        "--instance-seeds", "100,101", "--sample", "1", "--episodes", "32", "--no-progress",
        "--attackers", "MIA,PA",  # two columns (the DR patroller trains against all six)
        "--dr-mode", "regret", "--dr-temperature", "5", "--config", str(settings),
    ]  # fmt: skip
    assert main(argv) == 0
    capsys.readouterr()
    dr, mip, spec = (_table(out / f"{n}.csv") for n in ("robustness", "mip", "specialists"))
    names = ["delaunay-5-seed100", "delaunay-5-seed101"]
    assert list(dr) == names and list(mip) == names and list(spec) == names[:1]
    normalized = _table(out / "robustness_normalized.csv")
    assert list(normalized) == names[:1]
    for col, value in normalized[names[0]].items():
        if col == "patroller":
            continue
        ceiling = float(spec[names[0]][col])
        if ceiling < MIN_CEILING:
            assert math.isnan(float(value))
        else:
            ratio = float(dr[names[0]][col]) / ceiling
            assert float(value) == pytest.approx(ratio, rel=1e-3, abs=1e-3)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["instances"] == 2 and set(summary["DR min over MIA, PA, per instance"]) == set(
        names
    )
    assert list(normalized[names[0]]) == ["patroller", "MIA", "PA"]
    record = json.loads((out / "run.json").read_text())
    assert record["sampled"] == [100] and record["dr_config"]["belief"]  # the recommended DR
    dr_config = record["dr_config"]  # but weighted as asked
    assert (dr_config["dr_mode"], dr_config["adaptive_temperature"]) == ("regret", 5.0)
    assert dr_config["ent_coef"] == 0.02  # the settings file's, and the command's budget
    assert dr_config["total_steps"] == record["budget"]["dr_steps"]
    run_config = json.loads((out / "runs" / names[1] / "config.json").read_text())["config"]
    assert run_config["ent_coef"] == 0.02  # the settings file's, in the run that trained
    assert record["columns"] == ["MIA", "PA"] and record["dr_config"]["attacker"] == "dr"
    assert sorted(p.name for p in (out / "specialists" / names[0]).iterdir()) == ["MIA", "PA"]
    assert (out / "specialists" / names[0] / "PA" / "policy.msgpack").exists()

    # Each normalized cell is its first-catch ratio times its ratio of captures after one.
    split = _table(out / "robustness_factors.csv")
    assert list(split) == [f"{names[0]}/{part}" for part in PARTS]
    for col, value in normalized[names[0]].items():
        if col == "patroller" or math.isnan(float(value)):
            continue
        first, after = (float(split[f"{names[0]}/{part}"][col]) for part in PARTS)
        assert first * after == pytest.approx(float(value), rel=1e-3, abs=2e-4)
    first_catch = _table(out / "first_catch.csv")  # every instance's, specialist or not
    assert list(first_catch) == names
    assert all(
        0 <= float(v) <= 1 for r in first_catch.values() for k, v in r.items() if k != "patroller"
    )
    assert {"median first catch ratio", "median after first catch ratio"} <= set(summary)
    assert "## Where it falls short of the specialists" in (out / "robustness.md").read_text()

    assert main(argv) == 0  # everything is on disk: nothing trains or plays again
    again = json.loads((out / "run.json").read_text())
    assert again["stage_seconds"]["train_dr"] < 5 and again["invocations"] == 2
    assert _table(out / "robustness.csv") == dr


def test_a_table_of_no_rows_is_its_header():
    from patrolrl.experiments.tables import table_md

    # reproduce robustness --sample 0 has no specialists: their table is the header alone
    assert table_md({}, columns=["MIA", "PA"]) == "| patroller | MIA | PA |\n|---|---|---|\n"
