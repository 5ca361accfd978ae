"""The HTML replay player in a real browser (Playwright with Debian's chromium).

Skipped where Playwright or a chromium is missing, unless ``PATROLRL_REQUIRE_BROWSER=1``
(set by ``.ci/run``, which installs both), where a missing browser is a failure.
"""

from __future__ import annotations

import os
import shutil

import pytest

from patrolrl.experiments.record import record_games
from patrolrl.game import make_params
from patrolrl.game.replay import idleness_cap, idleness_rgb, write_html
from patrolrl.instances import generate_instance
from patrolrl.patrollers import max_idleness_patroller

REQUIRED = os.environ.get("PATROLRL_REQUIRE_BROWSER") == "1"
CHROMIUM = os.environ.get("PATROLRL_CHROMIUM") or shutil.which("chromium")

try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover - depends on the machine
    sync_playwright = None

if not REQUIRED and (sync_playwright is None or CHROMIUM is None):
    pytest.skip("Playwright or chromium is not installed", allow_module_level=True)

EVIL = "</script><script>alert(1)</script>"


@pytest.fixture(scope="module")
def browser():
    assert sync_playwright is not None, "PATROLRL_REQUIRE_BROWSER=1 but Playwright is missing"
    assert CHROMIUM is not None, "PATROLRL_REQUIRE_BROWSER=1 but chromium is missing"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def player(tmp_path_factory):
    inst = generate_instance(10, 0)
    inst = _renamed(inst, EVIL)
    rec = record_games(max_idleness_patroller, make_params(inst, "MIA"), inst, 4, 3, "MI-P", "MIA")
    path = tmp_path_factory.mktemp("replay") / "replay.html"
    write_html(rec, path)
    return path, rec


@pytest.fixture(scope="module")
def long_player(tmp_path_factory):
    """Ten games, of which some run long enough for the one-minute default speed."""
    inst = generate_instance(10, 0)
    rec = record_games(max_idleness_patroller, make_params(inst, "MIA"), inst, 10, 3, "MI-P", "MIA")
    path = tmp_path_factory.mktemp("replay") / "long.html"
    write_html(rec, path)
    return path, rec


def _renamed(inst, name):
    from patrolrl.instances import make_instance

    return make_instance(
        edges=inst.edges,
        values=inst.values,
        attack_times=inst.attack_times,
        deadlines=inst.deadlines,
        subset=inst.subset,
        preference=inst.preference,
        coords=inst.coords,
        name=name,
    )


def _open(browser, path, width=1280, height=800):
    page = browser.new_page(viewport={"width": width, "height": height})
    problems: list[str] = []
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(str(e)))
    page.on("dialog", lambda d: (problems.append(f"dialog: {d.message}"), d.dismiss()))
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(path.as_uri())
    page.wait_for_function("window.patrolReplay !== undefined")
    return page, problems, requests


@pytest.mark.parametrize(
    "viewport", [(1280, 800), (390, 844), (375, 740)], ids=["desktop", "phone", "small-phone"]
)
def test_loads_without_errors_or_network(browser, player, viewport):
    path, _ = player
    page, problems, requests = _open(browser, path, *viewport)
    assert problems == []
    assert requests == [path.as_uri()]  # nothing but the file itself
    for control in ("btn-play", "btn-back", "btn-forward", "scrubber", "speed", "game-select"):
        assert page.get_attribute(f"#{control}", "aria-label")
    # Nothing overflows a phone's width.
    width = page.evaluate("document.documentElement.scrollWidth")
    assert width <= viewport[0] + 1
    page.close()


def test_play_advances_the_step_counter(browser, player):
    page, problems, _ = _open(browser, player[0])
    assert page.text_content("#step-counter").startswith("0 /")
    page.select_option("#speed", "16")
    page.click("#btn-play")
    page.wait_for_function("window.patrolReplay.step() > 0", timeout=10_000)
    page.keyboard.press(" ")  # space pauses
    assert page.evaluate("window.patrolReplay.playing()") is False
    assert not page.text_content("#step-counter").startswith("0 /")
    assert problems == []
    page.close()


def test_stepping_puts_the_patroller_where_the_data_says(browser, player):
    page, _, _ = _open(browser, player[0])
    _, rec = player
    pos = rec["games"][0]["pos"]
    k = min(7, len(pos) - 1)
    for _ in range(k):
        page.keyboard.press("ArrowRight")
    assert page.evaluate("window.patrolReplay.step()") == k
    vertex = int(page.get_attribute("#patroller", "data-vertex"))
    assert vertex == pos[k]
    circle = page.locator(f"circle.vertex[data-vertex='{pos[k]}']")
    for axis in ("cx", "cy"):
        a = float(page.get_attribute("#patroller", axis))
        assert a == pytest.approx(float(circle.get_attribute(axis)))
    page.keyboard.press("ArrowLeft")
    assert page.evaluate("window.patrolReplay.step()") == k - 1
    page.click("#btn-forward")
    assert page.evaluate("window.patrolReplay.step()") == k
    page.close()


def test_game_selector_switches_games(browser, player):
    page, _, _ = _open(browser, player[0])
    _, rec = player
    page.select_option("#game-select", "2")
    assert page.evaluate("window.patrolReplay.game()") == 2
    assert page.text_content("#info-game") == "3 of 4"
    n = len(rec["games"][2]["t"]) - 1
    assert page.text_content("#step-counter") == f"0 / {n}"
    page.close()


def test_a_capture_is_shown(browser, player):
    page, _, _ = _open(browser, player[0])
    _, rec = player
    g, k = next(
        (g, k) for g, game in enumerate(rec["games"]) for k, c in enumerate(game["captured"]) if c
    )
    page.select_option("#game-select", str(g))
    page.evaluate(f"window.patrolReplay.setStep({k})")
    assert page.get_attribute(".capture-flash", "visibility") == "visible"
    assert int(page.text_content("#info-captures")) == sum(rec["games"][g]["captured"][: k + 1])
    page.close()


def test_an_instance_name_cannot_run_script(browser, player):
    page, problems, _ = _open(browser, player[0])
    assert problems == []  # no alert() dialog, no error
    assert EVIL in page.text_content("#subtitle")  # shown as text
    assert page.evaluate("document.scripts.length") == 2
    page.close()


def test_the_legend_explains_the_marks(browser, player):
    page, problems, _ = _open(browser, player[0])
    _, rec = player
    legend = page.locator("#legend")
    assert legend.is_visible()
    text = {
        item: page.text_content(f"#legend-{item}")
        for item in ("patroller", "attack", "capture", "value", "idleness")
    }
    assert "patroller" in text["patroller"]
    assert "attack under way" in text["attack"] and "time left" in text["attack"]
    assert "capture" in text["capture"]
    values = rec["instance"]["values"]
    assert "value" in text["value"] and f"{min(values):.2f}" in text["value"]
    assert f"{max(values):.2f}" in text["value"]
    assert "idleness" in text["idleness"] and "attack time" in text["idleness"]
    # The legend's marks are drawn as on the map.
    colour = "window.getComputedStyle(document.querySelector('{}'))['{}']"
    assert page.evaluate(colour.format("#legend-patroller circle", "fill")) == page.evaluate(
        colour.format("#patroller", "fill")
    )
    assert page.evaluate(colour.format("#legend-attack circle", "stroke")) == page.evaluate(
        colour.format("#attack-ring", "stroke")
    )
    # The colour bar is labelled in attack times, from 0 to the cap.
    ticks = page.locator("#idle-bar .bar-tick").all_text_contents()
    cap = idleness_cap(rec)
    assert ticks[0] == "0" and ticks[-1] == f"\u2265{cap:g}" and "1" in ticks
    assert page.evaluate("window.patrolReplay.idlenessCap") == cap
    assert problems == []
    page.close()


def _fills(page, rec):
    """Every vertex's fill at every transition of every game, as the page draws it."""
    return page.evaluate(
        """() => {
          const r = window.patrolReplay, out = [];
          r.data.games.forEach((gm, g) => {
            r.setGame(g);
            const rows = [];
            for (let k = 0; k < gm.t.length; k++) {
              r.setStep(k);
              rows.push([...document.querySelectorAll("circle.vertex")].map(
                (c) => c.getAttribute("fill")));
            }
            out.push(rows);
          });
          return out;
        }"""
    )


def test_idleness_colour_separates_vertices_in_attack_times(browser, player):
    page, _, _ = _open(browser, player[0])
    _, rec = player
    cap = idleness_cap(rec)
    attack = rec["instance"]["attack_times"]
    fills = _fills(page, rec)
    flat = [fill for rows in fills for row in rows for fill in row]
    # Few vertices sit at the darkest colour, whatever the scale.
    darkest = min(set(flat), key=lambda f: sum(int(c) for c in f[4:-1].split(",")))
    assert flat.count(darkest) / len(flat) < 0.15
    assert darkest == f"rgb{idleness_rgb(cap, cap)}".replace(" ", "")
    # The page's colour is the shared scale's colour of idleness / attack time.
    for game, rows in zip(rec["games"], fills, strict=True):
        for idle, row in zip(game["idleness"], rows, strict=True):
            for i, fill in enumerate(row):
                want = idleness_rgb(idle[i] / attack[i], cap)
                got = tuple(int(c) for c in fill[4:-1].split(","))
                assert max(abs(a - b) for a, b in zip(got, want, strict=True)) <= 1
    # A late transition shows many colours.
    longest = max(range(len(fills)), key=lambda g: len(fills[g]))
    late = fills[longest][-1]
    assert len(set(late)) >= 0.7 * len(late)
    page.close()


def test_the_captures_plot_has_axes(browser, player):
    page, _, _ = _open(browser, player[0])
    _, rec = player
    g = max(range(len(rec["games"])), key=lambda g: rec["games"][g]["captures"])
    page.select_option("#game-select", str(g))
    game = rec["games"][g]

    def ticks(axis):
        texts = page.locator(f"#plot-{axis}-axis text.tick")
        values = [float(t.get_attribute("data-value")) for t in texts.all()]
        boxes = [t.bounding_box() for t in texts.all()]
        return values, boxes

    xs, xboxes = ticks("x")
    assert len(xs) >= 3 and xs[0] == 0 and xs == sorted(xs)
    assert game["t"][-1] / 2 < xs[-1] <= game["t"][-1] + 1e-6
    assert [b["x"] for b in xboxes] == sorted(b["x"] for b in xboxes)
    ys, yboxes = ticks("y")
    assert len(ys) >= 2 and ys[0] == 0 and ys[-1] >= game["captures"]
    assert all(y == int(y) for y in ys)  # captures are counted
    assert [b["y"] for b in yboxes] == sorted((b["y"] for b in yboxes), reverse=True)
    assert all(b["height"] >= 8 for b in xboxes + yboxes)  # readable, not squashed
    labels = page.locator("#plot .axis-label").all_text_contents()
    assert "game time" in labels and "captures" in labels
    page.close()


def test_a_phone_shows_the_controls_and_the_map_above_the_fold(browser, player):
    width, height = 390, 844
    page, problems, _ = _open(browser, player[0], width, height)
    for sel in (
        "#graph",
        "#game-select",
        "#btn-back",
        "#btn-play",
        "#btn-forward",
        "#speed",
        "#scrubber",
    ):
        box = page.locator(sel).bounding_box()
        assert box is not None and box["y"] >= 0 and box["x"] >= 0, sel
        assert box["y"] + box["height"] <= height, f"{sel} is below the fold: {box}"
        assert box["x"] + box["width"] <= width + 0.5, sel
        if sel != "#graph":
            assert box["height"] >= 44 and box["width"] >= 44, f"{sel} is too small: {box}"
    assert page.locator("#graph").bounding_box()["height"] >= 200  # the map, not a sliver
    assert page.evaluate("document.documentElement.scrollWidth") <= width
    assert problems == []
    page.close()


def test_the_default_speed_plays_a_game_in_about_a_minute(browser, long_player):
    page, problems, _ = _open(browser, long_player[0])
    _, rec = long_player
    m = rec["instance"]["mean_distance"]
    g = max(range(len(rec["games"])), key=lambda g: rec["games"][g]["t"][-1])
    t_end = rec["games"][g]["t"][-1]
    assert t_end / 60 > m  # long enough that the minute, not the slowest speed, decides
    page.select_option("#game-select", str(g))
    assert page.evaluate("window.patrolReplay.speed()") == pytest.approx(t_end / 60)
    selected = "document.querySelector('#speed').selectedOptions[0].textContent"
    assert page.evaluate(selected).startswith("1x") and "1:00" in page.evaluate(selected)
    # Played, the game time runs at t_end / 60 per second.
    page.click("#btn-play")
    page.wait_for_timeout(200)
    t0, w0 = page.evaluate("[window.patrolReplay.time(), performance.now()]")
    page.wait_for_timeout(1500)
    t1, w1 = page.evaluate("[window.patrolReplay.time(), performance.now()]")
    page.click("#btn-play")
    rate = (t1 - t0) / ((w1 - w0) / 1000)
    assert rate == pytest.approx(t_end / 60, rel=0.35)
    # The user can still change it, and each speed says how long the game lasts.
    page.select_option("#speed", "2")
    assert page.evaluate("window.patrolReplay.speed()") == pytest.approx(t_end / 30)
    assert "0:30" in page.evaluate(selected)
    page.select_option("#speed", "0.25")
    assert page.evaluate("window.patrolReplay.speed()") == pytest.approx(t_end / 240)
    # A short game plays no slower than one mean distance a second.
    short = min(range(len(rec["games"])), key=lambda g: rec["games"][g]["t"][-1])
    page.select_option("#speed", "1")
    page.select_option("#game-select", str(short))
    assert page.evaluate("window.patrolReplay.speed()") == pytest.approx(
        max(rec["games"][short]["t"][-1] / 60, m)
    )
    assert problems == []
    page.close()


def test_a_team_is_drawn_one_colour_per_patroller(browser, tmp_path):
    from patrolrl.patrollers.team import mip_team

    inst = generate_instance(10, 0)
    params = make_params(inst, "MIA", patrollers=3, horizon=60)
    rec = record_games(mip_team, params, inst, 1, 3, "MI-P x3", "MIA")
    team = rec["games"][0]["team"]
    path = tmp_path / "team.html"
    write_html(rec, path)
    page, problems, _ = _open(browser, path)
    dots = page.locator("circle.team-patroller")
    assert dots.count() == 3
    colours = page.evaluate("window.patrolReplay.teamColours()")
    assert len(set(colours)) == 3
    k = 5  # after the three choices at t = 0 and two arrivals
    for _ in range(k):
        page.keyboard.press("ArrowRight")
    assert page.evaluate("window.patrolReplay.teamVertices()") == team["positions"][k]
    # At a step's own time each patroller is at its vertex or on its way from it.
    for i in range(3):
        dot = page.locator(f"circle.team-patroller[data-patroller='{i}']")
        assert int(dot.get_attribute("data-vertex")) == team["positions"][k][i]
    arrived = [i for i in range(3) if team["arrive"][k][i] == rec["games"][0]["t"][k]]
    for i in arrived:  # the patroller that has just arrived sits on its vertex
        vertex = page.locator(f"circle.vertex[data-vertex='{team['positions'][k][i]}']")
        dot = page.locator(f"circle.team-patroller[data-patroller='{i}']")
        assert float(dot.get_attribute("cx")) == pytest.approx(float(vertex.get_attribute("cx")))
    assert arrived and problems == []
    page.close()
