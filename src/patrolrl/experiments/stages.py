"""The shared stage runner of the experiments: budgets, trainings that skip what is done and
resume what is not, a run's game, evaluation, and the timed stages recorded in ``run.json``.

Every experiment (:mod:`.table1`, :mod:`.ablation`) is a sequence of named stages over one
output directory. A stage is skipped or resumed from disk where its work is done (a finished
run is read back; an unfinished one continues from its checkpoint), so an interrupted
experiment continues where it stopped when the same command runs again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from patrolrl.experiments.evaluate import evaluate
from patrolrl.experiments.tables import MODELS
from patrolrl.fileio import atomic_write_text
from patrolrl.instances import Instance
from patrolrl.patrollers import get_patroller, max_idleness_patroller
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.config import PAPER_SETTINGS, TrainConfig
from patrolrl.training.factories import game_params
from patrolrl.training.policy import POLICY, check_same_run


class Stages:
    """Times an experiment's named stages and writes its ``run.json``."""

    def __init__(self, command: str | None = None) -> None:
        self.command = command or " ".join(sys.argv)
        self.commit = git_commit()  # the code it starts on (a checkout may move meanwhile)
        self.seconds: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

    def record(self, out: Path, **fields: Any) -> dict[str, Any]:
        """Write ``out/run.json``: command, the commit it started on (and ``commit_at_end``
        where the checkout moved while it ran), ``fields``, machine and this invocation's
        stage times; ``all_runs_stage_seconds`` adds them up over every invocation that wrote
        there (an interrupted run and its resumes, or a rerun that found its work cached)."""
        total = dict(self.seconds)
        invocations = 1
        try:
            earlier = json.loads((out / "run.json").read_text())
            past = earlier.get("all_runs_stage_seconds", earlier.get("stage_seconds", {}))
            for name, value in past.items():
                total[name] = total.get(name, 0.0) + float(value)
            invocations += int(earlier.get("invocations", 1))
        except (OSError, ValueError, TypeError, AttributeError):
            pass  # none yet, or unreadable: this invocation's alone
        now = git_commit()
        run = {
            "command": self.command,
            "commit": self.commit,
            **({"commit_at_end": now} if now != self.commit else {}),
            **fields,
            "machine": machine_info(),
            "stage_seconds": dict(self.seconds),
            "wall_seconds": sum(self.seconds.values()),
            "all_runs_stage_seconds": total,
            "all_runs_wall_seconds": sum(total.values()),
            "invocations": invocations,
        }
        atomic_write_text(out / "run.json", json.dumps(run, indent=1) + "\n")
        return run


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


def make_budget(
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


def base_config(quick: bool, seed: int, base: TrainConfig | None) -> TrainConfig:
    cfg = base or TrainConfig(**PAPER_SETTINGS)  # the experiments start from the paper's
    cfg = cfg.replace(seed=seed)
    return cfg.replace(**QUICK_CONFIG) if quick else cfg


def run_game(
    run_dir: Path | None,
    instance: Instance,
    config: TrainConfig,
    models: Sequence[str] | None = None,
) -> tuple[Any, Any]:
    """``(patroller, game params)`` of a run (MI-P for None) on ``instance``, a game of
    ``models`` (by default the registered ones)."""
    if run_dir is None:
        return max_idleness_patroller, game_params(instance, config, models=models)
    spec = get_patroller(run_dir)
    return spec, game_params(instance, config, obs=spec.obs, models=models)  # its own layout


def policy_digest(run_dir: Path | None) -> str:
    """A digest of a run's saved policy (``"MI-P"`` for None): the key of its cached cells."""
    if run_dir is None:
        return "MI-P"
    return hashlib.sha256((run_dir / POLICY).read_bytes()).hexdigest()[:16]


def cached_cells(
    path: Path,
    run_dir: Path | None,
    instance: Instance,
    config: TrainConfig,
    episodes: int,
    seed: int,
    show_progress: bool,
    models: Sequence[str] = MODELS,
    game_models: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """The cells of ``run_dir`` (MI-P for None) against ``models`` on ``instance``, as
    dicts, read from ``path`` where an earlier run of the stage left them, else evaluated
    and written there, in a game of ``game_models`` (by default the registered ones).

    The file holds the digest of the policy it evaluated: a run trained again (its policy
    changed) is evaluated again. Files of an older format, a bare list of cells, are read
    as they are.
    """
    digest = policy_digest(run_dir)
    if path.exists():
        saved = json.loads(path.read_text())
        if isinstance(saved, list):
            return saved
        rows = saved.get("cells", [])
        if (
            saved.get("policy") == digest
            and saved.get("seed") == seed
            and [r["attacker"] for r in rows] == list(models)
            and all(r["episodes"] == episodes for r in rows)
        ):
            return rows
    spec, params = run_game(run_dir, instance, config, game_models)
    name = run_dir.name if run_dir is not None else "MI-P"
    cells = evaluate(
        spec, params, list(models), episodes, seed, name=name, show_progress=show_progress
    )
    rows = [dataclasses.asdict(c) for c in cells]
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"policy": digest, "seed": seed, "cells": rows}, indent=1)
    atomic_write_text(path, text + "\n")
    return rows


def train_single(
    config: TrainConfig, instance: Instance, run_dir: Path, show_progress: bool, command: str
) -> dict[str, Any]:
    """Train one run (resuming an unfinished one, skipping a finished one); its timings."""
    from patrolrl.training.run import train_run

    check_same_run(run_dir, config)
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
