"""Several training runs in one jitted program: the PPO update vmapped over runs.

Runs of a group share every shape-fixing setting (network, batch, observation layout) and
differ in data: the seed and the attacker setting (:class:`DRSetting`: the models, their
weights, the DR mode, per-model advantages). Each run is written as an ordinary run
directory (``config.json``, ``instance.json``, ``metrics.csv``, ``policy.msgpack``), so the
CLI's ``evaluate`` and ``plot curves`` work on it. The group checkpoints itself and resumes
where it stopped.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import numpy as np
from rich.progress import TextColumn

from patrolrl.errors import PatrolError
from patrolrl.exported import cached_update
from patrolrl.game.env import stack_params
from patrolrl.instances import Instance
from patrolrl.progress import progress_bar
from patrolrl.provenance import git_commit
from patrolrl.training.checkpoint import load_tree, save_tree
from patrolrl.training.config import TrainConfig
from patrolrl.training.logger import MetricsLogger, flatten
from patrolrl.training.policy import check_same_run
from patrolrl.training.ppo import DRSetting, env_params_for, make_learner, stack_settings
from patrolrl.training.run import POLICY, policy_tree, program_settings, write_json
from patrolrl.watchdog import heartbeat

_DATA_FIELDS = {
    "attacker",
    "attacker_weights",
    "dr_mode",
    "per_model_advantages",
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
    update_v = cached_update(
        jax.vmap(update), "ppo-update-group", lambda: program_settings(cfg0, env_params, None)
    )
    # Each run is initialized on its own and the learners stacked: on the CPU backend a
    # vmapped init of large batches of games was seen to wedge XLA's thread pool now and then.
    init_j = jax.jit(init)
    learners = stack_params(
        [init_j(jax.random.key(c.seed), d) for c, d in zip(configs.values(), drs, strict=True)]
    )
    ckpt = out_dir / f"group-{group}.msgpack"
    status_path = out_dir / f"group-{group}.json"
    resumed = ckpt.exists() and status_path.exists()
    wall_before = 0.0
    if resumed:
        status = json.loads(status_path.read_text())
        if status.get("names") != names:
            raise PatrolError(f"{ckpt}: a checkpoint of other runs ({status.get('names')})")
        learners = load_tree(ckpt, learners)
        wall_before = float(status.get("wall_time", 0.0))
    start_updates = int(np.asarray(learners.updates)[0])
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
        loggers[name] = MetricsLogger(
            rd,
            models,
            present[i],
            resume_steps=start_updates * cfg0.batch_size if resumed else None,
        )
    t_start = time.perf_counter()
    compile_s = None

    def save(finished: bool) -> None:
        save_tree(ckpt, learners)
        write_json(
            status_path,
            {
                "names": names,
                "updates": int(np.asarray(learners.updates)[0]),
                "finished": finished,
                "wall_time": wall_before + time.perf_counter() - t_start,
            },
        )
        for lg in loggers.values():
            lg.flush()

    try:
        with progress_bar(show_progress, TextColumn("{task.fields[info]}")) as bar:
            total = cfg0.num_updates * cfg0.batch_size * len(names)
            task = bar.add_task(
                group,
                total=total,
                completed=start_updates * cfg0.batch_size * len(names),
                info="compiling",
            )
            for u in range(start_updates, cfg0.num_updates):
                t0 = time.perf_counter()
                learners, metrics = update_v(learners, settings)
                metrics = jax.device_get(metrics)
                heartbeat()
                now = time.perf_counter()
                if compile_s is None:
                    compile_s = now - t0
                sps = cfg0.batch_size * len(names) / max(now - t0, 1e-9)
                for i, name in enumerate(names):
                    m = {k: np.asarray(v)[i] for k, v in metrics.items()}
                    m["sps"] = sps / len(names)
                    m["wall_time"] = wall_before + now - t_start
                    loggers[name].log(flatten(m, models, present[i]))
                worst = min(float(np.asarray(metrics["mean_return"])[i]) for i in range(len(names)))
                bar.update(
                    task,
                    advance=cfg0.batch_size * len(names),
                    info=f"{sps / 1e3:.0f}k steps/s  lowest run return {worst:.1f}",
                )
                if (u + 1) % checkpoint_every_updates == 0:
                    save(finished=False)
    except KeyboardInterrupt:
        save(finished=False)
        for lg in loggers.values():
            lg.close()
        raise
    save(finished=True)
    for i, name in enumerate(names):
        one = jax.tree.map(lambda x, i=i: x[i], learners)
        save_tree(out_dir / name / POLICY, policy_tree(one))
        loggers[name].close()
    wall = wall_before + time.perf_counter() - t_start
    return {
        "skipped": False,
        "runs": names,
        "env_steps_per_run": cfg0.num_updates * cfg0.batch_size,
        "wall_time": wall,
        "compile_seconds": compile_s,
    }
