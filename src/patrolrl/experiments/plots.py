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

# Returns below this stay on a linear axis: a log part above the linear range [0, 1] would
# span less than a decade and hold one tick or none.
SYMLOG_FROM = 10.0


def plain_number(value: float, digits: int = 3) -> str:
    """``value`` rounded to ``digits`` significant digits, without an exponent: ``0.801``,
    ``20``, ``5000``."""
    if value == 0 or not np.isfinite(value):
        return "0" if value == 0 else str(value)
    return np.format_float_positional(value, precision=digits, fractional=False, trim="-")


def _return_axis(*axes: Any) -> None:
    """The y axes of mean returns, on one scale: linear when every value stays below
    :data:`SYMLOG_FROM`, else linear below 1 and logarithmic above (symlog), with ticks at
    1, 2 and 5 times the powers of ten. Ticks are plain numbers, rounded."""
    highs = [np.nanmax(np.abs(ax.dataLim.intervaly)) for ax in axes if ax.has_data()]
    highs = [h for h in highs if np.isfinite(h)]
    formatter = matplotlib.ticker.FuncFormatter(lambda v, _: plain_number(v))
    for ax in axes:
        if highs and max(highs) >= SYMLOG_FROM:
            ax.set_yscale("symlog", linthresh=1.0)
            ax.yaxis.set_major_locator(
                matplotlib.ticker.SymmetricalLogLocator(
                    linthresh=1.0, base=10.0, subs=(1.0, 2.0, 5.0)
                )
            )
            ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        else:
            ax.set_yscale("linear")
            ax.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(nbins=6))
        ax.yaxis.set_major_formatter(formatter)
        # Limits may have been fixed on the old scale (a twin axis settles them): redo them.
        ax.autoscale_view(scalex=False)


def _steps_axis(ax: Any) -> None:
    """An x axis of environment steps with short labels: ``2k``, ``4k``, ``1.5M``."""
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(nbins=5))
    ax.xaxis.set_major_formatter(matplotlib.ticker.EngFormatter(sep="", places=None))


def _vertices_axis(ax: Any) -> None:
    """A logarithmic x axis of graph sizes, labelled with plain numbers (``20``, not
    ``2 x 10^1``, on an axis that spans less than a decade)."""
    ax.set_xscale("log")

    def minor(value: float, _: Any) -> str:  # label 2 and 5 times a power of ten only
        mantissa = value / 10 ** np.floor(np.log10(value)) if value > 0 else 0.0
        return plain_number(value) if np.isclose(mantissa, (2.0, 5.0)).any() else ""

    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: plain_number(v)))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.FuncFormatter(minor))


def grid_shape(count: int) -> tuple[int, int]:
    """``(rows, columns)`` of a grid of ``count`` panels, as square as it goes and never
    taller than wide: 6 panels are 2 x 3, 4 are 2 x 2, 3 are 2 x 2."""
    cols = max(1, int(np.ceil(np.sqrt(count))))
    return max(1, int(np.ceil(count / cols))), cols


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
    per-model lines for runs against several models. ``logy`` lets :func:`_return_axis`
    choose a symlog axis for returns that span decades. Written to ``out`` (PNG)."""
    return _save(curves_figure(run_dirs, labels, per_model, smoothing, title, logy), out)


def curves_figure(
    run_dirs: Sequence[str | Path],
    labels: Sequence[str] | None = None,
    per_model: bool = True,
    smoothing: float = 0.9,
    title: str | None = None,
    logy: bool = False,
) -> Any:
    """The matplotlib figure of :func:`plot_curves`, not saved."""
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
    _steps_axis(axes[0])
    for ax in axes:
        ax.grid(alpha=0.3)
    if logy:
        _return_axis(*axes)
    axes[1].legend(fontsize=7, loc="upper left", ncol=2)
    fig.suptitle(title or "Learning curves")
    return fig


def plot_dr_per_model(
    run_dirs: Sequence[str | Path], names: Sequence[str], out: str | Path, smoothing: float = 0.9
) -> Path:
    """One panel per DR run, in a grid (:func:`grid_shape`): return against each model
    (solid) and each model's share of the training steps (dashed, right axis), to show where
    the training went. Written to ``out`` (PNG)."""
    return _save(dr_per_model_figure(run_dirs, names, smoothing), out)


def dr_per_model_figure(
    run_dirs: Sequence[str | Path], names: Sequence[str], smoothing: float = 0.9
) -> Any:
    """The matplotlib figure of :func:`plot_dr_per_model`, not saved."""
    if len(run_dirs) != len(names) or not run_dirs:
        raise PatrolError("plot_dr_per_model: one name per run, and at least one run")
    rows, cols = grid_shape(len(run_dirs))
    fig, grid = plt.subplots(rows, cols, figsize=(4.8 * cols, 3.9 * rows), squeeze=False)
    panels = list(grid.flat)
    for ax in panels[len(run_dirs) :]:
        ax.remove()
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    used = panels[: len(run_dirs)]
    for n, (ax, rd, name) in enumerate(zip(used, run_dirs, names, strict=True)):
        m = read_metrics(Path(rd) / "metrics.csv")
        models = [k.split("/", 1)[1] for k in m if k.startswith("return/")]
        twin = ax.twinx()
        for i, model in enumerate(models):
            c = colors[i % len(colors)]
            ax.plot(m["env_steps"], smooth(m[f"return/{model}"], smoothing), color=c, label=model)
            twin.plot(m["env_steps"], m[f"step_share/{model}"], color=c, ls="--", lw=0.8, alpha=0.6)
        twin.set_ylim(0, 1)
        twin.yaxis.set_major_locator(matplotlib.ticker.MultipleLocator(0.25))
        if n % cols == cols - 1 or n == len(used) - 1:
            twin.set_ylabel("share of training steps (dashed)", fontsize=8)
        if n % cols == 0:
            ax.set_ylabel("mean return per attacker\n(smoothed)", fontsize=9)
        ax.set_title(name, fontsize=10)
        if n + cols >= len(used):  # the lowest panel of its column
            ax.set_xlabel("environment steps")
        _steps_axis(ax)
        ax.grid(alpha=0.3)
    _return_axis(*used)
    used[0].legend(fontsize=7, loc="upper left", ncol=2)
    return fig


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
    _vertices_axis(ax)
    _return_axis(ax)
    ax.set_xlabel("vertices")
    ax.set_ylabel("mean return over the six attackers")
    ax.legend()
    ratio = np.array([e["gnn_over_mlp"] for e in per_instance], dtype=float)
    keep = ~np.isnan(ratio)
    if keep.any():
        bx.scatter(sizes[keep], ratio[keep], color="tab:blue")
        _vertices_axis(bx)
    else:  # a log axis without data cannot place its ticks
        bx.text(0.5, 0.5, "no per-instance MLP", ha="center", transform=bx.transAxes)
    bx.axhline(1.0, color="grey", lw=0.8, ls="--")
    bx.set_xlabel("vertices")
    bx.set_ylabel("GNN / per-instance MLP (mean return)")
    fig.suptitle("Zero-shot generalization across graphs")
    return _save(fig, out)


def plot_teams(summary: dict[str, Any], sizes: Sequence[int], out: str | Path) -> Path:
    """``reproduce teams``: per instance, the mean return over the six models (solid) and the
    worst idleness with no attacker (dashed, right axis) against the team's size, one colour
    per strategy."""
    names = list(summary)
    rows, cols = grid_shape(len(names))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.3 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        idle_ax = ax.twinx()
        for i, (strategy, per_n) in enumerate(summary[name].items()):
            ns = [n for n in sizes if str(n) in per_n]
            colour = f"C{i}"
            ax.plot(
                ns, [per_n[str(n)]["mean_return"] for n in ns], "o-", color=colour, label=strategy
            )
            idle_ax.plot(
                ns, [per_n[str(n)]["worst_idleness"] for n in ns], "s--", color=colour, alpha=0.6
            )
        ax.set_xscale("log", base=2)
        ax.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(list(sizes)))
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: plain_number(v)))
        ax.set_xlabel("patrollers N")
        ax.set_ylabel("mean return over the six (solid)")
        idle_ax.set_ylabel("worst idleness, no attacker (dashed)")
        _return_axis(ax)
        ax.set_title(name, fontsize=9)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    if names:
        axes.flat[0].legend(fontsize=8)
    return _save(fig, out)
