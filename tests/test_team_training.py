"""A learned team (SPEC section 7): one shared MLP acting for each patroller in turn, trained
by the same trainer, then evaluated and replayed as a team."""

from __future__ import annotations

import json

import pytest

from patrolrl.cli.main import main
from patrolrl.errors import PatrolError
from patrolrl.training.config import TrainConfig

TINY = [
    "--steps",
    "2048",
    "--attacker",
    "dr",
    "--vertices",
    "6",
    "--no-progress",
    "--config",
]


def test_a_team_config_refuses_what_a_team_does_not_train_with():
    TrainConfig(patrollers=2).validate()  # the recommended blocks, belief included
    TrainConfig(patrollers=2, policy="gnn").validate()  # one graph network for the team
    TrainConfig(patrollers=4, policy="gnn", instances="8:0-3", team_sizes=(2, 4)).validate()
    TrainConfig(patrollers=2, init="runs/team").validate()  # --init (run.init_source checks it)
    for other in ({"policy": "gru"}, {"teachers": ("runs/PPO-MIA",)}):
        with pytest.raises(PatrolError, match="team"):
            TrainConfig(patrollers=2, **other).validate()
    for sizes in ((2, 3), (1, 4)):  # the largest is patrollers; each a team
        with pytest.raises(PatrolError, match="team_sizes"):
            TrainConfig(patrollers=4, team_sizes=sizes).validate()
    with pytest.raises(PatrolError, match="patrollers"):
        TrainConfig(patrollers=0).validate()


@pytest.mark.slow
def test_train_evaluate_and_replay_a_team(tmp_path, capsys):
    settings = tmp_path / "tiny.json"
    settings.write_text(
        json.dumps({"num_envs": 8, "num_steps": 16, "num_minibatches": 2, "horizon": 40})
    )
    run = tmp_path / "team"
    argv = ["train", "--patrollers", "3", "--out", str(run), *TINY, str(settings)]
    assert main(argv) == 0
    config = json.loads((run / "config.json").read_text())["config"]
    assert (config["patrollers"], config["belief"], config["last_capture"]) == (3, True, True)
    capsys.readouterr()
    # Evaluated as it was trained (a team of 3), or in another team of 2 or more.
    for extra, label in (([], "x3"), (["--patrollers", "2"], "x2")):
        argv = [
            "evaluate",
            "--patroller",
            str(run),
            "--episodes",
            "4",
            "--json",
            "--no-progress",
            "--attacker",
            "MIA,PA",
            *extra,
        ]
        assert main(argv) == 0
        cells = json.loads(capsys.readouterr().out)
        assert [c["attacker"] for c in cells] == ["MIA", "PA"]
        assert all(c["patroller"].endswith(label) for c in cells)
    # Not alone: its observation is the team's.
    assert main(["evaluate", "--patroller", str(run), "--patrollers", "1"]) == 2
    assert "trained in a team of 3" in capsys.readouterr().err
    # --init: a team run starts from another team run of any size (the team observation does
    # not depend on N), never from a lone one nor a lone one from a team's.
    tuned = ["train", "--init", str(run), *TINY, str(settings)]
    assert main([*tuned, "--patrollers", "2", "--out", str(tmp_path / "tuned")]) == 0
    assert json.loads((tmp_path / "tuned" / "config.json").read_text())["config"]["init"]
    assert main([*tuned, "--patrollers", "1", "--out", str(tmp_path / "bad")]) == 2
    assert "plays a team, not in a team of 1" in capsys.readouterr().err
    # In `reproduce teams` beside a baseline, as a team (not alone); its cells are its policy's.
    table = tmp_path / "table"
    argv = ["reproduce", "teams", "--out", str(table), "--instances", "6:0", "--patrollers"]
    argv += ["1,2", "--strategies", "cyclic", "--run", f"learned={run}", "--episodes", "4"]
    assert main([*argv, "--no-progress"]) == 0
    (summary,) = json.loads((table / "summary.json").read_text()).values()
    assert set(summary["learned"]) == {"2"} and set(summary["Cyclic"]) == {"1", "2"}
    record = json.loads((table / "run.json").read_text())
    assert record["runs"] == {"learned": str(run)} and len(record["skipped"]) == 1
    assert record["skipped"][0].startswith("learned on ") and record["skipped"][0].endswith("N = 1")
    assert main([*argv, "--run", f"Cyclic={run}", "--no-progress"]) == 2
    assert "'Cyclic' is a baseline's name" in capsys.readouterr().err
    (cell,) = (table / "cells").glob("*run-learned-N2*")
    from patrolrl.experiments.stages import policy_digest

    assert json.loads(cell.read_text())["policy"] == policy_digest(run)
    # --train-steps trains the strategy 'learned' at each N (the programs of the runs above).
    trained = tmp_path / "trained"
    trains = ["reproduce", "teams", "--out", str(trained), "--instances", "6:0", "--patrollers"]
    trains += ["2,3", "--strategies", "none", "--episodes", "4", "--no-progress"]
    trains += ["--train-steps", "2048", "--train-config", str(settings)]
    assert main(trains) == 0
    (summary,) = json.loads((trained / "summary.json").read_text()).values()
    assert set(summary) == {"learned"} and set(summary["learned"]) == {"2", "3"}
    for n in (2, 3):
        config = json.loads(
            (trained / "runs" / f"delaunay-6-seed0-N{n}" / "config.json").read_text()
        )
        assert config["config"]["patrollers"] == n and config["config"]["horizon"] == 40
    stamps = {p: p.stat().st_mtime_ns for p in (trained / "runs").rglob("policy.msgpack")}
    assert main(trains) == 0  # a rerun keeps the finished runs and their cells
    assert {p: p.stat().st_mtime_ns for p in (trained / "runs").rglob("policy.msgpack")} == stamps
    assert "train" in json.loads((trained / "run.json").read_text())["stage_seconds"]
    capsys.readouterr()
    assert main([*trains, "--run", f"learned={run}"]) == 2
    assert "'learned' is the trained team's name" in capsys.readouterr().err
    # Runs under one name are one strategy trained at each size: at each N, its run of N.
    pair = trained / "runs" / "delaunay-6-seed0-N2"
    per_size = tmp_path / "per_size"
    argv = ["reproduce", "teams", "--out", str(per_size), "--instances", "6:0", "--patrollers"]
    argv += ["1,2,3", "--strategies", "none", "--episodes", "4", "--no-progress"]
    argv += ["--run", f"each={pair}", "--run", f"each={run}"]
    assert main(argv) == 0
    (summary,) = json.loads((per_size / "summary.json").read_text()).values()
    assert set(summary) == {"each"} and set(summary["each"]) == {"2", "3"}
    for n, source in ((2, pair), (3, run)):
        (cell,) = (per_size / "cells").glob(f"*run-each-N{n}-*")
        assert json.loads(cell.read_text())["policy"] == policy_digest(source)
    record = json.loads((per_size / "run.json").read_text())
    assert record["runs"] == {"each": [str(pair), str(run)]}
    assert record["skipped"] == ["each on delaunay-6-seed0, N = 1"]
    capsys.readouterr()
    assert main([*argv, "--run", f"each={tmp_path / 'tuned'}"]) == 2  # two runs of 2
    assert "were both trained in a team of 2" in capsys.readouterr().err
    out = tmp_path / "team.json"
    argv = ["replay", "--patroller", str(run), "--games", "1", "--horizon", "20", "--out", str(out)]
    assert main(argv) == 0
    game = json.loads(out.read_text())["games"][0]
    assert len(game["team"]["positions"][0]) == 3


@pytest.mark.slow
def test_a_graph_network_team_with_sparse_messages_trains_and_plays_in_another_size(
    tmp_path, capsys
):
    """``--patrollers N --policy gnn --gnn-degree D``: one graph network for every patroller,
    each on its own view with its teammates as vertex features, its messages over each
    vertex's edges; it plays any team of 2 or more. A table too small for the map, or the
    option without the graph network, is one line."""
    settings = tmp_path / "tiny.json"
    small = {"num_envs": 8, "num_steps": 16, "num_minibatches": 2, "horizon": 40}
    settings.write_text(json.dumps({**small, "update_epochs": 1, "gnn_width": 8}))
    run = tmp_path / "team"
    argv = ["train", "--patrollers", "2", "--policy", "gnn", "--steps", "256", "--attacker"]
    argv += ["dr", "--vertices", "7", "--no-progress", "--config", str(settings)]
    assert main([*argv, "--gnn-degree", "6", "--out", str(run)]) == 0
    config = json.loads((run / "config.json").read_text())["config"]
    assert (config["patrollers"], config["policy"], config["gnn_degree"]) == (2, "gnn", 6)
    capsys.readouterr()
    play = ["evaluate", "--patroller", str(run), "--episodes", "4", "--json", "--no-progress"]
    assert main([*play, "--attacker", "MIA", "--patrollers", "3"]) == 0
    (cell,) = json.loads(capsys.readouterr().out)
    assert cell["patroller"].endswith("x3") and cell["episodes"] == 4
    assert main([*argv, "--gnn-degree", "1", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "graph_degree: vertex" in err and "Traceback" not in err
    mlp = [a if a != "gnn" else "mlp" for a in argv]
    assert main([*mlp, "--gnn-degree", "2", "--out", str(tmp_path / "mlp")]) == 2
    assert "gnn_degree" in capsys.readouterr().err


@pytest.mark.slow
def test_one_graph_network_trains_across_maps_and_team_sizes(tmp_path, capsys):
    """``--patrollers 2,3 --instances ... --policy gnn``: each game draws a map and a team
    size (a team of two is padded to three, its third never playing); the policy then plays
    a map and a team size it never trained on."""
    from patrolrl.training.policy import read_run
    from patrolrl.training.run import training_params

    settings = tmp_path / "tiny.json"
    small = {"num_envs": 8, "num_steps": 16, "num_minibatches": 2, "horizon": 40}
    settings.write_text(json.dumps({**small, "update_epochs": 1, "gnn_width": 8}))
    run = tmp_path / "across"
    argv = ["train", "--policy", "gnn", "--instances", "6-7:0", "--steps", "256", "--attacker"]
    argv += ["dr", "--no-progress", "--config", str(settings), "--out", str(run)]
    assert main([*argv, "--patrollers", "3,2"]) == 0
    config, _ = read_run(run)
    assert (config.patrollers, config.team_sizes) == (3, (2, 3))
    params = training_params(config, None)  # two maps, each with both team sizes
    assert params.team_size.tolist() == [2, 3, 2, 3] and params.num_vertices == 7
    capsys.readouterr()
    play = ["evaluate", "--patroller", str(run), "--episodes", "4", "--json", "--no-progress"]
    assert main([*play, "--attacker", "MIA", "--vertices", "9", "--patrollers", "4"]) == 0
    (cell,) = json.loads(capsys.readouterr().out)
    assert cell["patroller"].endswith("x4") and cell["episodes"] == 4
    assert main([*argv, "--patrollers", "1,2"]) == 2
    err = capsys.readouterr().err
    assert "--patrollers: one team size of at least 1, or several sizes of at least 2" in err
