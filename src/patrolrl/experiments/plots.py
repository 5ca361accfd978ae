"""Figures: learning curves of training runs, and heatmaps of evaluation tables.

Curves are smoothed with an exponential moving average (TensorBoard's smoothing, as in
the paper's Fig. 2), debiased at the start so the first points are not pulled to zero.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from patrolrl.errors import PatrolError  # noqa: E402
from patrolrl.training.logger import read_metrics  # noqa: E402


def _symlog(ax: Any) -> None:
    """A y axis linear below 1 and logarithmic above, labelled with plain numbers."""
    ax.set_yscale("symlog", linthresh=1.0)
    ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))


def _save(fig: Any, out: str | Path) -> Path:
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def smooth(y: np.ndarray, weight: float = 0.9) -> np.ndarray:
    """Debiased exponential moving average that skips NaNs (updates with no finished game)."""
    out = np.full_like(y, np.nan, dtype=float)
    acc, norm = 0.0, 0.0
    for i, v in enumerate(y):
        if not np.isnan(v):
            acc = weight * acc + (1 - weight) * v
            norm = weight * norm + (1 - weight)
        if norm > 0:
            out[i] = acc / norm
    return out


def run_label(run_dir: Path) -> str:
    """The run's attacker setting, as a legend label."""
    cfg = json.loads((run_dir / "config.json").read_text())["config"]
    label = cfg["attacker"] if cfg["attacker"].lower() not in ("dr", "all") else "DR"
    if cfg.get("dr_mode", "uniform") != "uniform" or cfg.get("per_model_advantages"):
        extra = cfg["dr_mode"] + ("+per-model-adv" if cfg.get("per_model_advantages") else "")
        label = f"{label} ({extra})"
    return label


def plot_curves(
    run_dirs: Sequence[str | Path],
    out: str | Path,
    labels: Sequence[str] | None = None,
    per_model: bool = True,
    smoothing: float = 0.9,
    title: str | None = None,
    logy: bool = False,
) -> Path:
    """Return against env steps (left) and wall time (right); one line per run, plus dashed
    per-model lines for runs against several models."""
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, rd in enumerate(run_dirs):
        rd = Path(rd)
        if not (rd / "metrics.csv").exists():
            raise PatrolError(f"{rd}: no metrics.csv (not a run directory?)")
        m = read_metrics(rd / "metrics.csv")
        if not m:
            raise PatrolError(f"{rd}/metrics.csv: no rows yet")
        label = labels[n] if labels else run_label(rd)
        color = colors[n % len(colors)]
        models = [k.split("/", 1)[1] for k in m if k.startswith("return/")]
        for ax, x in zip(axes, (m["env_steps"], m["wall_time"]), strict=True):
            ax.plot(x, smooth(m["mean_return"], smoothing), color=color, lw=2, label=label)
            if per_model and len(models) > 1:
                styles = ["--", ":", "-.", (0, (5, 1)), (0, (1, 1)), (0, (3, 1, 1, 1))]
                for i, model in enumerate(models):
                    ax.plot(
                        x,
                        smooth(m[f"return/{model}"], smoothing),
                        color=color,
                        lw=1,
                        ls=styles[i % len(styles)],
                        alpha=0.8,
                        label=f"{label}: vs {model}",
                    )
    axes[0].set_xlabel("environment steps")
    axes[1].set_xlabel("wall time (s)")
    axes[0].set_ylabel("mean return of finished games (smoothed)")
    for ax in axes:
        ax.grid(alpha=0.3)
        if logy:
            _symlog(ax)
    axes[1].legend(fontsize=7, loc="upper left", ncol=2)
    fig.suptitle(title or "Learning curves")
    return _save(fig, out)


def plot_dr_per_model(
    run_dirs: Sequence[str | Path], names: Sequence[str], out: str | Path, smoothing: float = 0.9
) -> Path:
    """One panel per DR run: return against each model (solid) and each model's share of
    the training steps (dashed, right axis), to show where the training went."""
    fig, axes = plt.subplots(1, len(run_dirs), figsize=(4.6 * len(run_dirs), 4.2), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, rd, name in zip(axes[0], run_dirs, names, strict=True):
        m = read_metrics(Path(rd) / "metrics.csv")
        models = [k.split("/", 1)[1] for k in m if k.startswith("return/")]
        twin = ax.twinx()
        for i, model in enumerate(models):
            c = colors[i % len(colors)]
            ax.plot(m["env_steps"], smooth(m[f"return/{model}"], smoothing), color=c, label=model)
            twin.plot(m["env_steps"], m[f"step_share/{model}"], color=c, ls="--", lw=0.8, alpha=0.6)
        _symlog(ax)
        twin.set_ylim(0, 1)
        twin.set_ylabel("share of training steps (dashed)", fontsize=8)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("mean return per attacker (smoothed)")
    axes[0][0].legend(fontsize=7, loc="upper left")
    return _save(fig, out)


def plot_heatmap(
    table: np.ndarray, rows: Sequence[str], cols: Sequence[str], out: str | Path, title: str
) -> Path:
    """A (patroller x attacker) table of mean returns as a heatmap, values written in."""
    fig, ax = plt.subplots(figsize=(1.2 * len(cols) + 2.5, 0.55 * len(rows) + 1.6))
    shown = np.log1p(np.maximum(table, 0))
    im = ax.imshow(shown, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(cols)), cols)
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel("attacker")
    for i in range(len(rows)):
        for j in range(len(cols)):
            ax.text(
                j,
                i,
                f"{table[i, j]:.1f}",
                ha="center",
                va="center",
                fontsize=8,
                color="white" if shown[i, j] < shown.max() * 0.6 else "black",
            )
    fig.colorbar(im, ax=ax, label="log(1 + mean return)")
    ax.set_title(title)
    return _save(fig, out)


def plot_robust(rows: Sequence[dict[str, Any]], out: str | Path, instance: str) -> Path:
    """PSRO's rounds (``robust.csv``): the meta-game's value and the patrollers' mixed return
    against each round's fresh best response."""
    fig, ax = plt.subplots(figsize=(6, 4))
    r = [row["round"] for row in rows]
    ax.plot(r, [row["meta_value"] for row in rows], "o-", label="meta-game value")
    ax.plot(
        r, [row["vs_best_response"] for row in rows], "s-", label="meta-strategy vs best response"
    )
    ax.set_xlabel("round")
    ax.set_ylabel("patroller's mean return")
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_title(f"PSRO on {instance}")
    ax.legend()
    return _save(fig, out)


def plot_sweep(
    labels: Sequence[str], stats: Sequence[tuple[float, float]], metric: str, out: str | Path
) -> Path:
    """A sweep's settings groups, best first: the metric's mean ± sd over seeds."""
    n = len(labels)
    fig, ax = plt.subplots(figsize=(7, 1.2 + 0.35 * n))
    y = np.arange(n)[::-1]
    ax.barh(y, [m for m, _ in stats], xerr=[s for _, s in stats], color="tab:blue", alpha=0.8)
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlabel(f"{metric} (mean ± sd over seeds)")
    ax.set_title("Sweep, best settings at the top")
    return _save(fig, out)


def plot_generalize(per_instance: Sequence[dict[str, Any]], out: str | Path) -> Path:
    """``patrolrl generalize``: each patroller's mean return over the attackers against the
    graph's size (one point per test instance), and the graph network's ratio to the MLP."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4))
    sizes = np.array([e["vertices"] for e in per_instance], dtype=float)
    for key, label, marker in (
        ("gnn", "GNN (zero-shot)", "o"),
        ("mip", "MI-P", "s"),
        ("mlp", "MLP (this instance)", "^"),
    ):
        y = np.array([e[f"{key}_mean"] for e in per_instance], dtype=float)
        keep = ~np.isnan(y)
        if keep.any():
            ax.scatter(sizes[keep], y[keep], marker=marker, label=label, alpha=0.8)
    ax.set_xscale("log")
    _symlog(ax)
    ax.set_xlabel("vertices")
    ax.set_ylabel("mean return over the six attackers")
    ax.legend()
    ratio = np.array([e["gnn_over_mlp"] for e in per_instance], dtype=float)
    keep = ~np.isnan(ratio)
    if keep.any():
        bx.scatter(sizes[keep], ratio[keep], color="tab:blue")
        bx.set_xscale("log")
    else:  # a log axis without data cannot place its ticks
        bx.text(0.5, 0.5, "no per-instance MLP", ha="center", transform=bx.transAxes)
    bx.axhline(1.0, color="grey", lw=0.8, ls="--")
    bx.set_xlabel("vertices")
    bx.set_ylabel("GNN / per-instance MLP (mean return)")
    fig.suptitle("Zero-shot generalization across graphs")
    return _save(fig, out)
