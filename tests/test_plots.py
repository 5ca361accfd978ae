"""The figures' shape and ticks: learning curves and the DR per-model grid, on small
hand-written run directories (no training)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import matplotlib.image
import matplotlib.pyplot as plt
import numpy as np
import pytest

from patrolrl.experiments.plots import (
    curves_figure,
    dr_per_model_figure,
    grid_shape,
    plain_number,
    plot_curves,
    plot_dr_per_model,
)

MODELS = ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")


def make_run(folder: Path, models, low: float, high: float, seed: int, rows: int = 4) -> Path:
    """A run directory with ``metrics.csv`` (as the trainer writes it) and ``config.json``."""
    folder.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    cols = ["env_steps", "wall_time", "mean_return"]
    cols += [f"return/{m}" for m in models] + [f"step_share/{m}" for m in models]
    with (folder / "metrics.csv").open("w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(cols)
        for i in range(rows):
            ret = rng.uniform(low, high, len(models))
            share = rng.dirichlet(np.ones(len(models)))
            out.writerow([2048 * (i + 1), 1.5 * (i + 1), ret.mean(), *ret, *share])
    attacker = "dr" if len(models) > 1 else models[0]
    (folder / "config.json").write_text(json.dumps({"config": {"attacker": attacker}}))
    return folder


def shown_tick_labels(ax, axis: str = "y") -> list[str]:
    """The labels of the major ticks inside the axis's view, after a draw."""
    ax.figure.canvas.draw()
    which = ax.yaxis if axis == "y" else ax.xaxis
    lo, hi = sorted(which.get_view_interval())
    return [
        t.label1.get_text()
        for t in which.get_major_ticks()
        if lo <= t.get_loc() <= hi and t.label1.get_visible() and t.label1.get_text()
    ]


def is_round(label: str) -> bool:
    """A plain number with at most two significant digits: what a tick should mean."""
    value = float(label.replace("\N{MINUS SIGN}", "-"))
    if value == 0:
        return True
    mantissa = abs(value) / 10 ** math.floor(math.log10(abs(value)))
    return math.isclose(mantissa * 10, round(mantissa * 10), abs_tol=1e-6)


def specialist_runs(tmp_path: Path, low: float, high: float) -> list[Path]:
    return [make_run(tmp_path / f"PPO-{m}", [m], low, high, seed=i) for i, m in enumerate(MODELS)]


def test_small_returns_get_a_linear_axis_with_rounded_ticks(tmp_path):
    # The quick reproduction's returns: all below 1, where a symlog axis held two ticks
    # labelled with the view's limits (0.801184 and 0.0242067).
    fig = curves_figure(specialist_runs(tmp_path, 0.02, 0.8), per_model=False, logy=True)
    try:
        for ax in fig.axes:
            assert ax.get_yscale() == "linear"
        labels = shown_tick_labels(fig.axes[0])
        assert len(labels) >= 3, labels
        assert all(len(text) <= 5 and is_round(text) for text in labels), labels
        steps = shown_tick_labels(fig.axes[0], "x")
        assert steps and all(len(text) <= 4 for text in steps), steps
    finally:
        plt.close(fig)


def test_returns_over_decades_get_symlog_ticks_at_1_2_5(tmp_path):
    fig = curves_figure(specialist_runs(tmp_path, 0.05, 600.0), per_model=False, logy=True)
    try:
        ax = fig.axes[0]
        assert ax.get_yscale() == "symlog"
        labels = shown_tick_labels(ax)
        assert len(labels) >= 4, labels
        for text in labels:
            value = float(text)
            assert value == 0 or round(value / 10 ** math.floor(math.log10(value))) in (1, 2, 5)
            assert len(text) <= 4, labels
    finally:
        plt.close(fig)


@pytest.mark.slow
def test_dr_per_model_is_a_grid_not_a_strip(tmp_path):
    names = [f"DR-{i}" for i in range(6)]
    runs = [make_run(tmp_path / n, MODELS, 0.0, 0.8, seed=10 + i) for i, n in enumerate(names)]
    fig = dr_per_model_figure(runs, names)
    try:
        panels = [ax for ax in fig.axes if ax.get_title() in names]
        assert len(panels) == 6
        rows = {ax.get_subplotspec().rowspan.start for ax in panels}
        cols = {ax.get_subplotspec().colspan.start for ax in panels}
        assert (len(rows), len(cols)) == (2, 3)
        width, height = fig.get_size_inches()
        assert width / height < 2.5
        for ax in panels:
            labels = shown_tick_labels(ax) + shown_tick_labels(ax, "x")
            assert all(len(text) <= 5 for text in labels), labels
    finally:
        plt.close(fig)
    out = plot_dr_per_model(runs, names, tmp_path / "per_model.png")
    image = matplotlib.image.imread(out)
    assert image.shape[1] / image.shape[0] < 2.5


def test_a_saved_learning_curve_figure(tmp_path):
    out = plot_curves(specialist_runs(tmp_path, 0.02, 0.8), tmp_path / "fig2.png", logy=True)
    height, width = matplotlib.image.imread(out).shape[:2]
    assert width > height > 300


@pytest.mark.parametrize("count", range(1, 13))
def test_grid_shape(count):
    rows, cols = grid_shape(count)
    assert rows * cols >= count > (rows - 1) * cols  # no empty row
    assert rows <= cols <= rows + 1
    assert grid_shape(6) == (2, 3)


def test_plain_number():
    assert plain_number(0.801184) == "0.801"
    assert plain_number(0.0242067) == "0.0242"
    assert plain_number(20.0) == "20"
    assert plain_number(5000.0) == "5000"
    assert plain_number(0.0) == "0"
