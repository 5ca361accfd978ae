"""Several training runs in one jitted program: the PPO update vmapped over runs.

Runs of a group share every shape-fixing setting (network, batch, observation layout) and
differ in data: the seed and the attacker setting (:class:`DRSetting`: the models, their
weights, the DR mode, per-model advantages). Each run is written as an ordinary run
directory (``config.json``, ``instance.json``, ``metrics.csv``, ``policy.msgpack``), so the
CLI's ``evaluate`` and ``plot curves`` work on it. The group checkpoints itself and resumes
where it stopped.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.exported import cached_jit, cached_update
from patrolrl.game.env import stack_params
from patrolrl.instances import Instance
from patrolrl.provenance import git_commit
from patrolrl.training.checkpoint import save_tree
from patrolrl.training.config import TrainConfig
from patrolrl.training.curriculum import DRSetting, stack_settings
from patrolrl.training.factories import env_params_for
from patrolrl.training.logger import MetricsLogger, flatten, model_columns
from patrolrl.training.loop import RunFiles, train_loop, updates_done, write_json
from patrolrl.training.policy import POLICY, check_same_run, policy_tree
from patrolrl.training.ppo import make_learner
from patrolrl.training.run import program_settings

_DATA_FIELDS = {
    "attacker",
    "attacker_weights",
    "dr_mode",
    "per_model_advantages",
    "advantage_floor",
    "seed",
    "adaptive_temperature",
    "adaptive_floor",
    "dr_reference",
    "extra",
}


def _check_compatible(configs: Mapping[str, TrainConfig]) -> TrainConfig:
    first = next(iter(configs.values()))
    base = {k: v for k, v in first.to_dict().items() if k not in _DATA_FIELDS}
    for name, cfg in configs.items():
        other = {k: v for k, v in cfg.to_dict().items() if k not in _DATA_FIELDS}
        if other != base:
            diff = sorted(k for k in base if base[k] != other[k])
            raise PatrolError(f"run {name} differs from the group in shape settings: {diff}")
    return first


def train_group(
    configs: Mapping[str, TrainConfig],
    instance: Instance,
    out_dir: str | Path,
    show_progress: bool = True,
    group: str = "group",
    checkpoint_every_updates: int = 50,
) -> dict[str, Any]:
    """Train the runs ``{name: config}`` together into ``out_dir/name``; returns timings.

    The group's own checkpoint is ``out_dir/group-GROUP.msgpack``. Runs whose directory
    already holds a final policy are not trained again.
    """
    out_dir = Path(out_dir)
    configs = {name: c.with_models() for name, c in configs.items()}
    for name, config in configs.items():
        check_same_run(out_dir / name, config)
    if all((out_dir / n / POLICY).exists() for n in configs):
        return {"skipped": True}
    cfg0 = _check_compatible(configs).validate()
    if cfg0.instances or cfg0.init:
        raise PatrolError(
            "a group of runs trains on one instance from scratch (no instances, init)"
        )
    names = list(configs)
    models = cfg0.model_names
    drs = [DRSetting.from_config(c) for c in configs.values()]
    settings = stack_settings(drs)
    present = [np.asarray(d.base_weights) > 0 for d in drs]
    env_params = env_params_for(cfg0, instance)
    init, update = make_learner(cfg0, env_params)
    update_v = cached_update(  # the runs' learners and settings are stacked; the game is one
        lambda learners, data: jax.vmap(update, in_axes=(0, 0, None))(learners, *data),
        "ppo-update-group",
        program_settings(cfg0, env_params, None),
    )
    # Each run is initialized on its own and the learners stacked: on the CPU backend a
    # vmapped init of large batches of games was seen to wedge XLA's thread pool now and then.
    init_j = cached_jit(init, "ppo-init", program_settings(cfg0, env_params, None))
    learners = stack_params(
        [
            init_j(jax.random.key(c.seed), d, env_params)
            for c, d in zip(configs.values(), drs, strict=True)
        ]
    )
    files = RunFiles(out_dir, f"group-{group}.msgpack", f"group-{group}.json")
    status: dict[str, Any] = {"wall_time": 0.0, "finished": False}
    resumed = files.has_checkpoint() and (out_dir / files.status).exists()
    if resumed:
        saved = files.read_status().get("names")
        if saved != names:
            raise PatrolError(f"{out_dir / files.checkpoint}: a checkpoint of other runs ({saved})")
        learners, status = files.resume(learners)
    resume_steps = updates_done(learners) * cfg0.batch_size if resumed else None
    status["names"] = names
    loggers = {}
    for i, name in enumerate(names):
        rd = out_dir / name
        rd.mkdir(parents=True, exist_ok=True)
        instance.save(rd / "instance.json")
        write_json(
            rd / "config.json",
            {
                "config": configs[name].to_dict(),
                "instance": instance.name,
                "group": names,
                "commit": git_commit(),
            },
        )
        fields = model_columns(models, present[i], configs[name].priority_temperature > 0)
        loggers[name] = MetricsLogger(rd, fields, resume_steps)

    def report(updates: int, metrics: dict[str, Any]) -> str:
        for i, name in enumerate(names):
            m = {k: np.asarray(v)[i] for k, v in metrics.items() if k not in ("sps", "wall_time")}
            m.update(sps=metrics["sps"] / len(names), wall_time=metrics["wall_time"])
            loggers[name].log(flatten(m, models, present[i]))
        worst = float(np.min(metrics["mean_return"]))
        return f"{metrics['sps'] / 1e3:.0f}k steps/s  lowest run return {worst:.1f}"

    def finish(learners: Any) -> None:
        for i, name in enumerate(names):
            one = jax.tree.map(lambda x, i=i: x[i], learners)
            save_tree(out_dir / name / POLICY, policy_tree(one))

    steps = cfg0.batch_size * len(names)  # of an update of the group
    train_loop(
        learners,
        lambda learners: update_v(learners, (settings, env_params)),
        files,
        status,
        num_updates=cfg0.num_updates,
        steps_per_update=steps,
        report=report,
        loggers=list(loggers.values()),
        checkpoint_every_steps=checkpoint_every_updates * steps,
        finish=finish,
        label=group,
        show_progress=show_progress,
    )
    return {
        "skipped": False,
        "runs": names,
        "env_steps_per_run": cfg0.num_updates * cfg0.batch_size,
        "wall_time": status["wall_time"],
        "compile_seconds": status["compile_seconds"],
    }
