"""Table I and II with Fig. 2: the paper's main experiment, and beyond it.

:func:`reproduce_table1` trains the six specialists (one jitted program), the
domain-randomization variants (a second one) and the DR patrollers beyond the paper
(:data:`BEYOND_PAPER`: the belief block, and a student distilled from the six specialists) on
an instance, evaluates them and MI-P against all six attackers and against a best-response
attacker trained against each (the ``BR`` column, :mod:`patrolrl.experiments.exploit`), and
writes the tables (CSV and Markdown, raw and normalized by the best specialist of each
column), the figures and ``run.json`` (command, commit, config, machine, wall time of each
stage). Given several instance seeds it repeats this per instance (optionally as Ray tasks)
and summarizes every cell as mean and sd across instances. Its stages run on
:mod:`.stages`, so a rerun skips what is done.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.adversaries.train import AttackerConfig
from patrolrl.errors import PatrolError
from patrolrl.experiments.evaluate import CellResult
from patrolrl.experiments.exploit import best_response_column
from patrolrl.experiments.plots import plot_curves, plot_dr_per_model, plot_heatmap
from patrolrl.experiments.stages import (
    Stages,
    base_config,
    cached_cells,
    make_budget,
    policy_digest,
    run_game,
    train_single,
)
from patrolrl.experiments.tables import (
    MODELS,
    WITH_BR,
    normalize_by_specialists,
    summarize,
    table2,
    table_csv,
    table_md,
)
from patrolrl.experiments.unseen import unseen_columns, unseen_summary
from patrolrl.fileio import atomic_write_text
from patrolrl.instances import Instance, generate_instance
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.config import DR_DEFAULTS, TrainConfig
from patrolrl.training.group import train_group

DR_VARIANTS: dict[str, dict[str, Any]] = {
    "DR-PPO-uniform": {"dr_mode": "uniform"},  # the paper's: a model drawn per game, uniformly
    "DR-PPO-balanced": {"dr_mode": "balanced"},  # equal shares of steps per model
    "DR-PPO-permodel": {"dr_mode": "uniform", "per_model_advantages": True},
    "DR-PPO-adaptive": {"dr_mode": "adaptive"},  # balanced, tilted towards the weakest model
}


# DR patrollers beyond the paper, each one run (docs/dr.md has the variants they were chosen
# from). The recommended one, the DR-PPO row: PPO with the last-capture and belief blocks,
# adaptive weights and per-model advantages (``RECOMMENDED_DR_SETTINGS``: TrainConfig's
# defaults, what `patrolrl train` trains). The distilled one adds the six specialists as
# teachers after each game's first capture (``"teachers": True`` stands for them).
RECOMMENDED_DR_SETTINGS: dict[str, Any] = DR_DEFAULTS


BEYOND_PAPER: dict[str, dict[str, Any]] = {
    "DR-PPO-belief": RECOMMENDED_DR_SETTINGS,
    "DR-PPO-distilled": {**RECOMMENDED_DR_SETTINGS, "teachers": True},
}


RECOMMENDED_DR = "DR-PPO-belief"

# Runs a function over a list of argument tuples, returning the results in order.
MapCalls = Callable[[Callable[..., Any], list[tuple[Any, ...]]], Sequence[Any]]


# The specialists' observation (`--specialist-obs`): the paper's state, or the optional blocks
# DR-PPO reads (its last-capture and belief blocks), so that they are compared on one footing.
OBS_SETTINGS = ("last_capture", "mean_idleness", "belief")
SPECIALIST_OBS: dict[str, dict[str, Any]] = {
    "paper": {},
    "dr": {k: v for k, v in RECOMMENDED_DR_SETTINGS.items() if k in OBS_SETTINGS},
}


# What `--skip` may leave out: the BR column and every row but the paper's and ``DR-PPO``.
SKIPPABLE = (
    "BR",
    "unseen",  # the unseen suite's columns of Table II (experiments.unseen)
    *(n for n in (*DR_VARIANTS, *BEYOND_PAPER) if n != RECOMMENDED_DR),
)


def check_skip(names: Sequence[str]) -> frozenset[str]:
    """The parts of Table I to leave out, checked against :data:`SKIPPABLE`."""
    for name in names:
        if name not in SKIPPABLE:
            raise PatrolError(f"--skip: unknown part {name!r}; one of {', '.join(SKIPPABLE)}")
    return frozenset(names)


PAPER_MIP = (17.3, 3.9, 3.1, 5.1, 0.4, 0.9)


def br_config(budget: dict[str, int], seed: int) -> AttackerConfig:
    """The best-response attackers' training at ``budget["br_steps"]`` decisions."""
    cfg = AttackerConfig(total_steps=budget["br_steps"], seed=seed)
    if budget["br_steps"] < cfg.batch_size:  # a smoke-test budget: a smaller batch
        cfg = dataclasses.replace(cfg, num_envs=32, num_steps=8)
    return cfg


def recorded_config(config: TrainConfig) -> dict[str, Any]:
    """The base config as ``run.json`` records it. Its ``total_steps`` is left out: no row
    trains for it, since each group's steps come from the budget (``run.json``'s
    ``budget``), which is what ran."""
    return {k: v for k, v in config.to_dict().items() if k != "total_steps"}


def reproduce_one(
    out: Path,
    instance: Instance,
    budget: dict[str, int],
    config: TrainConfig,
    seed: int,
    show_progress: bool,
    command: str,
    skip: frozenset[str] = frozenset(),
    specialist_obs: str = "dr",
    unseen: Sequence[str] = (),
) -> dict[str, Any]:
    """Table I/II and figures for one instance into ``out``, without the parts in ``skip``
    (names from :data:`SKIPPABLE`). Each row's cells are kept in ``out/cells/``, so an
    interrupted evaluation resumes at the row it lost. Table II's unseen columns play the
    attackers ``unseen`` (by default the unseen suite) in ``out/unseen/``."""
    out.mkdir(parents=True, exist_ok=True)
    runner = Stages(command)
    runs = out / "runs"
    with runner.stage("train_specialists"):
        spec_cfg = config.replace(
            total_steps=budget["specialist_steps"], **SPECIALIST_OBS[specialist_obs]
        )
        specialists = {f"PPO-{m}": spec_cfg.replace(attacker=m) for m in MODELS}
        info_spec = train_group(specialists, instance, runs, show_progress, "specialists")
    with runner.stage("train_dr"):
        dr_cfg = config.replace(total_steps=budget["dr_steps"], attacker="dr")
        variants = {
            name: dr_cfg.replace(**over) for name, over in DR_VARIANTS.items() if name not in skip
        }
        info_dr = (
            train_group(variants, instance, runs, show_progress, "domain-randomization")
            if variants
            else {"skipped": True}
        )
    with runner.stage("train_dr_beyond_paper"):
        teachers = tuple(str((runs / n).resolve()) for n in specialists)
        beyond: dict[str, TrainConfig] = {}
        info_beyond = {}
        for name, over in BEYOND_PAPER.items():
            if name in skip:
                continue
            over = dict(over, teachers=teachers if over.get("teachers") else ())
            beyond[name] = config.replace(
                total_steps=budget["beyond_paper_steps"], attacker="dr", **over
            )
            info_beyond[name] = train_single(
                beyond[name], instance, runs / name, show_progress, command
            )

    episodes = budget["episodes"]
    trained = {**specialists, **variants, **beyond}
    # Every evaluated row and its run (None: MI-P, on the base config).
    row_dirs: dict[str, Path | None] = {**{n: runs / n for n in trained}, "MI-P": None}
    with runner.stage("evaluate"):
        cells: dict[str, list[CellResult]] = {}
        for name, run_dir in row_dirs.items():
            rows = cached_cells(
                out / "cells" / f"{name}-{episodes}games-seed{seed}.json",
                run_dir,
                instance,
                trained.get(name, config),
                episodes,
                seed,
                show_progress,
            )
            cells[name] = [CellResult(**r) for r in rows]

    suite = None
    if "unseen" not in skip:
        rows = {n: (d, trained.get(n, config)) for n, d in row_dirs.items()}
        names = unseen_columns(unseen)
        suite = unseen_summary(
            out / "unseen", instance, rows, config, names, budget, seed, runner, show_progress
        )
    br: dict[str, dict[str, float]] | None = None
    if "BR" not in skip:
        with runner.stage("best_responses"):
            games = {n: run_game(d, instance, trained.get(n, config)) for n, d in row_dirs.items()}
            br = best_response_column(
                games,
                out / "best_responses",
                br_config(budget, seed),
                episodes=episodes,
                seed=seed,
                show_progress=show_progress,
                meta={"instance": instance.name, "command": command},
                digests={n: policy_digest(d) for n, d in row_dirs.items()},
            )

    others = [n for n in BEYOND_PAPER if n != RECOMMENDED_DR and n not in skip]
    order = [f"PPO-{m}" for m in MODELS] + ["MI-P", "DR-PPO"] + list(variants) + others
    source = {n: n for n in order}
    source["DR-PPO"] = RECOMMENDED_DR
    means = {n: [c.mean_return for c in cells[source[n]]] for n in order}
    errs = {n: [c.stderr for c in cells[source[n]]] for n in order}
    normalized = normalize_by_specialists(means)
    if br is None:
        br_means = None
        with_br, errs_br, columns = means, errs, MODELS
    else:
        br_means = {n: br[source[n]]["best_response_return"] for n in order}
        with_br = {n: [*means[n], br_means[n]] for n in order}
        errs_br = {n: [*errs[n], br[source[n]]["best_response_stderr"]] for n in order}
        columns = WITH_BR
    atomic_write_text(out / "table1.csv", table_csv(with_br, columns=columns))
    atomic_write_text(out / "table1_stderr.csv", table_csv(errs_br, columns=columns))
    atomic_write_text(out / "table1.md", table_md(with_br, errs_br, columns=columns))
    atomic_write_text(out / "table1_normalized.csv", table_csv(normalized))
    atomic_write_text(out / "table1_normalized.md", table_md(normalized, digits=2))
    by_row = {n: suite[source[n]] for n in order} if suite is not None else None
    t2_csv, t2_md = table2(means, normalized, br_means, by_row)
    atomic_write_text(out / "table2.csv", t2_csv)
    atomic_write_text(out / "table2.md", t2_md)
    atomic_write_text(
        out / "cells.json",
        json.dumps({n: [c.as_dict() for c in v] for n, v in cells.items()}, indent=1) + "\n",
    )

    with runner.stage("figures"):
        curve_runs = [runs / f"PPO-{m}" for m in MODELS] + [runs / RECOMMENDED_DR]
        plot_curves(
            curve_runs,
            out / "fig2_learning_curves.png",
            labels=[f"PPO-{m}" for m in MODELS] + [f"DR-PPO ({RECOMMENDED_DR})"],
            per_model=False,
            logy=True,
            title=f"Learning curves on {instance.name} (each against its training attacker)",
        )
        dr_names = [*variants, *beyond]
        plot_dr_per_model([runs / n for n in dr_names], dr_names, out / "fig_dr_per_model.png")
        plot_heatmap(
            np.array([means[n] for n in order]),
            order,
            MODELS,
            out / "table1_heatmap.png",
            f"Mean return, {episodes} games per cell ({instance.name})",
        )
    run = runner.record(
        out,
        instance=instance.name,
        budget=budget,
        config=recorded_config(config),
        dr_variants=DR_VARIANTS,
        recommended_dr=RECOMMENDED_DR,
        skipped=sorted(skip),
        specialist_obs=specialist_obs,
        unseen=None if suite is None else names,
        seed=seed,
        training={"specialists": info_spec, "dr": info_dr, "dr_beyond_paper": info_beyond},
    )
    return {"means": means, "errs": errs, "run": run}


def reproduce_table1(
    out: str | Path,
    vertices: int = 10,
    instance_seeds: Sequence[int] = (0,),
    specialist_steps: int | None = None,
    dr_steps: int | None = None,
    episodes: int | None = None,
    quick: bool = False,
    seed: int = 0,
    config: TrainConfig | None = None,
    show_progress: bool = True,
    command: str | None = None,
    br_steps: int | None = None,
    map_calls: MapCalls | None = None,
    skip: Sequence[str] = (),
    specialist_obs: str = "dr",
    unseen: Sequence[str] = (),
) -> dict[str, Any]:
    """Table I, Table II and the figures on one or several generated instances.

    Each instance is one call of :func:`reproduce_one`; ``map_calls(fn, calls)`` runs them
    and returns their results in order (by default one after the other, here; ``patrolrl
    reproduce --ray`` passes :func:`patrolrl.integrations.ray_tasks.map_tasks`, which makes
    each a Ray task). Progress bars show only for calls run here.
    """
    out = Path(out)
    skipped = check_skip(skip)
    if specialist_obs not in SPECIALIST_OBS:
        raise PatrolError(
            f"--specialist-obs: {specialist_obs!r} is not one of {', '.join(SPECIALIST_OBS)}"
        )
    budget = make_budget(quick, specialist_steps, dr_steps, episodes)
    if br_steps is not None:
        budget["br_steps"] = br_steps
    cfg = base_config(quick, seed, config)
    command = command or " ".join(sys.argv)
    t0 = time.perf_counter()
    calls = []
    for s in instance_seeds:
        inst = generate_instance(vertices, s)
        where = out if len(instance_seeds) == 1 else out / f"instance_seed_{s}"
        calls.append(
            (
                where.resolve(),
                inst,
                budget,
                cfg,
                seed,
                show_progress and map_calls is None,
                command,
                skipped,
                specialist_obs,
                tuple(unseen),
            )
        )
    if map_calls is not None:
        done = list(map_calls(reproduce_one, calls))
    else:
        done = [reproduce_one(*args) for args in calls]
    results = dict(zip(instance_seeds, done, strict=True))
    if len(instance_seeds) > 1:
        summarize(out, results, instance_seeds)
    summary = {"wall_seconds": time.perf_counter() - t0, "instance_seeds": list(instance_seeds)}
    if len(instance_seeds) > 1:
        atomic_write_text(
            out / "run.json",
            json.dumps(
                {
                    "command": command,
                    "commit": git_commit(),
                    "budget": budget,
                    "skipped": sorted(skipped),
                    "specialist_obs": specialist_obs,
                    "config": recorded_config(cfg),
                    "machine": machine_info(),
                    **summary,
                    "per_instance_seconds": {
                        str(s): r["run"]["wall_seconds"] for s, r in results.items()
                    },
                },
                indent=1,
            )
            + "\n",
        )
    return {"results": results, **summary}
