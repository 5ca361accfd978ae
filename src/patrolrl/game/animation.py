"""GIF and MP4 of a recording (``patrolrl-replay/1``), with matplotlib's animation writers.

Frames are spaced evenly in game time, so long moves take longer, as in the HTML player. Each
frame shows the graph with the idleness as colour and the value as size, the patroller on its
way, and the attack under way with its countdown. GIFs use Pillow (a matplotlib dependency);
MP4s need an ffmpeg, taken from the ``imageio-ffmpeg`` package (``pip install
"patrolrl[video]"``) or from the PATH.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

from patrolrl.errors import PatrolError  # noqa: E402


def ffmpeg_path() -> str:
    """An ffmpeg executable: imageio-ffmpeg's, else one on the PATH; a clear error if none."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        found = shutil.which("ffmpeg")
        if found:
            return found
    raise PatrolError(
        'MP4 needs ffmpeg: pip install "patrolrl[video]" (imageio-ffmpeg), or put ffmpeg on '
        "the PATH; a .gif needs nothing more"
    )


def _frames(game: dict[str, Any], per_game: int) -> list[tuple[float, int]]:
    """``(game time, transition index)`` of each frame, evenly spaced in game time."""
    t = np.asarray(game["t"])
    times = np.linspace(0.0, t[-1], max(2, per_game))
    return [(float(x), int(np.searchsorted(t, x, side="right") - 1)) for x in times]


def write_animation(
    recording: dict[str, Any],
    path: str | os.PathLike[str],
    fps: int = 12,
    seconds_per_game: float = 12.0,
    max_games: int | None = None,
) -> Path:
    """Write ``recording`` as a GIF or an MP4, chosen by ``path``'s suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise PatrolError(f"--out: {path}: an animation must end in .gif or .mp4")
    if suffix == ".mp4":
        matplotlib.rcParams["animation.ffmpeg_path"] = ffmpeg_path()
    inst = recording["instance"]
    xy = np.asarray(inst["coords"], dtype=float)
    values = np.asarray(inst["values"])
    idle_scale = 0.5 * len(xy) * inst["mean_distance"]  # half a tour, as in the HTML player
    games = recording["games"][: max_games or None]
    per_game = max(2, int(round(fps * seconds_per_game)))
    plan = [(g, tau, k) for g, game in enumerate(games) for tau, k in _frames(game, per_game)]

    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=80)
    for i, j, _ in inst["edges"]:
        ax.plot(*xy[[int(i), int(j)]].T, color="0.8", lw=1.2, zorder=1)
    sizes = 90 + 210 * values / values.max()
    verts = ax.scatter(
        xy[:, 0],
        xy[:, 1],
        s=sizes,
        c=np.zeros(len(xy)),
        cmap="YlOrRd",
        vmin=0.0,
        vmax=idle_scale,
        edgecolors="0.3",
        zorder=2,
    )
    fig.colorbar(verts, ax=ax, shrink=0.7, label="idleness")
    (ring,) = ax.plot([], [], "o", ms=22, mfc="none", mec="#d1242f", mew=2.5, zorder=3)
    (walker,) = ax.plot([], [], "o", ms=11, color="#1f6feb", mec="white", mew=1.5, zorder=4)
    label = ax.text(0, 0, "", color="#d1242f", ha="center", fontsize=9, zorder=5)
    title = ax.set_title("patroller vs attacker (game 1)   t = 0000   captures 00", fontsize=10)
    ax.set_aspect("equal")
    ax.margins(0.12)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    lasts = [_last_visits(game, len(xy)) for game in games]

    def draw(frame: int):
        g, tau, k = plan[frame]
        game = games[g]
        n = len(game["t"]) - 1
        here = xy[game["pos"][k]]
        if k < n and tau > game["t"][k]:
            frac = (tau - game["t"][k]) / max(game["t"][k + 1] - game["t"][k], 1e-9)
            here = here + (xy[game["pos"][k + 1]] - here) * min(frac, 1.0)
        walker.set_data([here[0]], [here[1]])
        verts.set_array(tau - lasts[g][k])
        target = game["target"][k]
        if target >= 0:
            ring.set_data([xy[target, 0]], [xy[target, 1]])
            left = game["end"][k] - tau
            label.set_position((xy[target, 0], xy[target, 1]))
            label.set_text(f"\n\n{left:.0f} left" if left >= 0 else "\n\nsucceeded")
        else:
            ring.set_data([], [])
            label.set_text("")
        caps = sum(game["captured"][: k + 1])
        title.set_text(
            f"{recording['patroller']} vs {game['attacker']}  (game {g + 1})   "
            f"t = {tau:.0f}   captures {caps}"
        )
        return walker, verts, ring, label, title

    anim = animation.FuncAnimation(fig, draw, frames=len(plan), blit=False)
    writer = (
        animation.PillowWriter(fps=fps) if suffix == ".gif" else animation.FFMpegWriter(fps=fps)
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{suffix}")
    try:
        anim.save(str(tmp), writer=writer)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return path


def _last_visits(game: dict[str, Any], k: int) -> np.ndarray:
    """``(transitions + 1, K)`` last visit times, from the recorded idleness."""
    return np.asarray(game["t"])[:, None] - np.asarray(game["idleness"])
