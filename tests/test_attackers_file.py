"""Any attacker, from a file: `patrolrl evaluate --attackers-file FILE.py` plays a trained
patroller, unchanged, against a user's own models."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from patrolrl.cli.main import main
from patrolrl.game import attacker_names, unregister_attacker
from patrolrl.game.attackers import load_attacker_file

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
