"""Zero-shot generalization of a graph network: ``patrolrl generalize``.

One graph-network patroller is trained across the training set of instances and evaluated,
without any further training, on every test instance against the six attackers. Beside it
on each test instance: MI-P, and an MLP trained on that instance alone with the same budget
(on the instances of at most ``mlp_max_vertices`` vertices, or on the set
``mlp_instances``: each MLP is a full training).

Stages (each resumes or is skipped where its work is on disk, :mod:`.stages`):
``runs/gnn`` (the graph network), ``runs/mlp-INSTANCE`` (the per-instance MLPs), and
``cells/PATROLLER--INSTANCE.json`` (the evaluations). The outputs are ``generalize.csv``
(one row per patroller, instance and attacker), ``generalize.md`` (per instance: the mean
and worst return of each patroller, the graph network's ratio to the MLP and its wins over
MI-P) and ``generalize.png`` (mean return against graph size).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.experiments.stages import QUICK_CONFIG, Stages, cached_cells, train_single
from patrolrl.experiments.tables import MODELS
from patrolrl.fileio import atomic_write_csv, atomic_write_text
from patrolrl.instances import Instance
from patrolrl.instances.sets import parse_instance_set
from patrolrl.training.config import PAPER_SETTINGS, TrainConfig

PATROLLERS = ("gnn", "mip", "mlp")
LABELS = {"gnn": "GNN (zero-shot)", "mip": "MI-P", "mlp": "MLP (this instance)"}


@dataclass(frozen=True)
class GeneralizeConfig:
    """What ``patrolrl generalize`` runs; ``steps`` is the graph network's budget and, per
    instance, each MLP's."""

    train: str
    test: str
    steps: int = 8_000_000
    episodes: int = 1000
    seed: int = 0
    mlp_max_vertices: int = 50
    mlp_instances: str = ""  # a set: only these test instances get an MLP ("" = by size)
    targets: bool = True  # the graph network's targets block (ObsConfig.targets)
    quick: bool = False
    # the graph network's other settings (a --config file), over the DR defaults
    gnn_settings: dict[str, Any] = field(default_factory=dict)

    def gets_mlp(self, inst: Instance, chosen: set[str] | None) -> bool:
        if chosen is not None:
            return inst.name in chosen
        return inst.num_vertices <= self.mlp_max_vertices

    def network_config(self, policy: str, instances: str = "") -> TrainConfig:
        cfg = TrainConfig().replace(
            policy=policy,
            instances=instances,
            total_steps=self.steps,
            seed=self.seed,
            targets=self.targets and policy == "gnn",
        )
        if policy == "gnn" and self.gnn_settings:
            cfg = TrainConfig.from_dict({**cfg.to_dict(), **self.gnn_settings}, "--config")
        return cfg.replace(**QUICK_CONFIG) if self.quick else cfg


def _evaluate(
    out: Path,
    patroller: str,
    run_dir: Path | None,
    inst: Instance,
    cfg: GeneralizeConfig,
    show_progress: bool,
) -> list[dict[str, Any]]:
    path = out / "cells" / f"{patroller}--{inst.name}.json"
    # MI-P plays the paper's game (no belief to compute)
    config = TrainConfig(**PAPER_SETTINGS) if run_dir is None else cfg.network_config(patroller)
    return cached_cells(path, run_dir, inst, config, cfg.episodes, cfg.seed, show_progress)


def run_generalize(
    cfg: GeneralizeConfig, out: str | Path, show_progress: bool = True, command: str | None = None
) -> dict[str, Any]:
    """Run (or resume) the experiment into ``out``; returns its summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stages = Stages(command)
    train_set = parse_instance_set(cfg.train)
    test_set = parse_instance_set(cfg.test)
    chosen = {i.name for i in parse_instance_set(cfg.mlp_instances)} if cfg.mlp_instances else None
    gnn_dir = out / "runs" / "gnn"
    with stages.stage("train_gnn"):
        train_single(
            cfg.network_config("gnn", cfg.train),
            train_set[0],
            gnn_dir,
            show_progress,
            stages.command,
        )
    rows: list[dict[str, Any]] = []
    for inst in test_set:
        inst.save(out / "instances" / f"{inst.name}.json")
        with stages.stage("evaluate"):
            results = {
                "gnn": _evaluate(out, "gnn", gnn_dir, inst, cfg, show_progress),
                "mip": _evaluate(out, "mip", None, inst, cfg, show_progress),
            }
        if cfg.gets_mlp(inst, chosen):
            mlp_dir = out / "runs" / f"mlp-{inst.name}"
            with stages.stage("train_mlp"):
                train_single(
                    cfg.network_config("mlp"), inst, mlp_dir, show_progress, stages.command
                )
            with stages.stage("evaluate"):
                results["mlp"] = _evaluate(out, "mlp", mlp_dir, inst, cfg, show_progress)
        for patroller, cells in results.items():
            for c in cells:
                rows.append(
                    {
                        "instance": inst.name,
                        "vertices": inst.num_vertices,
                        "patroller": patroller,
                        "attacker": c["attacker"],
                        "mean_return": c["mean_return"],
                        "stderr": c["stderr"],
                        "episodes": c["episodes"],
                    }
                )
    summary = summarize(rows)
    write_outputs(out, rows, summary)
    stages.record(out, config=asdict(cfg), summary=summary["overall"])
    return summary


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per instance: each patroller's mean and worst return over the attackers, the graph
    network's ratio to the MLP, and the number of attackers against which it beats MI-P;
    ``overall``: the same over instances."""
    by: dict[tuple[str, str], dict[str, float]] = {}
    sizes: dict[str, int] = {}
    for r in rows:
        by.setdefault((r["instance"], r["patroller"]), {})[r["attacker"]] = r["mean_return"]
        sizes[r["instance"]] = r["vertices"]
    per: list[dict[str, Any]] = []
    for name, k in sizes.items():
        entry: dict[str, Any] = {"instance": name, "vertices": k}
        for p in PATROLLERS:
            cells = by.get((name, p))
            entry[f"{p}_mean"] = float(np.mean(list(cells.values()))) if cells else math.nan
            entry[f"{p}_worst"] = float(np.min(list(cells.values()))) if cells else math.nan
        entry["gnn_over_mlp"] = (
            entry["gnn_mean"] / entry["mlp_mean"] if entry["mlp_mean"] > 0 else math.nan
        )
        gnn, mip = by[(name, "gnn")], by[(name, "mip")]
        entry["beats_mip"] = int(sum(gnn[m] > mip[m] for m in MODELS))
        per.append(entry)
    mean_gnn = {m: _mean(by, sizes, "gnn", m) for m in MODELS}
    mean_mip = {m: _mean(by, sizes, "mip", m) for m in MODELS}
    ratios = [e["gnn_over_mlp"] for e in per if not math.isnan(e["gnn_over_mlp"])]
    overall = {
        "instances": len(per),
        "beats_mip_on_mean_over_instances": int(sum(mean_gnn[m] > mean_mip[m] for m in MODELS)),
        "gnn_over_mlp_mean": float(np.mean(ratios)) if ratios else math.nan,
    }
    return {"instances": per, "overall": overall}


def _mean(by: dict, sizes: dict[str, int], patroller: str, model: str) -> float:
    return float(np.mean([by[(n, patroller)][model] for n in sizes]))


def write_outputs(out: Path, rows: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    atomic_write_csv(out / "generalize.csv", rows)
    atomic_write_text(out / "generalize.md", markdown(summary))
    from patrolrl.experiments.plots import plot_generalize

    plot_generalize(summary["instances"], out / "generalize.png")


def markdown(summary: dict[str, Any]) -> str:
    head = (
        "| instance | vertices | GNN mean | GNN worst | MI-P mean | MI-P worst | MLP mean | "
        "MLP worst | GNN / MLP | GNN beats MI-P |\n|---|---|---|---|---|---|---|---|---|---|\n"
    )

    def f(x: float, digits: int = 1) -> str:
        return "" if math.isnan(x) else f"{x:.{digits}f}"

    lines = [
        f"| {e['instance']} | {e['vertices']} | {f(e['gnn_mean'])} | {f(e['gnn_worst'])} | "
        f"{f(e['mip_mean'])} | {f(e['mip_worst'])} | {f(e['mlp_mean'])} | "
        f"{f(e['mlp_worst'])} | {f(e['gnn_over_mlp'], 2)} | {e['beats_mip']}/{len(MODELS)} |"
        for e in summary["instances"]
    ]
    o = summary["overall"]
    tail = (
        f"\nOver the {o['instances']} instances, the GNN's mean return beats MI-P's against "
        f"{o['beats_mip_on_mean_over_instances']} of the {len(MODELS)} attackers; its mean "
        f"ratio to the per-instance MLP is {f(o['gnn_over_mlp_mean'], 2)}.\n"
    )
    return head + "\n".join(lines) + "\n" + tail
