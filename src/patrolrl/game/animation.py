"""GIF and MP4 of a recording (``patrolrl-replay/1``), with matplotlib's animation writers.

Frames are spaced evenly in game time, so long moves take longer, as in the HTML player. Each
frame shows the graph with vertex labels, the idleness as colour (in attack times, on the HTML
player's scale, with a colour bar) and the value as size, the patroller on its way, the attack
under way with its countdown, a capture, and a legend (:class:`Scene`). GIFs use Pillow (a
matplotlib dependency); MP4s need an ffmpeg, taken from the ``imageio-ffmpeg`` package (``pip
install "patrolrl[video]"``) or from the PATH.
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
from patrolrl.game.replay import (  # noqa: E402
    idleness_cap,
    idleness_level,
    idleness_rgb,
    idleness_ticks,
)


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


PATROLLER, ATTACK, CAPTURE = "#1f6feb", "#d1242f", "#1a7f37"
# A team's patrollers, one colour each (the HTML player's palette).
TEAM_COLOURS = (
    "#1f6feb",
    "#e36209",
    "#8250df",
    "#bf3989",
    "#0a7ea4",
    "#9a6700",
    "#57606a",
    "#6639ba",
)


class Scene:
    """The figure of an animation and how to draw each of its frames.

    The graph with vertex labels, the idleness colour (:func:`patrolrl.game.replay.idleness_rgb`,
    as in the HTML player) and its colour bar in attack times, the value as size, the
    patroller on its way, the attack under way with its countdown, a capture, and a legend.
    """

    def __init__(
        self,
        recording: dict[str, Any],
        fps: int = 12,
        seconds_per_game: float = 12.0,
        max_games: int | None = None,
    ) -> None:
        inst = recording["instance"]
        self.recording = recording
        self.xy = xy = np.asarray(inst["coords"], dtype=float)
        self.attack = np.asarray(inst["attack_times"], dtype=float)
        values = np.asarray(inst["values"], dtype=float)
        k = len(xy)
        self.cap = idleness_cap(recording)
        self.games = recording["games"][: max_games or None]
        per_game = max(2, int(round(fps * seconds_per_game)))
        self.plan = [
            (g, tau, j) for g, game in enumerate(self.games) for tau, j in _frames(game, per_game)
        ]
        self.lasts = [_last_visits(game) for game in self.games]

        self.fig = fig = plt.figure(figsize=(6.4, 7.2), dpi=80)
        self.ax = ax = fig.add_axes((0.02, 0.25, 0.96, 0.68))
        # Vertex radius in points, smaller for bigger graphs (as the HTML player's).
        self.r = r = float(np.clip(0.45 * 0.96 * 6.4 * 72 / np.sqrt(k) / 2, 3.0, 13.0))
        size = 0.55 + 0.45 * values / values.max()
        self.radius_pt = r * size
        for i, j, _ in inst["edges"]:
            ax.plot(*xy[[int(i), int(j)]].T, color="0.8", lw=1.2, zorder=1)
        self.verts = ax.scatter(
            xy[:, 0], xy[:, 1], s=(2 * self.radius_pt) ** 2, edgecolors="0.3", zorder=2
        )
        self.labels = []
        if k <= 60:
            fontsize = float(np.clip(0.8 * r, 5.0, 9.0))
            self.labels = [
                ax.text(*xy[i], str(i), ha="center", va="center", fontsize=fontsize, zorder=2.5)
                for i in range(k)
            ]
        ring_kw = {"marker": "o", "mfc": "none", "ls": "none"}
        (self.ring,) = ax.plot([], [], ms=3 * r, mec=ATTACK, mew=2.5, zorder=3, **ring_kw)
        (self.flash,) = ax.plot([], [], ms=4 * r, mec=CAPTURE, mew=3, zorder=3, **ring_kw)
        (self.walker,) = ax.plot(
            [], [], "o", ms=1.4 * r, color=PATROLLER, mec="white", mew=1.5, zorder=4
        )
        team = self.games[0].get("team") if self.games else None
        self.team_walkers = (
            [
                ax.plot([], [], "o", ms=1.4 * r, color=c, mec="white", mew=1.5, zorder=4)[0]
                for c in [
                    TEAM_COLOURS[i % len(TEAM_COLOURS)] for i in range(len(team["positions"][0]))
                ]
            ]
            if team
            else []
        )
        self.countdown = ax.annotate(
            "",
            (0, 0),
            xytext=(0, 1.6 * r),
            textcoords="offset points",
            color=ATTACK,
            ha="center",
            va="bottom",
            fontsize=9,
            fontweight="bold",
            zorder=5,
        )
        self.title = ax.set_title("", fontsize=10)
        ax.set_aspect("equal")
        ax.margins(0.1)
        ax.set_xticks([])
        ax.set_yticks([])
        self._colour_bar()
        self._legend(values)
        self.draw(0)

    def _colour_bar(self) -> None:
        """The idleness scale in attack times, drawn with the colours of the vertices."""
        bar = self.fig.add_axes((0.08, 0.19, 0.84, 0.03))
        levels = np.linspace(0.0, 1.0, 256)
        ratios = np.expm1(levels * np.log1p(self.cap))
        row = np.array([[idleness_rgb(x, self.cap) for x in ratios]], dtype=np.uint8)
        bar.imshow(row, aspect="auto", extent=(0, 1, 0, 1))
        ticks = idleness_ticks(self.cap)
        bar.set_xticks([idleness_level(t, self.cap) for t in ticks])
        bar.set_xticklabels([f"{t:g}" for t in ticks[:-1]] + [f"\u2265{ticks[-1]:g}"], fontsize=8)
        bar.set_yticks([])
        bar.set_title(
            "vertex colour: idleness \u00f7 attack time (time since the last visit)", fontsize=8
        )
        self.bar = bar

    def _legend(self, values: np.ndarray) -> None:
        from matplotlib.lines import Line2D

        def ring(colour: str, ms: float, label: str) -> Line2D:
            return Line2D(
                [], [], marker="o", ls="none", ms=ms, mfc="none", mec=colour, mew=2.5, label=label
            )

        fill = np.divide(idleness_rgb(0.0, self.cap), 255)
        top = values.max()
        size = [
            Line2D(
                [],
                [],
                marker="o",
                ls="none",
                ms=14 * (0.55 + 0.45 * v / top),
                mfc=fill,
                mec="0.3",
                label=f"{name} vertex: value {v:.2f}",
            )
            for name, v in (("small", values.min()), ("large", top))
        ]
        handles = [
            Line2D(
                [],
                [],
                marker="o",
                ls="none",
                ms=10,
                color=PATROLLER,
                mec="white",
                label=f"the {len(self.team_walkers)} patrollers, one colour each"
                if self.team_walkers
                else "the patroller",
            ),
            ring(ATTACK, 13, "attack under way (time left above)"),
            ring(CAPTURE, 13, "capture"),
            *size,
        ]
        self.legend = self.fig.legend(
            handles=handles,
            loc="lower center",
            ncol=2,
            fontsize=8,
            frameon=True,
            bbox_to_anchor=(0.5, 0.01),
            labelspacing=0.9,
            columnspacing=2.0,
        )

    def ratios(self, frame: int) -> np.ndarray:
        """Each vertex's idleness divided by its attack time at ``frame``."""
        g, tau, k = self.plan[frame]
        return (tau - self.lasts[g][k]) / self.attack

    def draw(self, frame: int) -> tuple[Any, ...]:
        g, tau, k = self.plan[frame]
        game, xy = self.games[g], self.xy
        n = len(game["t"]) - 1
        here = xy[game["pos"][k]]
        if k < n and tau > game["t"][k]:
            frac = (tau - game["t"][k]) / max(game["t"][k + 1] - game["t"][k], 1e-9)
            here = here + (xy[game["pos"][k + 1]] - here) * min(frac, 1.0)
        if self.team_walkers:
            self.walker.set_data([], [])
            self._place_team(game, k, tau)
        else:
            self.walker.set_data([here[0]], [here[1]])
        ratios = self.ratios(frame)
        self.verts.set_facecolor(np.array([idleness_rgb(x, self.cap) for x in ratios]) / 255)
        for label, x in zip(self.labels, ratios, strict=False):
            label.set_color("white" if idleness_level(x, self.cap) > 0.55 else "0.2")
        target = game["target"][k]
        if target >= 0:
            self.ring.set_data([xy[target, 0]], [xy[target, 1]])
            left = game["end"][k] - tau
            self.countdown.xy = tuple(xy[target])
            self.countdown.set_text(f"{left:.0f} left" if left >= 0 else "succeeded")
        else:
            self.ring.set_data([], [])
            self.countdown.set_text("")
        if game["captured"][k]:
            self.flash.set_data([xy[game["pos"][k], 0]], [xy[game["pos"][k], 1]])
        else:
            self.flash.set_data([], [])
        caps = sum(game["captured"][: k + 1])
        self.title.set_text(
            f"{self.recording['patroller']} vs {game['attacker']}  (game {g + 1})   "
            f"t = {tau:.0f}   captures {caps}"
        )
        return (
            self.walker,
            *self.team_walkers,
            self.verts,
            self.ring,
            self.flash,
            self.countdown,
            self.title,
        )

    def _place_team(self, game: dict[str, Any], k: int, tau: float) -> None:
        """Each patroller on its way from its vertex (left at ``depart``) to its destination
        (reached at ``arrive``) at game time ``tau``."""
        team, xy = game["team"], self.xy
        for i, walker in enumerate(self.team_walkers):
            start, end = team["positions"][k][i], team["dest"][k][i]
            dep, arr = team["depart"][k][i], team["arrive"][k][i]
            frac = 0.0
            if end != start and tau > dep:
                frac = min(1.0, (tau - dep) / max(arr - dep, 1e-9))
            here = xy[start] + (xy[end] - xy[start]) * frac
            walker.set_data([here[0]], [here[1]])

    def vertex_pixels(self) -> np.ndarray:
        """``(K, 2)`` column and row of each vertex's centre in a frame (row 0 at the top)."""
        self.fig.canvas.draw()
        x, y = self.ax.transData.transform(self.xy).T
        return np.stack([x, self.fig.canvas.get_width_height()[1] - y], axis=1)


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
    scene = Scene(recording, fps, seconds_per_game, max_games)
    anim = animation.FuncAnimation(scene.fig, scene.draw, frames=len(scene.plan), blit=False)
    writer = (
        animation.PillowWriter(fps=fps) if suffix == ".gif" else animation.FFMpegWriter(fps=fps)
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{suffix}")
    try:
        anim.save(str(tmp), writer=writer)
        os.replace(tmp, path)
    finally:
        plt.close(scene.fig)
        tmp.unlink(missing_ok=True)
    return path


def _last_visits(game: dict[str, Any]) -> np.ndarray:
    """``(transitions + 1, K)`` last visit times, from the recorded idleness."""
    return np.asarray(game["t"])[:, None] - np.asarray(game["idleness"])
