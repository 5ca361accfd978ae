"""Table I's unseen-suite columns: each row's mean and smallest return over a suite of
attackers no row trained against (by default :mod:`patrolrl.adversaries.zoo`), each divided
by the return of a specialist trained on that attacker (:mod:`.generalization`'s
specialists, the same settings and budget).

It keeps its specialists and cells under its own folder (``table1``'s ``unseen/``), so a
rerun trains and plays only what is missing, and writes ``unseen.csv`` (mean returns) and
``unseen_normalized.csv`` there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from patrolrl.adversaries.zoo import zoo
from patrolrl.experiments.generalization import (
    finite_mean_min,
    over_ceiling,
    specialist_cells,
    train_specialists,
)
from patrolrl.experiments.stages import Stages, cached_cells
from patrolrl.experiments.tables import table_csv
from patrolrl.fileio import atomic_write_text
from patrolrl.game.attackers import attacker_set
from patrolrl.instances import Instance
from patrolrl.training.config import TrainConfig


def unseen_columns(names: Sequence[str] = ()) -> list[str]:
    """The registered names of the attackers ``names`` (``zoo`` for the unseen suite; a
    ``score:`` member by its canonical name), or the unseen suite's where none are given;
    the suite is registered either way."""
    suite = zoo()
    names = [m for n in names for m in (suite if n.lower() == "zoo" else [n])]
    return list(attacker_set(names).names) if names else suite


def unseen_summary(
    out: Path,
    inst: Instance,
    rows: Mapping[str, tuple[Path | None, TrainConfig]],
    base: TrainConfig,
    columns: Sequence[str],
    budget: Mapping[str, int],
    seed: int,
    runner: Stages,
    show_progress: bool = False,
) -> dict[str, dict[str, float]]:
    """``{row: {"unseen_mean", "unseen_min"}}``: each row of ``rows`` (``{name: (run_dir,
    config)}``, ``None`` for MI-P) played against ``columns`` (``budget["episodes"]`` games
    each, seed ``seed``), normalized by the columns' specialists
    (``budget["specialist_steps"]``, trained into ``out/specialists``). A column whose
    specialist scores under :data:`~.generalization.MIN_CEILING` is left out (NaN in
    ``unseen_normalized.csv``); with none left, both figures are NaN."""
    columns = list(columns)
    specialists = train_specialists(
        out,
        inst,
        base,
        columns,
        budget["specialist_steps"],
        runner,
        show_progress,
        "train_unseen_specialists",
    )
    episodes = budget["episodes"]
    with runner.stage("evaluate_unseen"):
        ceiling = [
            c["mean_return"]
            for c in specialist_cells(out, inst, base, specialists, episodes, seed, show_progress)
        ]
        means = {
            name: [
                c["mean_return"]
                for c in cached_cells(
                    out / "cells" / f"{name}.json",
                    run_dir,
                    inst,
                    config,
                    episodes,
                    seed,
                    show_progress,
                    columns,
                    columns,
                )
            ]
            for name, (run_dir, config) in rows.items()
        }
    normalized = {name: over_ceiling(v, ceiling) for name, v in means.items()}
    atomic_write_text(
        out / "unseen.csv", table_csv({**means, "specialist": ceiling}, columns=columns)
    )
    atomic_write_text(out / "unseen_normalized.csv", table_csv(normalized, columns=columns))
    summary = {}
    for name, vals in normalized.items():
        mean, low = finite_mean_min(vals)
        summary[name] = {"unseen_mean": mean, "unseen_min": low}
    return summary
