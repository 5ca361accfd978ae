"""Generalization to attackers a patroller never trained against (``patrolrl reproduce
generalization``): rows of patrollers, columns of the six models and of the unseen suite
(:mod:`patrolrl.adversaries.zoo`), each cell normalized by a specialist trained on its
column's attacker.

A specialist is the strongest single-attacker patroller this project knows how to train:
the last-capture and belief blocks, with a belief that knows that attacker's rule (its only
model), for ``specialist_steps``. Rows are DR variants trained here (:data:`ROWS`), runs
trained elsewhere (``runs``), and MI-P. Its stages run on :mod:`.stages`: a rerun skips the
trainings and evaluations already done, and resumes an interrupted training.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.adversaries.zoo import zoo
from patrolrl.choices import split_attackers
from patrolrl.errors import PatrolError
from patrolrl.experiments.stages import (
    Stages,
    base_config,
    cached_cells,
    make_budget,
    train_single,
)
from patrolrl.experiments.tables import MODELS, table_csv, table_md
from patrolrl.fileio import atomic_write_csv, atomic_write_text
from patrolrl.game.attackers import attacker_set, canonical_name
from patrolrl.instances import Instance, generate_instance
from patrolrl.training.config import DR_DEFAULTS, TrainConfig

# The worst-case rows' priority_temperature: a favourite whose first-catch rate is lower by
# 0.1 is drawn e (2.7) times as often, lower by 0.5 e^5 (about 150) times.
WORST_TEMPERATURE = 10.0
# The DR variants a run trains (each against the six, the family or both).
ROWS: dict[str, dict[str, Any]] = {
    "paper-DR": {"attacker": "dr"},  # uniform DR on the paper's state
    "DR-PPO": {"attacker": "dr", **DR_DEFAULTS},  # the belief over the six's rules
    "DR-particles": {"attacker": "dr", **DR_DEFAULTS, "belief_mode": "particles"},
    "DR-family-particles": {"attacker": "dr+family", **DR_DEFAULTS, "belief_mode": "particles"},
    # the six and the intruders of fixed priorities, seven shares, with a belief that weighs
    # every such intruder (game.family.PRIORITY)
    "DR-priority-pairs": {
        "attacker": "MIA,AIA,MISA,SIA,MVA,PA,priority",
        **DR_DEFAULTS,
        "belief_mode": "particles",
        "particles": 32,
        "pair_hypotheses": True,
    },
    # the same two, with a worst-case curriculum over the favourite vertices of priority
    # (training.curriculum.favourite_statistics): the belief over the six's rules, or pairs
    "DR-worst-priority": {
        "attacker": "MIA,AIA,MISA,SIA,MVA,PA,priority",
        **DR_DEFAULTS,
        "priority_temperature": WORST_TEMPERATURE,
    },
    "DR-worst-priority-pairs": {
        "attacker": "MIA,AIA,MISA,SIA,MVA,PA,priority",
        **DR_DEFAULTS,
        "belief_mode": "particles",
        "particles": 32,
        "pair_hypotheses": True,
        "priority_temperature": WORST_TEMPERATURE,
    },
    # the belief over the six's rules read by a recurrent core (results/dr_variants' run)
    "GRU-belief": {"attacker": "dr", **DR_DEFAULTS, "policy": "gru", "dr_mode": "balanced"},
    "GRU-family": {  # a black box that assumes no rule: a recurrent core, no belief
        "attacker": "dr+family",
        **{**DR_DEFAULTS, "belief": False},
        "policy": "gru",
    },
}
DEFAULT_ROWS = ("DR-PPO", "DR-family-particles")


def specialist_config(base: TrainConfig, attacker: str, steps: int) -> TrainConfig:
    """The specialist of ``attacker``: its only model, the last-capture block, and a belief
    that knows its rule."""
    return base.replace(
        models=(attacker,),
        attacker=attacker,
        last_capture=True,
        belief=True,
        per_model_advantages=False,
        dr_mode="uniform",
        total_steps=steps,
    )


def specialist_dir(out: Path, i: int, column: str) -> Path:
    """Where the specialist of the ``i``-th column, ``column``, trains under ``out``."""
    return out / "specialists" / f"{i:02d}-{column.replace(':', '_').replace(',', '_')}"


def train_specialists(
    out: Path,
    inst: Instance,
    base: TrainConfig,
    columns: Sequence[str],
    steps: int,
    runner: Stages,
    show_progress: bool,
    stage: str = "train_specialists",
) -> dict[str, Path]:
    """Train (or find trained) the specialist of each column in ``out/specialists/``, as the
    stage ``stage`` of ``runner``; returns ``{column: run_dir}``."""
    specialists: dict[str, Path] = {}
    for i, col in enumerate(columns):
        cfg = specialist_config(base, col, steps)
        run_dir = specialist_dir(out, i, col)
        with runner.stage(stage):
            train_single(cfg, inst, run_dir, show_progress, runner.command)
        specialists[col] = run_dir
    return specialists


def specialist_cells(
    out: Path,
    inst: Instance,
    base: TrainConfig,
    specialists: Mapping[str, Path],
    episodes: int,
    seed: int,
    show_progress: bool,
) -> list[dict[str, Any]]:
    """Each specialist's cell against its own column (kept in ``out/cells/specialists/``),
    in a game of the specialists' columns."""
    columns = list(specialists)
    return [
        cached_cells(
            out / "cells" / "specialists" / f"{i:02d}.json",
            run_dir,
            inst,
            base,
            episodes,
            seed,
            show_progress,
            [col],
            columns,
        )[0]
        for i, (col, run_dir) in enumerate(specialists.items())
    ]


# A column whose specialist scores less than this per game (a fifth of a capture) gives no
# reference: its normalized cells are NaN and left out of the summary.
MIN_CEILING = 1.0


def over_ceiling(values: Sequence[float], ceiling: Sequence[float]) -> list[float]:
    """``values`` divided column by column by the specialists' ``ceiling``, NaN where the
    specialist scores under :data:`MIN_CEILING`."""
    best = np.where(np.asarray(ceiling) >= MIN_CEILING, np.asarray(ceiling), np.nan)
    return (np.asarray(values) / best).tolist()


def row_config(base: TrainConfig, row: str, steps: int) -> TrainConfig:
    """The DR variant ``row`` (:data:`ROWS`), trained ``steps``: against the six (and what the
    row draws per game), whatever else is registered, so that a user's models
    (``--attackers-file``) are columns, never a row's training games."""
    cfg = base.replace(**{"models": MODELS, **ROWS[row]}, total_steps=steps)
    return cfg.replace(models=tuple(cfg.model_names))  # as a run with the six alone names them


def leave_one_out_config(
    base: TrainConfig, held_out: str, steps: int, row: str = "DR-PPO"
) -> TrainConfig:
    """The DR variant ``row`` (:data:`ROWS`; by default the recommended DR patroller) trained
    without ``held_out``: not in its DR games and not in its belief (whose known models are
    the other five). What the row draws per game (``family``, ``priority``) it keeps."""
    settings = dict(ROWS[row])
    attacker = settings["attacker"]
    if "+" not in attacker and attacker.lower() not in ("dr", "all"):  # a list: drop it
        kept = [n for n in split_attackers(attacker) if canonical_name(n) != held_out]
        settings["attacker"] = ",".join(kept)
    rest = tuple(m for m in MODELS if m != held_out)
    return base.replace(**settings, models=rest, total_steps=steps)


def _loo_dir(row: str) -> str:
    """The folder of ``row``'s leave-one-out runs and cells (DR-PPO's as it always was)."""
    return "leave-one-out" if row == "DR-PPO" else f"leave-one-out-{row}"


def finite_mean_min(values: Sequence[float]) -> tuple[float, float]:
    """The mean and the smallest of the finite ``values`` (a column with no reference is
    NaN); NaN and NaN where none is finite."""
    kept = [v for v in values if np.isfinite(v)]
    return (float(np.mean(kept)), float(np.min(kept))) if kept else (np.nan, np.nan)


def _summary(row: Sequence[float], columns: Sequence[str]) -> dict[str, float]:
    pairs = [(v, c) for v, c in zip(row, columns, strict=True) if np.isfinite(v)]
    six = [v for v, c in pairs if c in MODELS]
    unseen = [v for v, c in pairs if c not in MODELS]
    out = {}
    for label, vals in (("six", six), ("unseen", unseen)):
        if vals:
            out[f"mean {label}"], out[f"min {label}"] = finite_mean_min(vals)
    out["columns"] = len(pairs)
    return out


def reproduce_generalization(
    out: str | Path,
    vertices: int = 10,
    instance_seed: int = 0,
    rows: Sequence[str] = DEFAULT_ROWS,
    runs: Mapping[str, str | Path] | None = None,
    columns: Sequence[str] | None = None,
    quick: bool = False,
    seed: int = 0,
    steps: int | None = None,
    dr_steps: int | None = None,
    episodes: int | None = None,
    leave_one_out: Sequence[str] = (),
    leave_one_out_rows: Sequence[str] = ("DR-PPO",),
    show_progress: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """Train the rows and the specialists, evaluate every cell (``columns``: by default the
    six and the unseen suite), and write
    ``generalization.csv`` (mean returns), ``generalization_normalized.csv`` and
    ``generalization.md``; returns the ``run.json`` record. For each of the six in
    ``leave_one_out`` and each of ``leave_one_out_rows``, also train
    :func:`leave_one_out_config` (``dr_steps``), play it against the model it never saw, and
    write ``leave_one_out.csv`` (DR-PPO's; ``leave_one_out-ROW.csv`` for another row). The
    rows train against the six whatever is registered (:func:`row_config`)."""
    out = Path(out)
    unknown = [r for r in (*rows, *leave_one_out_rows) if r not in ROWS]
    if unknown:
        raise PatrolError(f"rows: unknown row {unknown[0]!r} (choose from {', '.join(ROWS)})")
    budget = make_budget(quick, steps, dr_steps, episodes)
    if dr_steps is None and not quick:
        budget["dr_steps"] = budget["beyond_paper_steps"]
    base = base_config(quick, seed, None)
    inst = generate_instance(vertices, instance_seed)
    suite = zoo()  # registers the unseen attackers
    columns = list(attacker_set(columns).names) if columns else [*MODELS, *suite]
    held_out = list(attacker_set(leave_one_out).names) if leave_one_out else []
    for m in held_out:
        if m not in MODELS or m not in columns:
            raise PatrolError(
                f"--leave-one-out: {m!r} must be one of the six and one of the columns (its "
                "specialist is the reference)"
            )
    runner = Stages(command)
    patrollers: dict[str, Path | None] = {}
    for name in rows:
        cfg = row_config(base, name, budget["dr_steps"])
        with runner.stage(f"train_{name}"):
            train_single(cfg, inst, out / "runs" / name, show_progress, runner.command)
        patrollers[name] = out / "runs" / name
    for name, path in (runs or {}).items():
        patrollers[name] = Path(path)
    patrollers["MI-P"] = None
    specialists = train_specialists(
        out, inst, base, columns, budget["specialist_steps"], runner, show_progress
    )
    loo_rows = list(leave_one_out_rows) if held_out else []
    without = {(r, m): out / _loo_dir(r) / f"without-{m}" for r in loo_rows for m in held_out}
    for (r, m), run_dir in without.items():
        with runner.stage("train_leave_one_out"):
            cfg = leave_one_out_config(base, m, budget["dr_steps"], r)
            train_single(cfg, inst, run_dir, show_progress, runner.command)

    means: dict[str, list[float]] = {}
    errs: dict[str, list[float]] = {}
    first: dict[str, list[float]] = {}  # the chance to catch a game's first attack

    def cells(path: Path, run_dir: Path | None, attackers: Sequence[str]) -> list[dict]:
        return cached_cells(
            path, run_dir, inst, base, budget["episodes"], seed, show_progress, attackers, columns
        )

    with runner.stage("evaluate"):
        for name, run_dir in patrollers.items():
            row = cells(out / "cells" / f"{name}.json", run_dir, columns)
            means[name] = [c["mean_return"] for c in row]
            errs[name] = [c["stderr"] for c in row]
            first[name] = [c.get("first_catch_rate", float("nan")) for c in row]
        spec = specialist_cells(
            out, inst, base, specialists, budget["episodes"], seed, show_progress
        )
        ceiling = [c["mean_return"] for c in spec]
        ceiling_err = [c["stderr"] for c in spec]
        first["specialist"] = [c.get("first_catch_rate", float("nan")) for c in spec]
        loo = {
            key: cells(out / "cells" / _loo_dir(key[0]) / f"{key[1]}.json", run_dir, [key[1]])[0]
            for key, run_dir in without.items()
        }
    means["specialist"], errs["specialist"] = ceiling, ceiling_err
    normalized = {n: over_ceiling(v, ceiling) for n, v in means.items()}
    atomic_write_text(out / "generalization.csv", table_csv(means, columns=columns))
    atomic_write_text(out / "generalization_normalized.csv", table_csv(normalized, columns=columns))
    atomic_write_text(out / "first_catch.csv", table_csv(first, columns=columns))
    summary = {n: _summary(v, columns) for n, v in normalized.items() if n != "specialist"}
    md_loo: list[str] = []
    for row in loo_rows:
        table = _leave_one_out_rows(
            {m: c for (r, m), c in loo.items() if r == row},
            dict(zip(columns, ceiling, strict=True)),
        )
        key = "leave-one-out" if row == "DR-PPO" else f"leave-one-out/{row}"
        summary[key] = {t["held_out"]: t["normalized"] for t in table}
        suffix = "" if row == "DR-PPO" else f"-{row}"
        atomic_write_csv(out / f"leave_one_out{suffix}.csv", table)
        md_loo += [
            "",
            "## Leave one out" + ("" if row == "DR-PPO" else f": {row}"),
            "",
            f"{row}'s settings trained without one of the six (neither in its games nor in its "
            f"belief), {budget['dr_steps']:,} steps each, played against that model:",
            "",
            "| held out | return | specialist | normalized |",
            "|---|---|---|---|",
            *(
                f"| {t['held_out']} | {t['mean_return']:.1f} ± {t['stderr']:.1f} | "
                f"{t['specialist']:.1f} | {t['normalized']:.2f} |"
                for t in table
            ),
        ]
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    md = [
        f"# Generalization on {inst.name}: mean return over {budget['episodes']} games",
        "",
        table_md(means, errs, columns=columns),
        "",
        "## Normalized by each column's specialist",
        "",
        f"(nan: the specialist scores under {MIN_CEILING:g} per game, so the column gives no "
        "reference; such columns are left out of the summary.)",
        "",
        table_md(normalized, digits=2, columns=columns),
        "",
        "## The first attack",
        "",
        "The chance to catch a game's first attack, before any capture has told the patroller "
        "anything: a patrol that does not know the attacker's rule bounds it, and a return "
        "is at most this chance times what follows.",
        "",
        table_md(first, digits=2, columns=columns),
        "",
        "## Summary (normalized)",
        "",
        "| patroller | mean six | min six | mean unseen | min unseen |",
        "|---|---|---|---|---|",
    ]
    for name, s in summary.items():
        vals = [
            s.get(k, float("nan")) for k in ("mean six", "min six", "mean unseen", "min unseen")
        ]
        md.append(f"| {name} | " + " | ".join(f"{v:.2f}" for v in vals) + " |")
    atomic_write_text(out / "generalization.md", "\n".join(md + md_loo) + "\n")
    return runner.record(
        out,
        instance=inst.name,
        budget=budget,
        rows=list(patrollers),
        columns=columns,
        leave_one_out=held_out,
        leave_one_out_rows=loo_rows,
        config=base.to_dict(),
    )


def _leave_one_out_rows(
    cells: Mapping[str, dict[str, Any]], ceiling: Mapping[str, float]
) -> list[dict[str, Any]]:
    """One row per held-out model: its return, its specialist's, and their ratio."""
    return [
        {
            "held_out": m,
            "mean_return": c["mean_return"],
            "stderr": c["stderr"],
            "specialist": ceiling[m],
            "normalized": over_ceiling([c["mean_return"]], [ceiling[m]])[0],
        }
        for m, c in cells.items()
    ]
