"""A training run on disk: the host loop around the jitted PPO update.

``RUN_DIR`` holds ``config.json`` (the resolved config, enough to rerun), ``instance.json``,
``metrics.csv`` and ``tb/`` (TensorBoard), ``checkpoint.msgpack`` (the latest, written
atomically) and periodic ones under ``checkpoints/``, ``policy.msgpack`` (the final policy)
and ``status.json``. An interrupted run (Ctrl-C, or a killed process) resumes from its last
checkpoint; resuming gives the same numbers as an uninterrupted run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.exported import cached_jit, cached_update, tree_digest
from patrolrl.game.types import EnvParams
from patrolrl.instances import Instance
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.checkpoint import CHECKPOINT, save_tree
from patrolrl.training.config import TrainConfig
from patrolrl.training.curriculum import DRSetting
from patrolrl.training.factories import env_params_for
from patrolrl.training.games import stack_instances
from patrolrl.training.logger import (
    MetricsLogger,
    flatten,
    lowest_first_catch,
    model_columns,
    per_model,
)
from patrolrl.training.loop import RunFiles, train_loop, write_json
from patrolrl.training.policy import (
    POLICY,
    load_teachers,
    load_trained,
    policy_tree,
    read_run,
    resolve_run,
)
from patrolrl.training.ppo import Learner, make_learner
from patrolrl.training.tunables import Tunables, without_tunables

__all__ = ["CHECKPOINT", "POLICY", "RunResult", "policy_tree", "read_run", "train_run"]


@dataclass
class RunResult:
    run_dir: Path
    env_steps: int
    wall_time: float
    finished: bool
    last_metrics: dict[str, float]


def training_params(config: TrainConfig, instance: Instance) -> EnvParams:
    """The game a config trains on: ``instance``'s, or its set of instances
    (``config.instances``) padded to their largest size, each with every team size of
    ``config.team_sizes`` (padded to ``patrollers``), stacked: each game draws one."""
    if not config.instances and not config.team_sizes:
        return env_params_for(config, instance)
    from patrolrl.instances.sets import parse_instance_set

    members = parse_instance_set(config.instances) if config.instances else [instance]
    sizes = sorted({m.num_vertices for m in members})
    if len(sizes) > 1 and config.policy != "gnn":
        raise PatrolError(
            f"--instances: the set has sizes {sizes[0]} to {sizes[-1]}; instances of several "
            "sizes train together only with --policy gnn"
        )
    pad = sizes[-1]
    pad_d = max(m.deadlines.shape[0] for m in members)
    teams = config.team_sizes or [None]
    return stack_instances(
        [env_params_for(config, m, pad, pad_d, n) for m in members for n in teams]
    )


def network_settings(policy: str) -> tuple[str, ...]:
    """The settings that shape a ``policy`` network and what it observes: a run that starts
    from another's policy (``--init``) must share them."""
    shape: tuple[str, ...] = ("policy", "last_capture", "mean_idleness", "belief", "targets")
    shape += (
        "belief_mode",
        "particles",
        "pair_hypotheses",
        "belief_switch",
        "belief_hesitation",
        "oracle_model",
        "critic_state",
        "normalize_obs",
        "obs_clip",
    )
    if policy == "gnn":
        return shape + ("gnn_width", "gnn_layers", "gnn_ego", "graph_norm")
    shape += ("hidden", "activation", "include_time")
    shape += ("include_history", "include_idleness", "one_hot_history")
    return shape + (("memory_size",) if policy == "gru" else ())


def init_settings(init: str) -> dict[str, Any]:
    """The network settings (:func:`network_settings`) of ``init``'s policy (a run directory
    or ``pretrained``), which a run that starts from it adopts unless told otherwise."""
    try:
        source, _ = read_run(resolve_run(init))
    except PatrolError as exc:
        raise PatrolError(f"--init: {exc}") from None
    return {k: getattr(source, k) for k in network_settings(source.policy)}


def init_source(config: TrainConfig) -> Path:
    """``config.init``'s run directory (or the shipped patroller's), checked against the
    config's network settings and team size before anything is compiled."""
    source = resolve_run(config.init)
    other, _ = read_run(source)
    shape = network_settings(config.policy)
    differs = [k for k in shape if getattr(other, k) != getattr(config, k)]
    if differs:
        theirs = ", ".join(f"{k}={getattr(other, k)!r}" for k in differs)
        raise PatrolError(f"--init: {source} was trained with other settings: {theirs}")
    if config.policy != "gnn" and (other.patrollers > 1) != (config.patrollers > 1):
        theirs = "a team" if other.patrollers > 1 else "alone"  # the team layout is not N's
        raise PatrolError(f"--init: {source} plays {theirs}, not in a team of {config.patrollers}")
    return source


def start_from(learner: Learner, config: TrainConfig, source: Path | None = None) -> Learner:
    """``learner`` with the networks (and observation statistics) of ``config.init``'s
    policy: a run directory or ``pretrained`` (``source``, if :func:`init_source` has
    checked it already). The optimizer starts afresh."""
    source = init_source(config) if source is None else source
    tree = load_trained(source).tree
    ts = learner.train_state
    try:
        fits = jax.tree.map(lambda a, b: a.shape == b.shape, ts.params, tree["params"])
    except ValueError:  # another structure
        fits = False
    if not all(jax.tree.leaves(fits)):
        raise PatrolError(f"--init: {source}'s network does not fit this game")
    params = jax.tree.map(lambda a, b: jax.numpy.asarray(b, a.dtype), ts.params, tree["params"])
    same = jax.tree.map(lambda a, b: a.shape == b.shape, tree["obs_stats"], learner.obs_stats)
    if all(jax.tree.leaves(same)):
        learner = learner.replace(obs_stats=tree["obs_stats"])
    elif config.normalizes_obs:
        raise PatrolError(f"--init: {source} was trained on observations of another length")
    return learner.replace(train_state=ts.replace(params=params))


def program_settings(
    config: TrainConfig, env_params: EnvParams, teachers: Any, tuned: bool = False
) -> dict:
    """What fixes a run's update program, beyond its arguments (the game's params among
    them, whose static fields, the attackers' code included, are in their structure): the
    settings (not the seed or the bookkeeping; with ``tuned``, not the numbers the program
    takes as data, :mod:`patrolrl.training.tunables`), and the teachers it closes over with
    the game they were loaded for."""
    settings = config.to_dict()
    if tuned:
        settings = without_tunables(settings)
    for k in ("seed", "log_every", "checkpoint_every_steps", "init"):
        settings.pop(k, None)
    taught = None
    if teachers is not None:
        taught = [
            None if p is None else {"config": p.config.to_dict(), "policy": p.tree}
            for p in teachers.policies
        ]
    game = tree_digest(env_params) if teachers is not None else None
    return {"config": settings, "game": game, "teachers": tree_digest(taught)}


def train_run(
    config: TrainConfig,
    instance: Instance,
    run_dir: str | Path,
    *,
    resume: bool = False,
    show_progress: bool = True,
    command: str | None = None,
    stop_after_steps: int | None = None,
    env_params: EnvParams | None = None,
    dr: DRSetting | None = None,
    model_names: list[str] | None = None,
    on_log: Callable[[dict[str, float]], None] | None = None,
) -> RunResult:
    """Train (or resume) the run in ``run_dir``.

    ``stop_after_steps`` stops early (with a checkpoint) once that many env steps are done,
    to train in pieces; ``--resume`` continues.

    ``env_params``, ``dr`` and ``model_names`` replace the game, the attacker draw and the
    attackers' names that the config implies (an experiment whose opponents include
    learned attackers gives them; a resume must give them again). ``on_log`` is called with
    every row written to ``metrics.csv`` (a sweep reports them to its scheduler).
    """
    run_dir = Path(run_dir)
    files = RunFiles(run_dir)
    if resume:
        config, instance = read_run(run_dir)
    elif files.has_checkpoint() or (run_dir / "config.json").exists():
        raise PatrolError(
            f"--out: {run_dir} already holds a run; use --resume {run_dir} or another --out"
        )
    config = config.with_models().validate()
    source = None  # a source that cannot start this run fails before anything compiles
    if config.init and not (resume and files.has_checkpoint()):
        source = init_source(config)
    models = model_names or config.model_names
    dr = dr or DRSetting.from_config(config)
    present = np.asarray(dr.base_weights) > 0
    env_params = env_params if env_params is not None else training_params(config, instance)
    teachers = load_teachers(config.teachers, instance, env_params) if config.teachers else None
    init, update = make_learner(config, env_params, teachers)
    # The game and the numeric settings are arguments of both programs: a training on
    # another instance of this size and layout, under another lr or clip_eps (a sweep's
    # trials), or a resume of this one reuses their compiled code.
    tunables = Tunables.from_config(config)
    update_j = cached_update(
        lambda learner, data: update(learner, *data),
        "ppo-update-tuned",
        program_settings(config, env_params, teachers, tuned=True),
    )
    init_j = cached_jit(init, "ppo-init-tuned", program_settings(config, env_params, None, True))
    learner = init_j(jax.random.key(config.seed), dr, env_params)
    if source is not None:
        learner = start_from(learner, config, source)
    status: dict[str, Any] = {"wall_time": 0.0, "finished": False}
    if resume:  # without a checkpoint yet, the run starts again from its first update
        learner, status = files.resume(learner)
        if status.get("finished"):
            raise PatrolError(f"--resume: {run_dir} has finished ({status.get('env_steps')} steps)")
    else:
        run_dir.mkdir(parents=True, exist_ok=True)
        instance.save(run_dir / "instance.json")
        write_json(
            run_dir / "config.json",
            {
                "config": config.to_dict(),
                "instance": instance.name,
                "command": command,
                "commit": git_commit(),
                "machine": machine_info(),
            },
        )
    resume_steps = int(learner.env_steps) if resume else None
    fields = model_columns(models, present, config.priority_temperature > 0)
    logger = MetricsLogger(run_dir, fields, resume_steps)
    last_row: dict[str, float] = {}

    def report(updates: int, metrics: dict[str, Any]) -> str:
        nonlocal last_row
        last_row = flatten(metrics, models, present)
        if updates % config.log_every == 0 or updates == config.num_updates:
            logger.log(last_row)
            if on_log is not None:
                on_log(last_row)
        played = [m for m, p in zip(models, present, strict=True) if p]
        seen = list(per_model(last_row, "captures", played).values())
        caps = np.mean(seen) if seen else np.nan
        line = (
            f"{metrics['sps'] / 1e3:.0f}k steps/s  return {last_row['mean_return']:.1f}  "
            f"captures {caps:.2f}"
        )
        return line + lowest_first_catch(last_row, played)

    learner, finished = train_loop(
        learner,
        lambda learner: update_j(learner, (dr, env_params, tunables)),
        files,
        status,
        num_updates=config.num_updates,
        steps_per_update=config.batch_size,
        report=report,
        loggers=[logger],
        checkpoint_every_steps=config.checkpoint_every_steps,
        describe=lambda learner: {"env_steps": int(learner.env_steps)},
        finish=lambda learner: save_tree(run_dir / POLICY, policy_tree(learner)),
        keep_checkpoints=True,
        stop_after_steps=stop_after_steps,
        show_progress=show_progress,
    )
    return RunResult(
        run_dir, int(learner.env_steps), float(status["wall_time"]), finished, last_row
    )
