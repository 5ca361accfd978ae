"""The self-contained HTML replay player: a recording (``patrolrl-replay/1``) in one file.

:func:`write_html` embeds the recording in a ``<script type="application/json">`` block of
the player (``replay_player.html``, plain JavaScript and SVG, no network references). Names
come from users' files, so the embedded JSON escapes ``<``, ``>``, ``&`` and U+2028/2029, and
the player inserts every string with ``textContent``, never as HTML. The idleness is left out
of the file where the player can rebuild it exactly from the visits, which keeps 200-vertex
replays small.

The idleness colour scale is shared with the GIF/MP4 (:mod:`patrolrl.game.animation`): a
vertex's colour shows its idleness divided by its attack time, ``r``, on a log scale
(``log(1 + r)``) from 0 to a cap, the 1-2-3-5 number at or above 90% of the recording's
ratios (at least 2); vertices past the cap share the darkest colour. :func:`view` puts the
cap, the colours and the colour bar's ticks in the page.
"""

from __future__ import annotations

import json
import math
import os
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.fileio import atomic_write_text

PLACEHOLDER = "__REPLAY_DATA__"

#: Idleness colours from idle to very idle (ColorBrewer YlOrRd), interpolated linearly in RGB.
IDLE_COLOURS = (
    "#ffffcc",
    "#ffeda0",
    "#fed976",
    "#feb24c",
    "#fd8d3c",
    "#fc4e2a",
    "#e31a1c",
    "#bd0026",
    "#800026",
)
#: The quantile of the recording's idleness ratios that the colour scale's cap covers.
CAP_QUANTILE = 0.9
#: The HTML player's default speed plays a whole game in about this many seconds.
GAME_SECONDS = 60.0


def _nice_at_least(x: float) -> float:
    """The smallest of 2, 3, 5, 10, 20, 30, 50, 100, ... that is >= ``x``."""
    for e in range(12):
        for lead in (1, 2, 3, 5):
            if lead * 10**e >= max(x, 2.0):
                return float(lead * 10**e)
    return float(x)


def idleness_ratios(recording: dict[str, Any]) -> np.ndarray:
    """Every recorded idleness divided by its vertex's attack time, all games stacked."""
    attack = np.asarray(recording["instance"]["attack_times"], dtype=float)
    rows = [np.asarray(g["idleness"], dtype=float) for g in recording["games"]]
    return np.concatenate(rows) / attack


def idleness_cap(recording: dict[str, Any]) -> float:
    """The colour scale's top, in attack times: a 1-2-3-5 number >= the ratios' quantile."""
    q = float(np.quantile(idleness_ratios(recording), CAP_QUANTILE))
    return _nice_at_least(q)


def idleness_level(ratio: float, cap: float) -> float:
    """Where idleness/attack time ``ratio`` lies on the colour scale, 0 to 1 (log scale)."""
    return math.log1p(min(max(ratio, 0.0), cap)) / math.log1p(cap)


def idleness_rgb(ratio: float, cap: float) -> tuple[int, int, int]:
    """The colour of ``ratio`` (0-255 channels), exactly as the HTML player computes it."""
    x = idleness_level(ratio, cap) * (len(IDLE_COLOURS) - 1)
    i = min(int(x), len(IDLE_COLOURS) - 2)
    f = x - i
    lo, hi = (_hex_rgb(IDLE_COLOURS[j]) for j in (i, i + 1))
    return tuple(math.floor(a + (b - a) * f + 0.5) for a, b in zip(lo, hi, strict=True))


def _hex_rgb(colour: str) -> tuple[int, int, int]:
    return tuple(int(colour[j : j + 2], 16) for j in (1, 3, 5))


def idleness_ticks(cap: float) -> list[float]:
    """The colour bar's ticks: 0, 1 and 1-2-5 numbers below ``cap``, then ``cap``."""
    ticks = [0.0]
    for value in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000):
        if idleness_level(value, cap) < idleness_level(cap, cap) - 0.1:
            ticks.append(float(value))
    return [*ticks, float(cap)]


def view(recording: dict[str, Any]) -> dict[str, Any]:
    """How the player and the GIF/MP4 draw ``recording``: the idleness scale, the speed."""
    cap = idleness_cap(recording)
    return {
        "idleness_cap": cap,
        "idleness_colours": list(IDLE_COLOURS),
        "idleness_ticks": idleness_ticks(cap),
        "game_seconds": GAME_SECONDS,
    }


def embed_json(data: Any) -> str:
    """JSON that cannot close its ``<script>`` element or break out of it."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    for raw, escaped in (
        ("&", "\\u0026"),
        ("<", "\\u003c"),
        (">", "\\u003e"),
        ("\u2028", "\\u2028"),
        ("\u2029", "\\u2029"),
    ):
        text = text.replace(raw, escaped)
    return text


def _visits_rebuild_idleness(game: dict[str, Any], k: int, tol: float = 2e-3) -> bool:
    last = [0.0] * k
    for step, (t, pos, idle) in enumerate(
        zip(game["t"], game["pos"], game["idleness"], strict=True)
    ):
        if step > 0:
            last[pos] = t
        if any(
            abs((t - lv) - x) > tol * max(1.0, abs(x)) for lv, x in zip(last, idle, strict=True)
        ):
            return False
    return True


def compact(recording: dict[str, Any]) -> dict[str, Any]:
    """The recording as the player embeds it (idleness dropped where it is redundant)."""
    k = recording["instance"]["vertices"]
    games = []
    for game in recording["games"]:
        if _visits_rebuild_idleness(game, k):
            game = {key: v for key, v in game.items() if key != "idleness"}
        games.append(game)
    return dict(recording, games=games)


def render_html(recording: dict[str, Any]) -> str:
    """The player page with ``recording`` embedded."""
    template = (resources.files("patrolrl.game") / "replay_player.html").read_text()
    data = dict(compact(recording), view=view(recording))
    return template.replace(PLACEHOLDER, embed_json(data))


def write_html(recording: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write the player page, atomically."""
    path = Path(path)
    atomic_write_text(path, render_html(recording))
    return path
