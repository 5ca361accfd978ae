"""The self-contained HTML replay player: a recording (``patrolrl-replay/1``) in one file.

:func:`write_html` embeds the recording in a ``<script type="application/json">`` block of
the player (``replay_player.html``, plain JavaScript and SVG, no network references). Names
come from users' files, so the embedded JSON escapes ``<``, ``>``, ``&`` and U+2028/2029, and
the player inserts every string with ``textContent``, never as HTML. The idleness is left out
of the file where the player can rebuild it exactly from the visits, which keeps 200-vertex
replays small.
"""

from __future__ import annotations

import json
import os
from importlib import resources
from pathlib import Path
from typing import Any

from patrolrl.fileio import atomic_write_text

PLACEHOLDER = "__REPLAY_DATA__"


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
    return template.replace(PLACEHOLDER, embed_json(compact(recording)))


def write_html(recording: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write the player page, atomically."""
    path = Path(path)
    atomic_write_text(path, render_html(recording))
    return path
