"""The DR ablation that chooses the default: ``patrolrl reproduce dr-ablation``.

It trains each DR variant of :data:`VARIANTS` (observation blocks, MLP or GRU, RL alone or
distilled from the specialists, the sampling weights, and three bounds that see the model) at
one budget, on each instance seed and training seed, and scores it against the six
attackers, normalized by the specialists of its instance (each model's specialist against
that model). It writes, per variant, the mean, the worst case and the minimum normalized
score with their spread over the runs (``dr_ablation.csv``, ``dr_ablation.md``), and each
variant's per-model learning curves (``curves/VARIANT.png``). The best variant by minimum
normalized score among those that do not see the model is named in ``run.json``.

Stages (:mod:`.stages`; a rerun skips or resumes what is on disk), per instance seed under
``instance_seed_S/``: ``runs/PPO-MODEL`` (the specialists, on the paper's state: the
reference and the teachers), ``runs/VARIANT-seedN``, and ``cells/RUN.json``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.experiments.stages import QUICK_CONFIG, Stages, cached_cells, train_single
from patrolrl.experiments.tables import MODELS
from patrolrl.fileio import atomic_write_csv, atomic_write_text
from patrolrl.instances import Instance, generate_instance
from patrolrl.training.config import DR_DEFAULTS, PAPER_SETTINGS, TrainConfig
from patrolrl.training.group import train_group

_BALANCED = {"dr_mode": "balanced", "per_model_advantages": True}

# Each variant's settings over TrainConfig's; "teachers": True stands for the specialists.
VARIANTS: dict[str, dict[str, Any]] = {
    "paper": {"dr_mode": "uniform"},
    "balanced": {"dr_mode": "balanced"},
    "balanced+last-capture": {**_BALANCED, "last_capture": True},
    "belief": DR_DEFAULTS,
    "belief+regret": {**DR_DEFAULTS, "dr_mode": "regret", "adaptive_temperature": 5.0},
    "gru+last-capture": {**_BALANCED, "last_capture": True, "policy": "gru"},
    "gru+belief": {**DR_DEFAULTS, "policy": "gru"},
    "distilled+last-capture": {**_BALANCED, "last_capture": True, "teachers": True},
    "distilled+belief": {**DR_DEFAULTS, "teachers": True},
    "bound: oracle": {**_BALANCED, "last_capture": True, "oracle_model": "always"},
    # A check of the distillation itself: shown the model from the start, the student can
    # imitate the game's specialist on every step.
    "bound: oracle+distilled": {
        **_BALANCED,
        "last_capture": True,
        "oracle_model": "always",
        "teachers": True,
        "distill_when": "always",
    },
    "bound: delayed oracle+distilled": {
        **_BALANCED,
        "last_capture": True,
        "oracle_model": "after-first-capture",
        "teachers": True,
    },
}


def sees_model(settings: dict[str, Any]) -> bool:
    """Whether a variant's policy reads the model (a bound, never a default)."""
    return settings.get("oracle_model", "none") != "none"


@dataclass(frozen=True)
class AblationConfig:
    """What ``patrolrl reproduce dr-ablation`` runs."""

    instance_seeds: tuple[int, ...] = (0,)
    seeds: tuple[int, ...] = (0,)
    steps: int = 8_000_000
    specialist_steps: int = 4_000_000
    episodes: int = 1000
    vertices: int = 10
    variants: tuple[str, ...] | None = None  # None: all of VARIANTS
    quick: bool = False

    def __post_init__(self) -> None:
        if self.variants is None:
            object.__setattr__(self, "variants", tuple(VARIANTS))
        if len(set(self.variants)) != len(self.variants):
            raise PatrolError("--variants: a variant is named twice")
        if self.vertices < 3:
            raise PatrolError(f"--vertices: must be >= 3, got {self.vertices}")
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown:
            raise PatrolError(
                f"--variants: unknown {', '.join(unknown)} (choose from {', '.join(VARIANTS)})"
            )

    def base(self) -> TrainConfig:
        cfg = TrainConfig(**PAPER_SETTINGS)  # each variant's settings go over the paper's
        return cfg.replace(**QUICK_CONFIG) if self.quick else cfg


def _run_name(variant: str, seed: int) -> str:
    return f"{variant.replace(': ', '-').replace('+', '_').replace(' ', '_')}-seed{seed}"


def _returns(
    out: Path,
    run_dir: Path,
    inst: Instance,
    cfg: TrainConfig,
    episodes: int,
    seed: int,
    show_progress: bool,
    models: Sequence[str] = MODELS,
) -> dict[str, float]:
    path = out / "cells" / f"{run_dir.name}.json"
    rows = cached_cells(path, run_dir, inst, cfg, episodes, seed, show_progress, models)
    return {r["attacker"]: r["mean_return"] for r in rows}


def run_instance(
    cfg: AblationConfig, instance_seed: int, out: Path, stages: Stages, show_progress: bool
) -> list[dict[str, Any]]:
    """Every variant and seed on one instance: one row per run."""
    inst = generate_instance(cfg.vertices, instance_seed)
    runs = out / "runs"
    base = cfg.base()
    with stages.stage("train_specialists"):
        spec_cfg = base.replace(total_steps=cfg.specialist_steps)
        specialists = {f"PPO-{m}": spec_cfg.replace(attacker=m) for m in MODELS}
        train_group(specialists, inst, runs, show_progress, "specialists")
    with stages.stage("evaluate"):
        reference = {}
        for m in MODELS:
            run = runs / f"PPO-{m}"
            got = _returns(out, run, inst, spec_cfg, cfg.episodes, 0, show_progress, [m])
            reference[m] = max(got[m], 1e-9)
    teachers = tuple(str((runs / f"PPO-{m}").resolve()) for m in MODELS)
    rows = []
    for variant in cfg.variants:
        settings = dict(VARIANTS[variant])
        settings["teachers"] = teachers if settings.get("teachers") else ()
        for seed in cfg.seeds:
            run_cfg = base.replace(attacker="dr", total_steps=cfg.steps, seed=seed, **settings)
            run_dir = runs / _run_name(variant, seed)
            with stages.stage("train_variants"):
                train_single(run_cfg, inst, run_dir, show_progress, stages.command)
            with stages.stage("evaluate"):
                got = _returns(out, run_dir, inst, run_cfg, cfg.episodes, seed, show_progress)
            returns = [got[m] for m in MODELS]
            normalized = [got[m] / reference[m] for m in MODELS]
            rows.append(
                {
                    "variant": variant,
                    "sees_model": sees_model(settings),
                    "instance_seed": instance_seed,
                    "seed": seed,
                    **{f"return/{m}": r for m, r in zip(MODELS, returns, strict=True)},
                    "mean": float(np.mean(returns)),
                    "worst": float(np.min(returns)),
                    "min_normalized": float(np.min(normalized)),
                    "run": str(run_dir),
                }
            )
    return rows


def summarize(rows: list[dict[str, Any]], variants: Sequence[str]) -> list[dict[str, Any]]:
    """Per variant: mean and sd over its runs of the mean, the worst case and the minimum
    normalized score; best first by minimum normalized score."""
    out = []
    for v in variants:
        mine = [r for r in rows if r["variant"] == v]
        entry: dict[str, Any] = {
            "variant": v,
            "sees_model": mine[0]["sees_model"],
            "runs": len(mine),
        }
        for key in ("mean", "worst", "min_normalized"):
            vals = np.array([r[key] for r in mine])
            entry[key] = float(vals.mean())
            entry[f"{key}_sd"] = float(vals.std(ddof=1)) if len(vals) > 1 else 0.0
        out.append(entry)
    return sorted(out, key=lambda e: -e["min_normalized"])


def markdown(summary: list[dict[str, Any]]) -> str:
    lines = [
        "| variant | runs | mean | worst | min normalized |",
        "|---|---|---|---|---|",
    ]
    for e in summary:
        name = e["variant"] + (" (sees the model)" if e["sees_model"] else "")
        lines.append(
            f"| {name} | {e['runs']} | {e['mean']:.1f} ± {e['mean_sd']:.1f} | "
            f"{e['worst']:.1f} ± {e['worst_sd']:.1f} | "
            f"{e['min_normalized']:.3f} ± {e['min_normalized_sd']:.3f} |"
        )
    return "\n".join(lines) + "\n\n(mean ± sd over instance seeds and training seeds)\n"


def run_dr_ablation(
    cfg: AblationConfig, out: str | Path, show_progress: bool = True, command: str | None = None
) -> dict[str, Any]:
    """Run (or resume) the ablation into ``out``; returns ``run.json``'s content."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stages = Stages(command)
    rows: list[dict[str, Any]] = []
    for s in cfg.instance_seeds:
        rows += run_instance(cfg, s, out / f"instance_seed_{s}", stages, show_progress)
    summary = summarize(rows, cfg.variants)
    atomic_write_csv(out / "dr_ablation.csv", rows)
    atomic_write_text(out / "dr_ablation.md", markdown(summary))
    from patrolrl.experiments.plots import plot_dr_per_model

    for v in cfg.variants:
        dirs = [Path(r["run"]) for r in rows if r["variant"] == v]
        names = [
            f"instance {r['instance_seed']}, seed {r['seed']}" for r in rows if r["variant"] == v
        ]
        plot_dr_per_model(dirs, names, out / "curves" / f"{_run_name(v, 0)[:-6]}.png")
    eligible = [e for e in summary if not e["sees_model"]]
    return stages.record(
        out,
        config=asdict(cfg),
        summary=summary,
        best=eligible[0]["variant"] if eligible else None,
    )
