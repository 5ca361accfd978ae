"""Pictures of an instance and of a game in progress (matplotlib, off-screen).

:func:`draw_instance` draws the original graph with each vertex's value (colour) and attack
time (label); :func:`render_state` adds the patroller, its recent path and the attack under
way, and returns an RGB array (the Gymnasium ``rgb_array`` render mode).
"""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402
import numpy as np  # noqa: E402

from patrolrl.instances import Instance  # noqa: E402


def layout(instance: Instance) -> dict[int, tuple[float, float]]:
    """Vertex positions: the instance's coordinates, or a spring layout on its weights."""
    if instance.coords is not None:
        return {i: (float(x), float(y)) for i, (x, y) in enumerate(instance.coords)}
    g = nx.from_numpy_array(instance.weights)
    return nx.spring_layout(g, seed=0)


def draw_instance(instance: Instance, ax: Any = None, title: str | None = None) -> Any:
    """Draw the graph: edges with their weights, vertices coloured by value, attack times."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 6))
    pos = layout(instance)
    k = instance.num_vertices
    for i, j, w in instance.edges.tolist():
        (x0, y0), (x1, y1) = pos[int(i)], pos[int(j)]
        ax.plot([x0, x1], [y0, y1], color="0.75", lw=1.2, zorder=1)
        if k <= 20:
            ax.text(
                (x0 + x1) / 2,
                (y0 + y1) / 2,
                f"{w:.0f}",
                fontsize=6,
                color="0.5",
                ha="center",
                va="center",
                zorder=2,
            )
    xy = np.array([pos[i] for i in range(k)])
    subset = np.zeros(k, dtype=bool)
    subset[instance.subset] = True
    sc = ax.scatter(
        xy[:, 0],
        xy[:, 1],
        c=instance.values,
        cmap="viridis",
        s=260,
        edgecolors=np.where(subset, "black", "white"),
        linewidths=1.6,
        zorder=3,
    )
    for i in range(k):
        ax.text(
            xy[i, 0],
            xy[i, 1],
            str(i),
            ha="center",
            va="center",
            fontsize=7,
            color="white",
            zorder=4,
        )
        ax.annotate(
            f"a={instance.attack_times[i]:.0f}",
            xy[i],
            xytext=(8, -12),
            textcoords="offset points",
            fontsize=6,
            zorder=4,
        )
    pref = int(np.argmax(instance.preference))
    ax.scatter(
        [xy[pref, 0]],
        [xy[pref, 1]],
        s=520,
        facecolors="none",
        edgecolors="tab:orange",
        linewidths=1.5,
        zorder=2,
        label="PA's preferred vertex",
    )
    ax.figure.colorbar(sc, ax=ax, label="value", shrink=0.8)
    ax.set_title(title or f"{instance.name}: {k} vertices (black rim: MISA subset)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="lower right", fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def plot_instance(instance: Instance, path: str) -> None:
    """Save :func:`draw_instance` to a PNG file."""
    ax = draw_instance(instance)
    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=120)
    plt.close(ax.figure)


def render_state(
    instance: Instance,
    pos: int,
    history: np.ndarray,
    idleness: np.ndarray,
    target: int,
    end: float,
    t: float,
    captures: int,
    attacker: str,
) -> np.ndarray:
    """An RGB image (H, W, 3) of the game: patroller, recent path, idleness, attack."""
    fig, ax = plt.subplots(figsize=(5, 5), dpi=80)
    xy = layout(instance)
    for i, j, _ in instance.edges.tolist():
        (x0, y0), (x1, y1) = xy[int(i)], xy[int(j)]
        ax.plot([x0, x1], [y0, y1], color="0.8", lw=1, zorder=1)
    pts = np.array([xy[i] for i in range(instance.num_vertices)])
    path = np.array([xy[int(h)] for h in history])
    ax.plot(path[:, 0], path[:, 1], color="tab:blue", alpha=0.35, lw=2, zorder=2)
    ax.scatter(
        pts[:, 0],
        pts[:, 1],
        c=idleness,
        cmap="Reds",
        s=180,
        edgecolors="0.3",
        zorder=3,
        vmin=0,
        vmax=max(float(np.max(idleness)), 1.0),
    )
    ax.scatter(
        [xy[pos][0]], [xy[pos][1]], marker="*", s=420, color="tab:blue", zorder=5, label="patroller"
    )
    if target >= 0:
        ax.scatter(
            [xy[target][0]],
            [xy[target][1]],
            marker="X",
            s=320,
            color="black",
            zorder=6,
            label=f"attack, ends {end:.0f}",
        )
    ax.set_title(f"t={t:.0f}  captures={captures}  attacker={attacker}", fontsize=9)
    ax.legend(loc="lower right", fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_aspect("equal", adjustable="datalim")
    fig.tight_layout()
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image
