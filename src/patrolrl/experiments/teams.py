"""Teams against the six attackers (``patrolrl reproduce teams``): for every instance of a
set (by default every bundled map and generated 20- and 50-vertex instances) and every team
size ``N``, each team strategy's return against the six models and its idleness with no
attacker (SPEC section 7's metrics).

The strategies are the team baselines (:mod:`patrolrl.patrollers.team`): the MI-P team, HCR
and Cyclic, and any learned team runs given (``runs``, by name), each where it can play: a
team run in teams of 2 or more (a one-patroller run alone), an MLP on instances of its size,
a graph network on any. Several runs under one name are one strategy trained at each size:
at each ``N`` the one trained in a team of ``N`` plays (a one-patroller run at ``N = 1``).
Each (instance, strategy, N) cell is saved as it is played, so an interrupted run keeps what
it played and a rerun resumes. It writes ``teams.csv`` (one row per instance, strategy, N
and attacker), ``teams.md`` (per instance, a table of strategies by N), ``teams.png`` (per
instance: the mean return over the six, and the worst idleness, against N, one line per
strategy) and ``summary.json``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.experiments.evaluate import evaluate
from patrolrl.experiments.stages import Stages, policy_digest, train_single
from patrolrl.experiments.tables import MODELS
from patrolrl.exported import tree_digest
from patrolrl.fileio import atomic_write_text
from patrolrl.game.env import make_params
from patrolrl.game.types import ObsConfig
from patrolrl.instances import Instance
from patrolrl.instances.sets import parse_instance_set
from patrolrl.patrollers import (
    DISPLAY_NAMES,
    TEAM_BASELINES,
    bind,
    get_patroller,
    size_mismatch,
    team_mismatch,
)
from patrolrl.training.config import TrainConfig
from patrolrl.training.policy import read_run

DEFAULT_INSTANCES = "maps,20|50:0"
DEFAULT_SIZES = (1, 2, 4, 8)
LEARNED = "learned"  # the strategy ``--train-steps`` trains
ALONE = "NONE"  # the attacker that never attacks: the idleness metrics alone
FIELDS = ("mean_return", "stderr", "mean_idleness", "worst_idleness", "mean_length")
HORIZON = 1000  # the game's H (SPEC section 2): arrivals of the whole team


def _plan_digest(plan: Any) -> str:
    """``-<digest>`` of a baseline's plan made on the game (:func:`~patrolrl.exported.tree_digest`
    of its arrays), ``""`` for none."""
    return "-" + tree_digest(plan)[:16] if isinstance(plan, dict) else ""


def team_cells(
    inst: Instance,
    strategy: str | Path,
    patrollers: int,
    episodes: int,
    seed: int,
    path: Path,
    show_progress: bool = False,
    name: str | None = None,
    horizon: int = HORIZON,
) -> list[dict[str, Any]] | None:
    """The cells of ``strategy`` (a team baseline, or a learned run's directory) in a team
    of ``patrollers`` on ``inst``, against the six models and no attacker, in games of
    ``horizon`` arrivals: read from ``path`` where an earlier run left them (of the same
    policy), else played and written there. None where a learned run cannot play that team
    or instance."""
    attackers = [*MODELS, ALONE]
    learned = isinstance(strategy, Path)
    spec = get_patroller(str(strategy))
    if team_mismatch(spec, patrollers) is not None:
        return None  # a team plays in teams, a one-patroller run alone
    params = make_params(
        inst,
        "MIA",
        models=attackers,
        patrollers=patrollers,
        obs=spec.obs or ObsConfig(),
        horizon=horizon,
    )
    spec = bind(spec, params)
    if size_mismatch(spec, params) is not None:
        return None  # an MLP on an instance of another size
    # The key of the cells: a learned run's policy, a baseline's name and its plan (Cyclic's
    # tour), so that a changed plan plays again.
    digest = policy_digest(strategy) if learned else str(strategy) + _plan_digest(spec.policy)
    if path.exists():
        saved = json.loads(path.read_text())
        rows = saved.get("cells", [])
        # cells saved before they named their policy were keyed by the strategy's name alone
        same = saved.get("seed") == seed and saved.get("policy", str(strategy)) == digest
        same = same and saved.get("horizon", HORIZON) == horizon
        if same and [r["attacker"] for r in rows] == attackers:
            if all(r["episodes"] == episodes for r in rows):
                return rows
    label = f"{name or DISPLAY_NAMES[str(strategy)]} x{patrollers}"
    cells = evaluate(
        spec, params, attackers, episodes, seed, name=label, show_progress=show_progress
    )
    rows = [dataclasses.asdict(c) for c in cells]
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"seed": seed, "policy": digest, "horizon": horizon, "cells": rows}, indent=1)
    atomic_write_text(path, text + "\n")
    return rows


def team_config(
    patrollers: int, steps: int, seed: int, base: TrainConfig | None = None, horizon: int = 0
) -> TrainConfig:
    """The settings of the learned team of ``patrollers`` (``base``, by default the
    recommended ones, with DR over the six; one patroller trains as ``train --attacker dr``),
    in games of ``horizon`` arrivals (0: ``base``'s)."""
    config = (base or TrainConfig()).replace(total_steps=steps, seed=seed, patrollers=patrollers)
    config = config.replace(horizon=horizon) if horizon else config
    return config.replace(attacker="dr" if patrollers == 1 else ",".join(MODELS), models=())


def by_team_size(paths: Sequence[Path]) -> dict[int, Path]:
    """Runs given under one name, by the team size each was trained in (1: alone); two of
    one size are refused."""
    sizes: dict[int, Path] = {}
    for path in paths:
        n = read_run(path)[0].patrollers  # its config alone: team_cells loads the policy
        if n in sizes:
            raise PatrolError(
                f"--run: {sizes[n]} and {path} were both trained in a team of {n}; "
                "give one run per team size under one name"
            )
        sizes[n] = path
    return sizes


def _csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["instance", "vertices", "strategy", "patrollers", "attacker", *FIELDS])
    for r in rows:
        writer.writerow(
            [r["instance"], r["vertices"], r["strategy"], r["patrollers"], r["attacker"]]
            + [f"{r[f]:.4f}" for f in FIELDS]
        )
    return buf.getvalue()


def summarize(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
    """Per instance, strategy and N: the mean and worst return over the six models, and the
    mean and worst idleness with no attacker."""
    out: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for r in rows:
        cell = (
            out.setdefault(r["instance"], {})
            .setdefault(r["strategy"], {})
            .setdefault(str(r["patrollers"]), {})
        )
        if r["attacker"] == ALONE:
            cell["mean_idleness"] = r["mean_idleness"]
            cell["worst_idleness"] = r["worst_idleness"]
        else:
            cell.setdefault("_returns", []).append(r["mean_return"])  # type: ignore[arg-type]
    for per_strategy in out.values():
        for per_n in per_strategy.values():
            for cell in per_n.values():
                returns = cell.pop("_returns", [])  # type: ignore[arg-type]
                cell["mean_return"] = float(np.mean(returns))
                cell["worst_return"] = float(np.min(returns))
    return out


def _markdown(summary: dict[str, Any], sizes: Sequence[int], horizon: str) -> str:
    lines = [
        "Each cell: mean return over the six models / worst of the six / worst idleness with "
        f"no attacker (time units), in games of {horizon}.",
        "",
    ]
    for inst, per_strategy in summary.items():
        lines += [f"## {inst}", "", "| strategy | " + " | ".join(f"N = {n}" for n in sizes) + " |"]
        lines.append("|---" * (len(sizes) + 1) + "|")
        for strategy, per_n in per_strategy.items():
            cells = []
            for n in sizes:
                c = per_n.get(str(n))
                cells.append(
                    ""
                    if c is None
                    else f"{c['mean_return']:.1f} / {c['worst_return']:.1f} / "
                    f"{c['worst_idleness']:.0f}"
                )
            lines.append(f"| {strategy} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _h(horizon: int) -> str:
    """A cell's or run's name tag for a horizon other than the game's default."""
    return "" if horizon == HORIZON else f"-H{horizon}"


def _paths(run: str | Path | Sequence[str | Path]) -> list[Path]:
    """A ``runs`` entry (one run directory, or several) as a list of paths."""
    return [Path(run)] if isinstance(run, (str, Path)) else [Path(r) for r in run]


def _names(run: str | Path | Sequence[str | Path]) -> str | list[str]:
    paths = _paths(run)
    return str(paths[0]) if len(paths) == 1 else [str(p) for p in paths]


def reproduce_teams(
    out: str | Path,
    instances: str = DEFAULT_INSTANCES,
    sizes: Sequence[int] = DEFAULT_SIZES,
    strategies: Sequence[str] = TEAM_BASELINES,
    episodes: int = 500,
    seed: int = 0,
    show_progress: bool = True,
    command: str | None = None,
    runs: Mapping[str, str | Path | Sequence[str | Path]] | None = None,
    train_steps: int | None = None,
    train_config: TrainConfig | None = None,
    horizon: int = HORIZON,
    per_patroller: bool = False,
) -> dict[str, Any]:
    """Play every (instance, strategy, N) cell, the baselines ``strategies`` and the learned
    ``runs`` ({name: run directory, or the runs trained at each size}); write the tables, the
    figure and ``run.json`` (returned, with the cells a run could not play). A game is
    ``horizon`` arrivals of the whole team, or with ``per_patroller`` ``horizon`` of each
    patroller's (``horizon * N``: every team size plays about as long).

    With ``train_steps``, first train the strategy :data:`LEARNED` on every instance and
    ``N``, ``train_steps`` steps each (:func:`team_config`), in ``out/runs``: a finished run
    is kept, an unfinished one resumes."""
    from patrolrl.experiments.plots import plot_teams

    out = Path(out)
    stages = Stages(command)
    insts = parse_instance_set(instances)

    def horizon_at(n: int) -> int:
        return horizon * n if per_patroller else horizon

    players: dict[str, str | Path | dict[int, Path]] = {DISPLAY_NAMES[s]: s for s in strategies}
    if train_steps is not None:
        players[LEARNED] = {}  # each instance's own runs (below)
    taken = sorted(set(players) & set(runs or {}))
    if taken:  # one name, one line of the tables
        whose = "the trained team's" if taken[0] == LEARNED else "a baseline's"
        raise PatrolError(f"--run: {taken[0]!r} is {whose} name; name the run otherwise")
    trained: dict[str, dict[int, Path]] = {}
    if train_steps is not None:
        asked = per_patroller or horizon != HORIZON  # else the settings file's own horizon
        with stages.stage("train"):
            for inst in insts:
                trained[inst.name] = {}
                for n in sizes:
                    h = horizon_at(n)
                    config = team_config(n, train_steps, seed, train_config, h if asked else 0)
                    run_dir = out / "runs" / f"{inst.name}-N{n}{_h(h)}"
                    train_single(config, inst, run_dir, show_progress, command or "")
                    trained[inst.name][n] = run_dir
    for name, run in (runs or {}).items():
        paths = _paths(run)
        players[name] = by_team_size(paths) if len(paths) > 1 else paths[0]
    rows: list[dict[str, Any]] = []
    skipped: list[str] = []
    with stages.stage("evaluate"):
        for inst in insts:
            for label, player in players.items():
                if label == LEARNED and train_steps is not None:  # (else a --run's name)
                    player = trained[inst.name]
                key = player if isinstance(player, str) else f"run-{label}"
                for n in sizes:
                    at = player.get(n) if isinstance(player, dict) else player
                    if at is None:  # none of the name's runs was trained at this size
                        skipped.append(f"{label} on {inst.name}, N = {n}")
                        continue
                    h = horizon_at(n)
                    cell = f"{inst.name}-{key}-N{n}{_h(h)}-{episodes}games-seed{seed}.json"
                    path = out / "cells" / cell
                    got = team_cells(inst, at, n, episodes, seed, path, show_progress, label, h)
                    if got is None:
                        skipped.append(f"{label} on {inst.name}, N = {n}")
                        continue
                    for r in got:
                        rows.append(
                            {
                                **r,
                                "instance": inst.name,
                                "vertices": inst.num_vertices,
                                "strategy": label,
                                "patrollers": n,
                            }
                        )
    summary = summarize(rows)
    with stages.stage("write"):
        atomic_write_text(out / "teams.csv", _csv(rows))
        games = f"{horizon} arrivals of each patroller" if per_patroller else f"{horizon} arrivals"
        atomic_write_text(out / "teams.md", _markdown(summary, sizes, games) + "\n")
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
        plot_teams(summary, sizes, out / "teams.png")
    return stages.record(
        out,
        instances=instances,
        sizes=list(sizes),
        strategies=list(strategies),
        runs={name: _names(run) for name, run in (runs or {}).items()},
        train_steps=train_steps,
        horizon=horizon,
        per_patroller=per_patroller,
        skipped=skipped,
        episodes=episodes,
        seed=seed,
    )
