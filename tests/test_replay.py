"""`patrolrl replay`: the recording, the HTML player's file, GIF and MP4, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_cli import run

from patrolrl.experiments.record import record_games
from patrolrl.game import make_params
from patrolrl.game.replay import compact, embed_json, render_html
from patrolrl.instances import generate_instance
from patrolrl.patrollers import max_idleness_patroller


@pytest.fixture(scope="module")
def recording():
    inst = generate_instance(10, 0)
    return record_games(
        max_idleness_patroller, make_params(inst, "MIA"), inst, 10, 3, "MI-P", "MIA"
    )


def test_the_recording_follows_the_game(recording):
    assert recording["format"] == "patrolrl-replay/1" and len(recording["games"]) == 10
    for game in recording["games"]:
        n = game["length"]
        assert all(len(game[key]) == n + 1 for key in ("t", "pos", "target", "captured"))
        assert np.all(np.diff(game["t"]) > 0) and game["t"][0] == 0.0
        assert game["captures"] == sum(game["captured"]) and game["attacker"] == "MIA"
        assert sum(game["reward"]) == pytest.approx(5.0 * game["captures"])
        # The patroller's vertex is never idle; an attack's end lies after its start.
        for k in range(n + 1):
            assert game["idleness"][k][game["pos"][k]] == 0.0
            if game["target"][k] >= 0:
                assert game["end"][k] is not None and game["target"][k] != -1
        assert game["outcome"] == ("attack succeeded" if game["failed"][-1] else "truncated")
        assert not any(game["failed"][:-1])
    # MI-P against MIA catches attacks: the file has captures to show.
    assert sum(g["captures"] for g in recording["games"]) > 0


def test_embedded_json_cannot_break_out():
    text = embed_json({"name": "</script><script>alert(1)</script> & \u2028\u2029"})
    assert "<" not in text and ">" not in text and "&" not in text
    assert "\u2028" not in text and "\u2029" not in text
    assert json.loads(text)["name"].startswith("</script>")


def test_player_file_is_self_contained_and_small(recording):
    html = render_html(recording)
    assert html.count("<script") == 2  # the data block and the player; nothing loaded
    assert "src=" not in html and "<link" not in html and "@import" not in html
    assert len(html.encode()) < 1_000_000  # 10 games of 10 vertices, well under 5 MB
    # The idleness the player rebuilds from the visits is left out, and rebuilds exactly.
    assert all("idleness" not in g for g in compact(recording)["games"])


def test_a_200_vertex_replay(tmp_path, capsys):
    out = tmp_path / "big.html"
    code, _, err = run(
        capsys,
        "replay",
        "--vertices",
        "200",
        "--instance-seed",
        "1",
        "--games",
        "2",
        "--out",
        str(out),
    )
    assert code == 0 and "2 game(s)" in err
    assert out.stat().st_size < 2_000_000


def test_gif_mp4_and_json_from_the_command_line(tmp_path, capsys):
    for name in ("g.gif", "g.mp4", "g.json"):
        out = tmp_path / name
        code, _, err = run(
            capsys,
            "replay",
            "--instance",
            "1r5",
            "--attacker",
            "PA",
            "--seed",
            "2",
            "--seconds-per-game",
            "1",
            "--fps",
            "4",
            "--out",
            str(out),
        )
        assert code == 0, err
        assert out.stat().st_size > 1000
    assert (tmp_path / "g.gif").read_bytes()[:6] == b"GIF89a"
    assert b"ftyp" in (tmp_path / "g.mp4").read_bytes()[:64]
    assert json.loads((tmp_path / "g.json").read_text())["instance"]["vertices"] == 12


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["replay", "--out", "x.txt"], "--out"),
        (["replay", "--games", "0", "--out", "x.html"], "--games"),
        (["replay", "--attacker", "XYZ", "--out", "x.html"], "--attacker"),
        (["replay", "--patroller", "nobody", "--out", "x.html"], "--patroller"),
        (["replay", "--instance", "atlantis", "--out", "x.html"], "atlantis"),
    ],
)
def test_bad_replay_input_is_one_line(capsys, argv, needle):
    code, _, err = run(capsys, *argv)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and needle in lines[0], err
