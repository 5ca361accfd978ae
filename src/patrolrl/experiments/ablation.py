"""The state ablation (the paper's Fig. 3 and 4): specialists with the full state, without the
visit history and without the idleness, against MIA and PA. Its stages run on
:mod:`.stages`, so a rerun skips the trainings already done."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from patrolrl.experiments.evaluate import evaluate
from patrolrl.experiments.plots import plot_curves
from patrolrl.experiments.stages import Stages, base_config, make_budget
from patrolrl.fileio import atomic_write_text
from patrolrl.game.env import make_params
from patrolrl.instances import generate_instance
from patrolrl.patrollers import get_patroller
from patrolrl.training.config import TrainConfig
from patrolrl.training.group import train_group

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
    budget = make_budget(quick, steps, None, episodes)
    cfg = base_config(quick, seed, config).replace(total_steps=budget["specialist_steps"])
    inst = generate_instance(vertices, instance_seed)
    runner = Stages(command)
    rows = ["attacker,state,mean_return,stderr,mean_captures,mean_length"]
    for state, over in ABLATIONS.items():
        with runner.stage(f"train_{state}"):
            group = {f"{a}-{state}": cfg.replace(attacker=a, **over) for a in attackers}
            train_group(group, inst, out / "runs", show_progress, f"ablation-{state}")
        with runner.stage(f"evaluate_{state}"):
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
    atomic_write_text(out / "ablation.csv", "\n".join(rows) + "\n")
    for a in attackers:
        plot_curves(
            [out / "runs" / f"{a}-{s}" for s in ABLATIONS],
            out / f"ablation_{a}.png",
            labels=[f"{s}" for s in ABLATIONS],
            per_model=False,
            title=f"State ablation against {a} ({inst.name})",
        )
    return runner.record(out, instance=inst.name, budget=budget, config=cfg.to_dict())
