"""The command line: each command works, and bad input gives one line and a non-zero exit."""

from __future__ import annotations

import json

import pytest

from patrolrl.cli.main import main
from patrolrl.instances import load_instance_json


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_instance_new_show_convert(tmp_path, capsys):
    f = tmp_path / "i.json"
    code, _, _ = run(capsys, "instance", "new", "--vertices", "7", "--seed", "3", "--out", str(f))
    assert code == 0 and load_instance_json(f).num_vertices == 7
    code, out, _ = run(
        capsys, "instance", "show", str(f), "--json", "--plot", str(tmp_path / "i.png")
    )
    assert code == 0 and json.loads(out)["vertices"] == 7
    assert (tmp_path / "i.png").stat().st_size > 1000
    g = tmp_path / "grid.json"
    code, _, _ = run(capsys, "instance", "convert", "grid", "--seed", "1", "--out", str(g))
    assert code == 0 and load_instance_json(g).num_vertices == 25


@pytest.mark.slow
def test_evaluate_json_and_table(tmp_path, capsys):
    code, out, _ = run(
        capsys,
        "evaluate",
        "--vertices",
        "5",
        "--instance-seed",
        "1",
        "--attacker",
        "all",
        "--episodes",
        "50",
        "--seed",
        "2",
        "--json",
        "--no-progress",
    )
    assert code == 0
    rows = json.loads(out)
    assert [r["attacker"] for r in rows] == ["MIA", "AIA", "MISA", "SIA", "MVA", "PA"]
    keys = {
        "patroller",
        "attacker",
        "episodes",
        "mean_return",
        "stderr",
        "mean_captures",
        "mean_length",
        "first_catch_rate",
        "captures_given_first",
        "mean_idleness",
        "worst_idleness",
    }
    assert all(set(r) == keys and r["episodes"] == 50 and r["patroller"] == "MI-P" for r in rows)
    for r in rows:
        assert r["mean_return"] == pytest.approx(5 * r["mean_captures"])
        assert r["mean_length"] >= 1
        # Every game with a capture caught its first attack: the two figures give the mean.
        assert r["first_catch_rate"] * r["captures_given_first"] == pytest.approx(
            r["mean_captures"]
        )
    # Same seed, same numbers.
    assert (
        json.loads(
            run(
                capsys,
                "evaluate",
                "--vertices",
                "5",
                "--instance-seed",
                "1",
                "--episodes",
                "50",
                "--seed",
                "2",
                "--json",
                "--no-progress",
            )[1]
        )
        == rows
    )
    code, out, _ = run(
        capsys,
        "evaluate",
        "--vertices",
        "5",
        "--patroller",
        "random",
        "--attacker",
        "MIA,PA",
        "--episodes",
        "20",
        "--no-progress",
    )
    assert code == 0 and "Random" in out and "PA" in out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["evaluate", "--episodes", "0"], "--episodes"),
        (["evaluate", "--episodes", "abc"], "--episodes"),
        (["evaluate", "--attacker", "XYZ"], "--attacker"),
        (["evaluate", "--patroller", "nobody"], "--patroller"),
        (["evaluate", "--instance", "missing.json"], "missing.json"),
        (["evaluate", "--instance", "x.json", "--vertices", "4"], "--instance"),
        (["evaluate", "--no-such-option"], "--no-such-option"),
        (["instance", "new", "--vertices", "1", "--out", "x.json"], "--vertices"),
        (["instance", "new", "--topology", "ring", "--out", "x.json"], "--topology"),
        (["instance", "show", "atlantis"], "atlantis"),
    ],
)
def test_bad_input_is_one_line(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code != 0
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err


def test_bad_instance_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps(
            {
                "edges": [[0, 1, 1.0]],
                "values": [1, 1],
                "attack_times": [1, 1],
                "deadlines": [100],
                "subset": [0],
                "preference": [0.5, 0.4],
            }
        )
    )
    code, _, err = run(capsys, "evaluate", "--instance", str(bad))
    assert code == 2 and str(bad) in err and "preference sums to 0.9" in err


@pytest.mark.slow
def test_train_evaluate_plot_from_the_command_line(tmp_path, capsys):
    cfg = tmp_path / "tiny.json"
    cfg.write_text(
        json.dumps(
            {
                "num_envs": 8,
                "num_steps": 16,
                "num_minibatches": 2,
                "update_epochs": 1,
                "horizon": 40,
            }
        )
    )
    run_dir = tmp_path / "run"
    code, _, err = run(
        capsys,
        "train",
        "--vertices",
        "4",
        "--attacker",
        "MIA",
        "--steps",
        "512",
        "--config",
        str(cfg),
        "--out",
        str(run_dir),
        "--no-progress",
    )
    assert code == 0, err
    saved = json.loads((run_dir / "config.json").read_text())
    assert saved["config"]["num_envs"] == 8 and saved["config"]["total_steps"] == 512
    assert saved["command"].startswith("patrolrl ")
    code, out, err = run(
        capsys,
        "evaluate",
        "--patroller",
        str(run_dir),
        "--episodes",
        "10",
        "--attacker",
        "MIA,PA",
        "--json",
        "--no-progress",
    )
    assert code == 0, err
    rows = json.loads(out)
    assert [r["attacker"] for r in rows] == ["MIA", "PA"] and rows[0]["patroller"] == "run"
    code, _, err = run(capsys, "plot", "curves", str(run_dir), "--out", str(tmp_path / "c.png"))
    assert code == 0 and (tmp_path / "c.png").stat().st_size > 10_000
    # A finished run cannot be resumed, an existing one not overwritten.
    code, _, err = run(capsys, "train", "--resume", str(run_dir), "--no-progress")
    assert code == 2 and "has finished" in err
    code, _, err = run(capsys, "train", "--vertices", "4", "--out", str(run_dir), "--no-progress")
    assert code == 2 and "already holds a run" in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["train", "--vertices", "4", "--attacker", "FOO", "--out", "x"], "--attacker"),
        (["train", "--resume", "/nonexistent/run"], "not a run directory"),
        (["train", "--vertices", "4"], "--out"),
        (["train", "--preset", "fast", "--out", "x"], "--preset"),
        (["train", "--config", "/nonexistent.json", "--out", "x"], "--config"),
        (["train", "--vertices", "4", "--dr-temperature", "-1", "--out", "x"], "--dr-temperature"),
        (["train", "--vertices", "4", "--dr-floor", "1.5", "--out", "x"], "--dr-floor"),
        (["reproduce", "table1", "--instance-seeds", "0,a", "--out", "x"], "--instance-seeds"),
        (["reproduce", "table1", "--skip", "BR,FOO", "--out", "x"], "--skip"),
        (["reproduce", "table1", "--unseen", "Z-SECOND,NOPE", "--out", "x"], "--unseen: unknown"),
        (["reproduce", "table1", "--specialist-obs", "x", "--out", "x"], "--specialist-obs"),
        (["plot", "curves", "/nonexistent", "--out", "x.png"], "/nonexistent"),
    ],
)
def test_bad_training_input_is_one_line(capsys, argv, needle):
    code, _, err = run(capsys, *argv)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and needle in lines[0], err
