"""Any attacker, from a file: `patrolrl evaluate --attackers-file FILE.py` plays a trained
patroller, unchanged, against a user's own models."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from patrolrl.cli.main import main
from patrolrl.errors import PatrolError
from patrolrl.game import attacker_names, load_attacker_file, unregister_attacker

ROOT = Path(__file__).resolve().parents[1]
USERS = """
from patrolrl.game import argmax_allowed, register_attacker

@register_attacker("LVA", "Least Value: the least valuable vertex")
def least_value(view):
    return argmax_allowed(-view.values, view.allowed)

@register_attacker("FAR", "the vertex farthest from the patroller, the slowest to reach")
def farthest(view):
    return argmax_allowed(view.dist - view.attack_times, view.allowed)
"""


@pytest.fixture
def users_file(tmp_path):
    path = tmp_path / "intruders.py"
    path.write_text(USERS)
    yield path
    for name in ("LVA", "FAR"):
        if name in attacker_names():
            unregister_attacker(name)


@pytest.mark.slow
def test_a_trained_patroller_plays_a_users_attackers(users_file, capsys):
    run = ROOT / "results/table1/runs/DR-PPO-belief"
    args = ["evaluate", "--patroller", str(run), "--episodes", "32", "--json", "--no-progress"]
    code = main([*args, "--attackers-file", str(users_file), "--attacker", "LVA,FAR,MIA"])
    assert code == 0
    cells = json.loads(capsys.readouterr().out)
    assert [c["attacker"] for c in cells] == ["LVA", "FAR", "MIA"]
    assert all(c["episodes"] == 32 for c in cells)
    # The same MIA cell as without the file: the policy and its games are unchanged.
    unregister_attacker("LVA"), unregister_attacker("FAR")
    assert main([*args, "--attacker", "MIA"]) == 0
    (alone,) = json.loads(capsys.readouterr().out)
    assert alone == cells[2]


@pytest.mark.slow
def test_a_run_trains_against_a_users_attackers_and_restarts_with_the_file(
    users_file, tmp_path, capsys, monkeypatch
):
    import patrolrl.cli.train_cmd as train_cmd

    restarts = []
    monkeypatch.setattr(train_cmd, "watch", lambda limit, again: restarts.append(again))
    tiny = tmp_path / "tiny.json"
    tiny.write_text(json.dumps({"num_envs": 8, "num_steps": 16, "num_minibatches": 2}))
    run = tmp_path / "run"
    args = ["train", "--vertices", "4", "--attackers", "MIA,LVA", "--steps", "256", "--out"]
    args += [str(run), "--config", str(tiny), "--no-progress"]
    assert main(args) == 2  # LVA is no model until its file is read
    assert "'LVA'" in capsys.readouterr().err and not run.exists()
    assert main([*args, "--attackers-file", str(users_file)]) == 0
    trained = json.loads((run / "config.json").read_text())["config"]
    # its game's models are the six and the file's, whatever is registered later
    assert trained["attacker"] == "MIA,LVA" and trained["models"][-2:] == ["LVA", "FAR"]
    # a restart by the watchdog reads the file again
    assert restarts[-1] == [
        *["train", "--resume", str(run), "--attackers-file", str(users_file), "--no-progress"]
    ]
    evaluate = ["evaluate", "--patroller", str(run), "--episodes", "8", "--json", "--no-progress"]
    assert main([*evaluate, "--attackers-file", str(users_file), "--attacker", "LVA"]) == 0
    (cell,) = json.loads(capsys.readouterr().out)
    assert cell["attacker"] == "LVA" and cell["episodes"] == 8


def test_all_takes_the_files_models_too(users_file):
    assert load_attacker_file(users_file) == ["LVA", "FAR"]
    assert attacker_names()[-2:] == ["LVA", "FAR"]


@pytest.mark.parametrize(
    "body, message",
    [
        (None, "no such file"),
        ("def broken(:\n", "SyntaxError"),
        ("raise RuntimeError('no network here')\n", "RuntimeError: no network here"),
        ("x = 1\n", "registers no attacker"),
    ],
)
def test_a_bad_attackers_file_is_one_line(tmp_path, capsys, body, message):
    path = tmp_path / "bad.py"
    if body is not None:
        path.write_text(body)
    assert main(["evaluate", "--attackers-file", str(path), "--episodes", "4"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--attackers-file" in err and message in err and str(path) in err
    assert len(err.splitlines()) == 1


def test_a_file_loaded_again_replaces_its_models_and_a_broken_edit_keeps_them(users_file):
    from patrolrl.game.attackers import attacker_set, code_digest, describe

    def lva():
        return attacker_set(["LVA"]).fns[0]

    assert load_attacker_file(users_file) == ["LVA", "FAR"]
    first, digest = lva(), code_digest([lva()])
    edited = USERS.replace("Least Value: the least valuable vertex", "Least Value, edited")
    users_file.write_text(edited.replace("-view.values", "-2.0 * view.values"))
    assert load_attacker_file(users_file) == ["LVA", "FAR"]  # not "already registered"
    assert describe("LVA") == "Least Value, edited" and lva() is not first
    assert code_digest([lva()]) != digest  # a cached program of the old one is not reused
    assert attacker_names()[-2:] == ["LVA", "FAR"]
    second = lva()
    users_file.write_text(edited + "\nraise RuntimeError('half-edited')\n")
    with pytest.raises(PatrolError, match="RuntimeError: half-edited"):
        load_attacker_file(users_file)
    # the models of the version before, as they were
    assert describe("LVA") == "Least Value, edited" and lva() is second
    assert attacker_names()[-2:] == ["LVA", "FAR"]
    # another file cannot take a name a file holds
    other = users_file.with_name("other.py")
    other.write_text(USERS)
    with pytest.raises(PatrolError, match="'LVA' is already registered"):
        load_attacker_file(other)
    assert lva() is second
