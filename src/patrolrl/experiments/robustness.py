"""The recommended DR patroller on instances no default was chosen on (``patrolrl reproduce
robustness``): one DR run per generated instance at the default budget, against the six
models, beside MI-P, with each column normalized by a specialist on a sample of the
instances.

A specialist is :func:`.generalization.specialist_config`'s (the last-capture block and a
belief that knows its model's rule). The summary gives, over the sampled instances, each
instance's smallest normalized column, their median, and the columns under
:data:`FLOOR` of their specialist. It also splits each normalized cell in two
(:func:`factors`): a return is the capture reward times the chance to catch a game's first
attack times the captures of the games that did, so the normalized score is the product of
the first-catch ratio (the first attack, before any capture tells the patroller whom it
faces) and the ratio of captures after a first catch. Its stages run on :mod:`.stages`: a
rerun skips the trainings and evaluations already done and resumes an interrupted training.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.experiments.generalization import over_ceiling, specialist_config
from patrolrl.experiments.stages import Stages, base_config, cached_cells, make_budget, train_single
from patrolrl.experiments.tables import MODELS, table_csv, table_md
from patrolrl.fileio import atomic_write_text
from patrolrl.game.attackers import attacker_set
from patrolrl.instances import generate_instance
from patrolrl.training.config import DR_DEFAULTS, TrainConfig

DEFAULT_SEEDS = tuple(range(100, 120))  # no default of this project was chosen on these
SAMPLE = 4  # instances (the first of the seeds) whose columns get specialists
FLOOR = 0.1  # the bar: no column under this share of its specialist
PARTS = ("first catch", "after first catch")  # the two factors of a normalized cell


def dr_settings(settings: dict[str, Any] | None = None) -> dict[str, Any]:
    """The recommended DR patroller's settings (``patrolrl train --attacker dr``), with
    ``settings`` over them."""
    return {"attacker": "dr", **DR_DEFAULTS, **(settings or {})}


def _summary(normalized: dict[str, list[float]], columns: Sequence[str] = MODELS) -> dict[str, Any]:
    """Per instance, its smallest normalized column; their median and minimum; the columns
    under FLOOR."""
    mins = {name: float(np.nanmin(row)) for name, row in normalized.items()}
    below = [
        f"{name}/{col}"
        for name, row in normalized.items()
        for col, v in zip(columns, row, strict=True)
        if np.isfinite(v) and v < FLOOR
    ]
    return {
        "min normalized": mins,
        "median min normalized": float(np.median(list(mins.values()))) if mins else float("nan"),
        "worst": float(min(mins.values())) if mins else float("nan"),
        f"columns under {FLOOR:g}": below,
    }


def factors(dr: Sequence[dict], specialist: Sequence[dict]) -> tuple[list[float], list[float]]:
    """Per column, the DR cell's first-catch rate over the specialist's, and its captures given
    a first catch over the specialist's (NaN where the specialist's is 0). Their product is
    the cell's return over the specialist's."""

    def ratio(key: str) -> list[float]:
        mine = np.array([c[key] for c in dr], float)
        best = np.array([c[key] for c in specialist], float)
        return np.divide(mine, best, out=np.full(mine.shape, np.nan), where=best > 0).tolist()

    return ratio("first_catch_rate"), ratio("captures_given_first")


def reproduce_robustness(
    out: str | Path,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    vertices: int = 10,
    sample: int = SAMPLE,
    settings: dict[str, Any] | None = None,
    quick: bool = False,
    seed: int = 0,
    dr_steps: int | None = None,
    specialist_steps: int | None = None,
    episodes: int | None = None,
    columns: Sequence[str] = MODELS,
    show_progress: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """Train and evaluate; write ``robustness.csv`` (the DR patroller's mean return, one row
    per instance), ``mip.csv``, ``specialists.csv`` and ``robustness_normalized.csv`` (the
    sampled instances), ``robustness_factors.csv`` (their two factors, :func:`factors`),
    ``first_catch.csv`` (the DR patroller's first-catch rate on every instance),
    ``robustness.md`` and ``summary.json``; returns the ``run.json``
    record. ``dr_steps`` defaults to the DR patroller's own default budget; ``columns`` (some
    of the six, by default all) are the models it plays and gives specialists."""
    out = Path(out)
    columns = list(attacker_set(columns).names)
    if not set(columns) <= set(MODELS):
        raise PatrolError(f"--attackers: the columns are some of the six ({', '.join(MODELS)})")
    budget = make_budget(quick, specialist_steps, dr_steps, episodes)
    base = base_config(quick, seed, None)
    dr = TrainConfig.from_dict({**base.to_dict(), **dr_settings(settings)}, "--config")
    if dr_steps is None and not quick:
        budget["dr_steps"] = dr.total_steps
    dr = dr.replace(total_steps=budget["dr_steps"])
    runner = Stages(command)
    instances = {s: generate_instance(vertices, s) for s in seeds}
    sampled = list(seeds)[:sample]
    played: dict[str, dict[str, list[dict]]] = {"DR": {}, "MI-P": {}, "specialist": {}}

    def play(row: str, name: str, run_dir: Path | None, s: int, models: Sequence[str]) -> None:
        """Evaluate (or read back) one row of cells of instance ``s``."""
        got = cached_cells(
            out / "cells" / instances[s].name / f"{name}.json",
            run_dir,
            instances[s],
            base,
            budget["episodes"],
            seed,
            show_progress,
            models,
            MODELS,
        )
        played[row].setdefault(instances[s].name, []).extend(got)

    # Instance by instance, the DR run and its cells, then a sampled instance's specialists:
    # an interrupted run holds whole rows, the normalized ones first.
    for s, inst in instances.items():
        run_dir = out / "runs" / inst.name
        with runner.stage("train_dr"):
            train_single(dr, inst, run_dir, show_progress, runner.command)
        with runner.stage("evaluate"):
            play("DR", "DR", run_dir, s, columns)
            play("MI-P", "MI-P", None, s, columns)
        for m in columns if s in sampled else ():
            cfg = specialist_config(base, m, budget["specialist_steps"])
            spec_dir = out / "specialists" / inst.name / m
            with runner.stage("train_specialists"):
                train_single(cfg, inst, spec_dir, show_progress, runner.command)
            with runner.stage("evaluate"):
                play("specialist", f"specialist-{m}", spec_dir, s, [m])

    def of(key: str) -> dict[str, dict[str, list[float]]]:
        """Each row's and instance's ``key`` of its cells, column by column."""
        return {
            r: {n: [c[key] for c in cells] for n, cells in by.items()} for r, by in played.items()
        }

    means, errs, first = of("mean_return"), of("stderr"), of("first_catch_rate")["DR"]
    normalized = {n: over_ceiling(means["DR"][n], c) for n, c in means["specialist"].items()}
    split = {  # no factors where a specialist is too weak to normalize by
        n: tuple(
            np.where(np.isfinite(normalized[n]), f, np.nan).tolist()
            for f in factors(played["DR"][n], played["specialist"][n])
        )
        for n in normalized
    }
    for stem, table in (("robustness", means["DR"]), ("mip", means["MI-P"])):
        atomic_write_text(out / f"{stem}.csv", table_csv(table, columns=columns))
    atomic_write_text(out / "specialists.csv", table_csv(means["specialist"], columns=columns))
    atomic_write_text(out / "robustness_normalized.csv", table_csv(normalized, columns=columns))
    atomic_write_text(out / "first_catch.csv", table_csv(first, columns=columns))
    rows = {
        f"{n}/{part}": f for n, pair in split.items() for part, f in zip(PARTS, pair, strict=True)
    }
    atomic_write_text(out / "robustness_factors.csv", table_csv(rows, columns=columns))
    summary = _summary(normalized, columns)
    for i, part in enumerate(PARTS):
        cells = np.array([pair[i] for pair in split.values()], float).ravel()
        median = float(np.nanmedian(cells)) if np.isfinite(cells).any() else float("nan")
        summary[f"median {part} ratio"] = median
    over = "the six" if columns == list(MODELS) else ", ".join(columns)
    summary["instances"] = len(instances)
    summary[f"DR mean over {over}, per instance"] = {
        n: float(np.mean(r)) for n, r in means["DR"].items()
    }
    summary[f"DR min over {over}, per instance"] = {
        n: float(min(r)) for n, r in means["DR"].items()
    }
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    md = [
        f"# The DR patroller on {len(instances)} new instances ({vertices} vertices, seeds "
        f"{', '.join(map(str, seeds))}): mean return over {budget['episodes']} games",
        "",
        table_md(means["DR"], errs["DR"], columns=columns),
        "",
        "## MI-P",
        "",
        table_md(means["MI-P"], errs["MI-P"], columns=columns),
        "",
        f"## Specialists on {len(sampled)} of them",
        "",
        table_md(means["specialist"], errs["specialist"], columns=columns),
        "",
        "## The DR patroller normalized by the specialists",
        "",
        table_md(normalized, digits=2, columns=columns),
        "",
        f"Median of each instance's smallest normalized column: "
        f"{summary['median min normalized']:.2f}; worst: {summary['worst']:.2f}; columns under "
        f"{FLOOR:g}: {', '.join(summary[f'columns under {FLOOR:g}']) or 'none'}.",
        "",
        "## Where it falls short of the specialists",
        "",
        "Each normalized cell above is the product of two ratios to the specialist: the chance",
        "to catch a game's first attack (before any capture tells the patroller whom it faces)",
        "and the captures of the games that caught it (`robustness_factors.csv`). First catch:",
        "",
        table_md({n: pair[0] for n, pair in split.items()}, digits=2, columns=columns, bold=False),
        "",
        "Captures after a first catch:",
        "",
        table_md({n: pair[1] for n, pair in split.items()}, digits=2, columns=columns, bold=False),
        "",
        f"Medians over the cells: {summary['median first catch ratio']:.2f} (first catch), "
        f"{summary['median after first catch ratio']:.2f} (after it).",
        "",
        "The DR patroller's chance to catch a game's first attack, on every instance "
        "(`first_catch.csv`):",
        "",
        table_md(first, digits=2, columns=columns, bold=False),
    ]
    atomic_write_text(out / "robustness.md", "\n".join(md) + "\n")
    return runner.record(
        out,
        seeds=list(seeds),
        sampled=sampled,
        columns=columns,
        budget=budget,
        dr_config=dr.to_dict(),
    )
