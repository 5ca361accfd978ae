"""`patrolrl replay`: the recording, the HTML player's file, GIF and MP4, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_cli import run

from patrolrl.experiments.record import record_games
from patrolrl.game import make_params
from patrolrl.game.replay import (
    IDLE_COLOURS,
    compact,
    embed_json,
    idleness_cap,
    idleness_level,
    idleness_ratios,
    idleness_rgb,
    idleness_ticks,
    render_html,
)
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


def test_the_idleness_scale_is_in_attack_times_and_separates_vertices(recording):
    ratios = idleness_ratios(recording)
    cap = idleness_cap(recording)
    # The cap is a round number of attack times that at most a tenth of the ratios pass.
    assert cap >= 2 and np.mean(ratios > cap) <= 0.1 and cap in (2, 3, 5, 10, 20, 30, 50, 100)
    assert np.mean(ratios > cap / 2) > 0.05  # not so high that every colour is light
    assert idleness_rgb(0.0, cap) == (255, 255, 204) and idleness_rgb(cap, cap) == (128, 0, 38)
    assert idleness_rgb(10 * cap, cap) == idleness_rgb(cap, cap)  # past the cap: the darkest
    levels = [idleness_level(x, cap) for x in np.linspace(0, cap, 50)]
    assert levels == sorted(levels) and levels[0] == 0 and levels[-1] == pytest.approx(1)
    ticks = idleness_ticks(cap)
    assert ticks[0] == 0 and 1 in ticks and ticks[-1] == cap
    # The page embeds the same scale.
    html = render_html(recording)
    data = json.loads(html.split('id="replay-data">', 1)[1].split("</script>", 1)[0])
    assert data["view"]["idleness_cap"] == cap
    assert data["view"]["idleness_colours"] == list(IDLE_COLOURS)
    assert data["view"]["idleness_ticks"] == ticks


def _near(pixels: np.ndarray, colour: str, tol: int = 40) -> int:
    rgb = np.array([int(colour[j : j + 2], 16) for j in (1, 3, 5)])
    return int(np.sum(np.abs(pixels.astype(int) - rgb).max(axis=-1) <= tol))


def test_gif_frames_have_vertex_labels_the_legend_and_the_scale(recording, tmp_path):
    from PIL import Image

    from patrolrl.game import animation

    g = max(range(len(recording["games"])), key=lambda g: recording["games"][g]["length"])
    one = dict(recording, games=[recording["games"][g]])
    out = animation.write_animation(one, tmp_path / "a.gif", fps=4, seconds_per_game=2)
    scene = animation.Scene(one, fps=4, seconds_per_game=2)
    gif = Image.open(out)
    assert gif.n_frames == len(scene.plan) == 8
    frame = len(scene.plan) - 2
    gif.seek(frame)
    image = np.asarray(gif.convert("RGB"))
    assert image.shape[1::-1] == scene.fig.canvas.get_width_height()
    scene.draw(frame)
    centres = scene.vertex_pixels()
    radius_px = scene.radius_pt * scene.fig.dpi / 72
    # Where the patroller, the attack's ring and the capture's ring are not in the way:
    _, tau, k = scene.plan[frame]
    game = one["games"][0]
    walker = scene.ax.transData.transform(np.asarray(scene.walker.get_data()).T)[0]
    walker[1] = image.shape[0] - walker[1]
    busy = {game["target"][k], game["pos"][k]}
    attack = np.asarray(one["instance"]["attack_times"])
    last = np.asarray(game["t"][k]) - np.asarray(game["idleness"][k])
    cap = idleness_cap(one)
    checked = 0
    for i, (cx, cy) in enumerate(centres):
        if i in busy or np.hypot(*(walker - (cx, cy))) < 2.5 * radius_px.max():
            continue
        r = radius_px[i]
        # The vertex's colour, off its label: the shared scale's colour of idleness / a.
        want = np.array(idleness_rgb((tau - last[i]) / attack[i], cap))
        got = image[int(round(cy - 0.7 * r)), int(round(cx))].astype(int)
        assert np.abs(got - want).max() <= 24, (i, got, want)
        # Its label: text pixels unlike the fill at the centre.
        box = image[int(cy) - 3 : int(cy) + 4, int(cx) - 3 : int(cx) + 4].astype(int)
        assert np.abs(box - want).max(axis=-1).max() > 80, f"vertex {i} has no label"
        checked += 1
    assert checked >= 6, checked
    assert [t.get_text() for t in scene.labels] == [str(i) for i in range(10)]
    # The legend: its marks in the frame, and what they mean.
    x0, y0, x1, y1 = scene.legend.get_window_extent().extents
    h = image.shape[0]
    legend = image[int(h - y1) : int(h - y0), int(x0) : int(x1)]
    for colour in (animation.PATROLLER, animation.ATTACK, animation.CAPTURE):
        assert _near(legend, colour) >= 8, colour
    texts = " | ".join(t.get_text() for t in scene.legend.get_texts())
    for words in ("patroller", "attack under way", "capture", "value"):
        assert words in texts
    # The colour bar: in attack times, on the page's ticks.
    assert "attack time" in scene.bar.get_title()
    labels = [t.get_text() for t in scene.bar.get_xticklabels()]
    assert labels[0] == "0" and labels[-1] == f"\u2265{cap:g}"
    animation.plt.close(scene.fig)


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


@pytest.mark.slow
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


def test_a_team_gif_draws_each_patroller_in_its_colour(tmp_path):
    from matplotlib.colors import to_rgb
    from PIL import Image

    from patrolrl.game import animation
    from patrolrl.patrollers.team import mip_team

    inst = generate_instance(10, 0)
    params = make_params(inst, "MIA", patrollers=2, horizon=30)
    rec = record_games(mip_team, params, inst, 1, 0, "MI-P x2", "MIA")
    out = animation.write_animation(rec, tmp_path / "team.gif", fps=4, seconds_per_game=2)
    scene = animation.Scene(rec, fps=4, seconds_per_game=2)
    assert len(scene.team_walkers) == 2 and scene.walker.get_data()[0] == []
    gif = Image.open(out)
    frame = len(scene.plan) - 1
    gif.seek(frame)
    image = np.asarray(gif.convert("RGB")).astype(int)
    scene.draw(frame)
    scene.fig.canvas.draw()  # settles the axes' limits, as the writer's frames have them
    for walker, colour in zip(scene.team_walkers, animation.TEAM_COLOURS, strict=False):
        x, y = scene.ax.transData.transform(np.asarray(walker.get_data()).T)[0]
        got = image[int(round(image.shape[0] - y)), int(round(x))]
        assert np.abs(got - np.array(to_rgb(colour)) * 255).max() < 40
