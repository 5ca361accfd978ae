"""The paper's experiments in one call each: Table I and II with Fig. 2, and the state ablation.

:func:`reproduce_table1` trains the six specialists (one jitted program), the
domain-randomization variants (a second one) and the DR patrollers beyond the paper
(:data:`BEYOND_PAPER`: the belief block, and a student distilled from the six specialists) on
an instance, evaluates them and MI-P against all six
attackers and against a best-response attacker trained against each (the ``BR`` column,
:mod:`patrolrl.experiments.exploit`), and writes the tables (CSV and Markdown, raw and
normalized by the best specialist of each column), the figures and ``run.json``
(command, commit, config, machine, wall time of each stage). Given several instance seeds it
repeats this per instance and summarizes every cell as mean and sd across instances.
:func:`reproduce_ablation` trains against MIA and PA with the full state, without the
history, and without the idleness. Both skip trainings already finished in ``out``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.adversaries.train import AttackerConfig
from patrolrl.experiments.evaluate import CellResult, evaluate
from patrolrl.experiments.exploit import best_response_column
from patrolrl.experiments.plots import plot_curves, plot_dr_per_model, plot_heatmap
from patrolrl.fileio import atomic_write_text
from patrolrl.game.env import make_params
from patrolrl.game.types import ObsConfig
from patrolrl.instances import Instance, generate_instance
from patrolrl.patrollers import get_patroller, max_idleness_patroller
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.config import DR_DEFAULTS, TrainConfig
from patrolrl.training.group import train_group
from patrolrl.training.ppo import obs_config

MODELS = ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")
# Table I's last column: the return against a best-response attacker trained against the row
# (``patrolrl exploit``), the lower bound on the row's exploitability.
WITH_BR = (*MODELS, "BR")
DR_VARIANTS: dict[str, dict[str, Any]] = {
    "DR-PPO-uniform": {"dr_mode": "uniform"},  # the paper's: a model drawn per game, uniformly
    "DR-PPO-balanced": {"dr_mode": "balanced"},  # equal shares of steps per model
    "DR-PPO-permodel": {"dr_mode": "uniform", "per_model_advantages": True},
    "DR-PPO-adaptive": {"dr_mode": "adaptive"},  # balanced, tilted towards the weakest model
}
# DR patrollers beyond the paper, each one run (docs/dr.md has the variants they were chosen
# from). The recommended one, the DR-PPO row: PPO with the last-capture and belief blocks,
# equal steps per model and per-model advantages (``RECOMMENDED_DR_SETTINGS``, also the
# default of `patrolrl train --attacker dr`). The distilled one adds the six specialists as
# teachers after each game's first capture (``"teachers": True`` stands for them).
RECOMMENDED_DR_SETTINGS: dict[str, Any] = DR_DEFAULTS
BEYOND_PAPER: dict[str, dict[str, Any]] = {
    "DR-PPO-belief": RECOMMENDED_DR_SETTINGS,
    "DR-PPO-distilled": {**RECOMMENDED_DR_SETTINGS, "teachers": True},
}
RECOMMENDED_DR = "DR-PPO-belief"
PAPER_MIP = (17.3, 3.9, 3.1, 5.1, 0.4, 0.9)

# Budgets (env steps per run), chosen from learning curves on this project's 2-core machine:
# see docs/reproduction.md.
FULL_BUDGET = {
    "specialist_steps": 4_000_000,
    "dr_steps": 16_000_000,
    "beyond_paper_steps": 24_000_000,
    "br_steps": 400_000,
    "episodes": 5000,
}
QUICK_BUDGET = {
    "specialist_steps": 8192,
    "dr_steps": 8192,
    "beyond_paper_steps": 8192,
    "br_steps": 512,
    "episodes": 100,
}
QUICK_CONFIG = {"num_envs": 32, "num_steps": 32, "num_minibatches": 2, "update_epochs": 2}


def _budget(
    quick: bool, specialist_steps: int | None, dr_steps: int | None, episodes: int | None
) -> dict[str, int]:
    b = dict(QUICK_BUDGET if quick else FULL_BUDGET)
    for key, value in (
        ("specialist_steps", specialist_steps),
        ("dr_steps", dr_steps),
        ("episodes", episodes),
    ):
        if value is not None:
            b[key] = value
    return b


def _br_config(budget: dict[str, int], seed: int) -> AttackerConfig:
    """The best-response attackers' training at ``budget["br_steps"]`` decisions."""
    cfg = AttackerConfig(total_steps=budget["br_steps"], seed=seed)
    if budget["br_steps"] < cfg.batch_size:  # a smoke-test budget: a smaller batch
        cfg = dataclasses.replace(cfg, num_envs=32, num_steps=8)
    return cfg


def _base_config(quick: bool, seed: int, base: TrainConfig | None) -> TrainConfig:
    cfg = base or TrainConfig()
    cfg = cfg.replace(seed=seed)
    return cfg.replace(**QUICK_CONFIG) if quick else cfg


def _run_game(run_dir: Path | None, instance: Instance, config: TrainConfig) -> tuple[Any, Any]:
    """``(patroller, game params)`` of a run (MI-P for None) on ``instance``."""
    spec = get_patroller(run_dir) if run_dir is not None else max_idleness_patroller
    params = make_params(
        instance,
        "dr",
        obs=obs_config(config) if run_dir is not None else ObsConfig(),
        horizon=config.horizon,
        capture_reward=config.capture_reward,
        failure_penalty=config.failure_penalty,
    )
    return spec, params


def _evaluate_run(
    run_dir: Path,
    instance: Instance,
    config: TrainConfig,
    episodes: int,
    seed: int,
    show_progress: bool,
) -> list[CellResult]:
    spec, params = _run_game(run_dir, instance, config)
    return evaluate(
        spec, params, MODELS, episodes, seed, name=run_dir.name, show_progress=show_progress
    )


def _table_csv(
    rows: dict[str, list[float]], header: str = "patroller", columns: Sequence[str] = MODELS
) -> str:
    lines = [",".join([header, *columns])]
    for name, vals in rows.items():
        lines.append(",".join([name] + [f"{v:.4f}" for v in vals]))
    return "\n".join(lines) + "\n"


def _normalized(means: dict[str, list[float]]) -> dict[str, list[float]]:
    """Each cell divided by the best specialist (``PPO-<MODEL>`` row) of its column."""
    spec = np.array([v for n, v in means.items() if n.startswith("PPO-")])
    best = np.maximum(spec.max(axis=0), 1e-9)
    return {n: (np.asarray(v) / best).tolist() for n, v in means.items()}


def _train_single(
    config: TrainConfig, instance: Instance, run_dir: Path, show_progress: bool, command: str
) -> dict[str, Any]:
    """Train one run (resuming an unfinished one, skipping a finished one); its timings."""
    from patrolrl.training.run import train_run

    status = run_dir / "status.json"
    if status.exists() and json.loads(status.read_text()).get("finished"):
        return {"skipped": True}
    resume = (run_dir / "config.json").exists()
    result = train_run(
        None if resume else config,
        None if resume else instance,  # type: ignore[arg-type]
        run_dir,
        resume=resume,
        show_progress=show_progress,
        command=command,
    )
    return {"env_steps": result.env_steps, "wall_seconds": result.wall_time}


def _table_md(
    rows: dict[str, list[float]],
    errs: dict[str, list[float]] | None = None,
    digits: int = 1,
    columns: Sequence[str] = MODELS,
) -> str:
    names = list(rows)
    table = np.array([rows[n] for n in names])
    best = table.max(axis=0)
    out = ["| patroller | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for i, name in enumerate(names):
        cells = []
        for j in range(len(columns)):
            text = f"{table[i, j]:.{digits}f}"
            if errs is not None:
                text += f" ± {errs[name][j]:.{digits}f}"
            cells.append(f"**{text}**" if table[i, j] == best[j] else text)
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def _table2(
    rows: dict[str, list[float]], normalized: dict[str, list[float]], br: dict[str, float]
) -> tuple[str, str]:
    csv_lines = ["patroller,average,worst_case,worst_attacker,min_normalized,vs_br"]
    md = [
        "| patroller | average | worst case (attacker) | min normalized | vs BR |",
        "|---|---|---|---|---|",
    ]
    avgs = {n: float(np.mean(v)) for n, v in rows.items()}
    worsts = {n: float(np.min(v)) for n, v in rows.items()}
    mins = {n: float(np.min(v)) for n, v in normalized.items()}
    best_avg, best_worst, best_min = max(avgs.values()), max(worsts.values()), max(mins.values())
    for n, v in rows.items():
        wa = MODELS[int(np.argmin(v))]
        csv_lines.append(f"{n},{avgs[n]:.4f},{worsts[n]:.4f},{wa},{mins[n]:.4f},{br[n]:.4f}")
        a = f"**{avgs[n]:.1f}**" if avgs[n] == best_avg else f"{avgs[n]:.1f}"
        w = f"**{worsts[n]:.1f}**" if worsts[n] == best_worst else f"{worsts[n]:.1f}"
        m = f"**{mins[n]:.2f}**" if mins[n] == best_min else f"{mins[n]:.2f}"
        md.append(f"| {n} | {a} | {w} ({wa}) | {m} | {br[n]:.2f} |")
    return "\n".join(csv_lines) + "\n", "\n".join(md) + "\n"


def reproduce_one(
    out: Path,
    instance: Instance,
    budget: dict[str, int],
    config: TrainConfig,
    seed: int,
    show_progress: bool,
    command: str,
) -> dict[str, Any]:
    """Table I/II and figures for one instance into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    stages: dict[str, float] = {}
    runs = out / "runs"
    t0 = time.perf_counter()
    spec_cfg = config.replace(total_steps=budget["specialist_steps"])
    specialists = {f"PPO-{m}": spec_cfg.replace(attacker=m) for m in MODELS}
    info_spec = train_group(specialists, instance, runs, show_progress, "specialists")
    stages["train_specialists"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dr_cfg = config.replace(total_steps=budget["dr_steps"], attacker="dr")
    variants = {name: dr_cfg.replace(**over) for name, over in DR_VARIANTS.items()}
    info_dr = train_group(variants, instance, runs, show_progress, "domain-randomization")
    stages["train_dr"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    teachers = tuple(str((runs / n).resolve()) for n in specialists)
    beyond: dict[str, TrainConfig] = {}
    info_beyond = {}
    for name, over in BEYOND_PAPER.items():
        over = dict(over, teachers=teachers if over.get("teachers") else ())
        beyond[name] = config.replace(
            total_steps=budget["beyond_paper_steps"], attacker="dr", **over
        )
        info_beyond[name] = _train_single(
            beyond[name], instance, runs / name, show_progress, command
        )
    stages["train_dr_beyond_paper"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    episodes = budget["episodes"]
    cells: dict[str, list[CellResult]] = {}
    for name, cfg in {**specialists, **variants, **beyond}.items():
        cells[name] = _evaluate_run(runs / name, instance, cfg, episodes, seed, show_progress)
    _, mip_params = _run_game(None, instance, config)
    cells["MI-P"] = evaluate(
        max_idleness_patroller,
        mip_params,
        MODELS,
        episodes,
        seed,
        name="MI-P",
        show_progress=show_progress,
    )
    stages["evaluate"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    trained = {**specialists, **variants, **beyond}
    games = {n: _run_game(runs / n, instance, c) for n, c in trained.items()}
    games["MI-P"] = (max_idleness_patroller, mip_params)
    br = best_response_column(
        games,
        out / "best_responses",
        _br_config(budget, seed),
        episodes=episodes,
        seed=seed,
        show_progress=show_progress,
        meta={"instance": instance.name, "command": command},
    )
    stages["best_responses"] = time.perf_counter() - t0

    others = [n for n in BEYOND_PAPER if n != RECOMMENDED_DR]
    order = [f"PPO-{m}" for m in MODELS] + ["MI-P", "DR-PPO"] + list(DR_VARIANTS) + others
    source = {n: n for n in order}
    source["DR-PPO"] = RECOMMENDED_DR
    means = {n: [c.mean_return for c in cells[source[n]]] for n in order}
    errs = {n: [c.stderr for c in cells[source[n]]] for n in order}
    normalized = _normalized(means)
    br_means = {n: br[source[n]]["best_response_return"] for n in order}
    with_br = {n: [*means[n], br_means[n]] for n in order}
    errs_br = {n: [*errs[n], br[source[n]]["best_response_stderr"]] for n in order}
    atomic_write_text(out / "table1.csv", _table_csv(with_br, columns=WITH_BR))
    atomic_write_text(out / "table1_stderr.csv", _table_csv(errs_br, columns=WITH_BR))
    atomic_write_text(out / "table1.md", _table_md(with_br, errs_br, columns=WITH_BR))
    atomic_write_text(out / "table1_normalized.csv", _table_csv(normalized))
    atomic_write_text(out / "table1_normalized.md", _table_md(normalized, digits=2))
    t2_csv, t2_md = _table2(means, normalized, br_means)
    atomic_write_text(out / "table2.csv", t2_csv)
    atomic_write_text(out / "table2.md", t2_md)
    atomic_write_text(
        out / "cells.json",
        json.dumps({n: [c.as_dict() for c in v] for n, v in cells.items()}, indent=1) + "\n",
    )

    t0 = time.perf_counter()
    curve_runs = [runs / f"PPO-{m}" for m in MODELS] + [runs / RECOMMENDED_DR]
    plot_curves(
        curve_runs,
        out / "fig2_learning_curves.png",
        labels=[f"PPO-{m}" for m in MODELS] + [f"DR-PPO ({RECOMMENDED_DR})"],
        per_model=False,
        logy=True,
        title=f"Learning curves on {instance.name} (each against its training attacker)",
    )
    dr_names = [*DR_VARIANTS, *BEYOND_PAPER]
    plot_dr_per_model([runs / n for n in dr_names], dr_names, out / "fig_dr_per_model.png")
    table = np.array([means[n] for n in order])
    plot_heatmap(
        table,
        order,
        MODELS,
        out / "table1_heatmap.png",
        f"Mean return, {episodes} games per cell ({instance.name})",
    )
    stages["figures"] = time.perf_counter() - t0
    run = {
        "command": command,
        "commit": git_commit(),
        "instance": instance.name,
        "budget": budget,
        "config": config.to_dict(),
        "dr_variants": DR_VARIANTS,
        "recommended_dr": RECOMMENDED_DR,
        "seed": seed,
        "machine": machine_info(),
        "stage_seconds": stages,
        "training": {"specialists": info_spec, "dr": info_dr, "dr_beyond_paper": info_beyond},
        "wall_seconds": sum(stages.values()),
    }
    atomic_write_text(out / "run.json", json.dumps(run, indent=1) + "\n")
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
    use_ray: bool = False,
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Table I, Table II and the figures on one or several generated instances.

    With ``use_ray``, each instance is a Ray task (:mod:`patrolrl.integrations.ray_tasks`),
    on a local Ray or the cluster at ``ray_address``.
    """
    out = Path(out)
    budget = _budget(quick, specialist_steps, dr_steps, episodes)
    if br_steps is not None:
        budget["br_steps"] = br_steps
    cfg = _base_config(quick, seed, config)
    command = command or " ".join(sys.argv)
    t0 = time.perf_counter()
    calls = []
    for s in instance_seeds:
        inst = generate_instance(vertices, s)
        where = out if len(instance_seeds) == 1 else out / f"instance_seed_{s}"
        calls.append(
            (where.resolve(), inst, budget, cfg, seed, show_progress and not use_ray, command)
        )
    if use_ray:
        from patrolrl.integrations.ray_tasks import map_tasks

        done = map_tasks(reproduce_one, calls, address=ray_address)
    else:
        done = [reproduce_one(*args) for args in calls]
    results = dict(zip(instance_seeds, done, strict=True))
    if len(instance_seeds) > 1:
        _summarize(out, results, instance_seeds)
    summary = {"wall_seconds": time.perf_counter() - t0, "instance_seeds": list(instance_seeds)}
    if len(instance_seeds) > 1:
        atomic_write_text(
            out / "run.json",
            json.dumps(
                {
                    "command": command,
                    "commit": git_commit(),
                    "budget": budget,
                    "config": cfg.to_dict(),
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


def _summarize(out: Path, results: dict[int, dict[str, Any]], seeds: Sequence[int]) -> None:
    names = list(results[seeds[0]]["means"])
    stack = {n: np.array([results[s]["means"][n] for s in seeds]) for n in names}
    mean = {n: stack[n].mean(0).tolist() for n in names}
    sd = {n: stack[n].std(0, ddof=1).tolist() for n in names}
    atomic_write_text(out / "table1_mean.csv", _table_csv(mean))
    atomic_write_text(out / "table1_sd.csv", _table_csv(sd))
    md = [f"Mean ± sd across instance seeds {', '.join(map(str, seeds))}.", "", _table_md(mean, sd)]
    avg = {n: [float(stack[n].mean(1).mean()), float(stack[n].mean(1).std(ddof=1))] for n in names}
    worst = {n: [float(stack[n].min(1).mean()), float(stack[n].min(1).std(ddof=1))] for n in names}
    md += ["", "| patroller | average | worst case |", "|---|---|---|"]
    md += [
        f"| {n} | {avg[n][0]:.1f} ± {avg[n][1]:.1f} | {worst[n][0]:.1f} ± {worst[n][1]:.1f} |"
        for n in names
    ]
    atomic_write_text(out / "table1_summary.md", "\n".join(md) + "\n")


ABLATIONS: dict[str, dict[str, bool]] = {
    "full": {},
    "no-history": {"include_history": False},
    "no-idleness": {"include_idleness": False},
}


def reproduce_ablation(
    out: str | Path,
    vertices: int = 10,
    instance_seed: int = 0,
    attackers: Sequence[str] = ("MIA", "PA"),
    steps: int | None = None,
    episodes: int | None = None,
    quick: bool = False,
    seed: int = 0,
    config: TrainConfig | None = None,
    show_progress: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """The state ablation (the paper's Fig. 3 and 4): one PNG per attacker and a CSV."""
    out = Path(out)
    budget = _budget(quick, steps, None, episodes)
    cfg = _base_config(quick, seed, config).replace(total_steps=budget["specialist_steps"])
    inst = generate_instance(vertices, instance_seed)
    stages: dict[str, float] = {}
    rows = ["attacker,state,mean_return,stderr,mean_captures,mean_length"]
    for state, over in ABLATIONS.items():
        t0 = time.perf_counter()
        group = {f"{a}-{state}": cfg.replace(attacker=a, **over) for a in attackers}
        train_group(group, inst, out / "runs", show_progress, f"ablation-{state}")
        stages[f"train_{state}"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        for a in attackers:
            run_dir = out / "runs" / f"{a}-{state}"
            spec = get_patroller(run_dir)
            params = make_params(inst, a, obs=spec.obs, horizon=cfg.horizon)
            (cell,) = evaluate(
                spec.act,
                params,
                [a],
                budget["episodes"],
                seed,
                name=run_dir.name,
                show_progress=show_progress,
            )
            rows.append(
                f"{a},{state},{cell.mean_return:.4f},{cell.stderr:.4f},"
                f"{cell.mean_captures:.4f},{cell.mean_length:.2f}"
            )
        stages[f"evaluate_{state}"] = time.perf_counter() - t0
    atomic_write_text(out / "ablation.csv", "\n".join(rows) + "\n")
    for a in attackers:
        plot_curves(
            [out / "runs" / f"{a}-{s}" for s in ABLATIONS],
            out / f"ablation_{a}.png",
            labels=[f"{s}" for s in ABLATIONS],
            per_model=False,
            title=f"State ablation against {a} ({inst.name})",
        )
    run = {
        "command": command or " ".join(sys.argv),
        "commit": git_commit(),
        "instance": inst.name,
        "budget": budget,
        "config": cfg.to_dict(),
        "machine": machine_info(),
        "stage_seconds": stages,
        "wall_seconds": sum(stages.values()),
    }
    atomic_write_text(out / "run.json", json.dumps(run, indent=1) + "\n")
    return run


__all__ = ["reproduce_ablation", "reproduce_table1"]
