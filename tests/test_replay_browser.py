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
from patrolrl.game.replay import write_html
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


@pytest.mark.parametrize("viewport", [(1280, 800), (375, 740)], ids=["desktop", "phone"])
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
