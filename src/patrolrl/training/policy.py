"""A trained policy on disk: reading a run directory's config, instance and policy weights.

:func:`read_run` gives a run's config and instance; :func:`load_trained` also gives its
policy (the final ``policy.msgpack``, or the latest checkpoint of an unfinished run) and the
``logits(net_params, obs_stats, obs)`` function that plays it. Learned patrollers and the
teachers of distillation (:func:`load_teachers`) both read runs through it; :func:`resolve_run`
turns a run's name (``pretrained``, the shipped graph network's) into its folder.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax

from patrolrl.errors import PatrolError
from patrolrl.game.attackers import SPEC_MODELS, attacker_names
from patrolrl.game.types import EnvParams
from patrolrl.instances import Instance, load_instance_json
from patrolrl.training.checkpoint import CHECKPOINT, load_tree
from patrolrl.training.config import PAPER_SETTINGS, TrainConfig
from patrolrl.training.curriculum import DRSetting
from patrolrl.training.distill import Teachers
from patrolrl.training.factories import env_params_for, policy_logits
from patrolrl.training.ppo import make_learner

POLICY = "policy.msgpack"
PRETRAINED = "pretrained"


def pretrained_dir() -> Path:
    """The run directory of the pretrained graph network shipped in the package
    (``patrolrl/patrollers/pretrained_gnn``, package data that ``scripts/train_pretrained.py``
    writes)."""
    return Path(__file__).resolve().parents[1] / "patrollers" / "pretrained_gnn"


def resolve_run(name: str | os.PathLike[str]) -> Path:
    """The run directory ``name`` stands for: ``pretrained``'s, or ``name`` itself."""
    text = os.fspath(name)
    if text.lower() == PRETRAINED:
        folder = pretrained_dir()
        if not (folder / POLICY).exists():
            raise PatrolError(
                "pretrained: this install has no pretrained patroller; run "
                "scripts/train_pretrained.py from a source checkout"
            )
        return folder
    return Path(text)


def read_run(run_dir: str | Path) -> tuple[TrainConfig, Instance]:
    """The config and instance of an existing run directory."""
    run_dir = Path(run_dir)
    cfg_path = run_dir / "config.json"
    if not cfg_path.exists():
        raise PatrolError(f"{run_dir}: not a run directory (no config.json)")
    try:
        data = json.loads(cfg_path.read_text())
    except json.JSONDecodeError as exc:
        raise PatrolError(f"{cfg_path}: not valid JSON ({exc.msg})") from None
    # Runs saved before TrainConfig's defaults became the recommended DR patroller's had the
    # paper's: a setting such a run does not name is the paper's.
    settings = {**PAPER_SETTINGS, **data.get("config", {})}
    # Runs saved before the config named its models played the six of SPEC section 3.
    if not settings.get("models"):
        settings["models"] = list(SPEC_MODELS)
    if settings.get("policy") == "gnn":
        # Graph networks saved before these settings existed played raw features through
        # a readout without the current vertex.
        settings.setdefault("graph_norm", False)
        settings.setdefault("gnn_ego", False)
    config = TrainConfig.from_dict(settings, source=str(cfg_path))
    return config, load_instance_json(run_dir / "instance.json")


# Settings that do not change what a run learns: a run kept under other values is still it.
BOOKKEEPING = ("log_every", "checkpoint_every_steps")


def check_same_run(run_dir: str | Path, config: TrainConfig) -> None:
    """Refuse to reuse ``run_dir`` for ``config`` when it holds a run of other settings.

    Experiments skip or resume the runs they find; without this check a folder trained under
    other settings (another observation, budget or seed) would be read as the run asked for.
    Teachers are compared by their folders' names, so a copied results folder still matches.
    """
    run_dir = Path(run_dir)
    if not (run_dir / "config.json").exists():
        return
    saved, _ = read_run(run_dir)
    mine, theirs = config.with_models().to_dict(), saved.to_dict()
    for d in (mine, theirs):
        d["teachers"] = [Path(t).name for t in d["teachers"]]
    for key in sorted(mine):
        if key not in BOOKKEEPING and mine[key] != theirs.get(key):
            raise PatrolError(
                f"{run_dir}: holds a run with {key}={theirs.get(key)!r}, not {mine[key]!r}; "
                "move it away or choose another --out"
            )


def policy_tree(learner: Any) -> dict[str, Any]:
    """The part of a learner (a patroller's or an attacker's) that plays: its network
    parameters and observation statistics."""
    return {"params": learner.train_state.params, "obs_stats": learner.obs_stats}


@dataclass(frozen=True)
class TrainedPolicy:
    """A run's policy: ``logits(tree["params"], tree["obs_stats"], obs)`` plays it."""

    run_dir: Path
    config: TrainConfig
    instance: Instance
    env_params: EnvParams
    tree: dict[str, Any]
    logits: Any


def load_trained(run_dir: str | Path) -> TrainedPolicy:
    """The policy of a finished run, or the latest checkpoint of an unfinished one."""
    run_dir = Path(run_dir)
    config, instance = read_run(run_dir)
    trained_on = env_params_for(config, instance)
    init, _ = make_learner(config, trained_on)
    env_params = trained_on.replace(obs=trained_on.obs.played())  # what its policy reads
    dr = DRSetting.from_config(config)
    if (run_dir / POLICY).exists():
        # The policy's structure, traced without compiling anything.
        shapes = jax.eval_shape(init, jax.random.key(0), dr)
        tree = jax.tree.map(jax.numpy.asarray, load_tree(run_dir / POLICY, policy_tree(shapes)))
    elif (run_dir / CHECKPOINT).exists():  # an unfinished run: play its latest checkpoint
        template = jax.jit(init)(jax.random.key(0), dr)
        tree = policy_tree(load_tree(run_dir / CHECKPOINT, template))
    else:
        raise PatrolError(f"{run_dir}: the run has no policy or checkpoint yet")
    return TrainedPolicy(
        run_dir, config, instance, env_params, tree, policy_logits(config, env_params)
    )


# ---------------------------------------------------------------- teachers of distillation
def teacher_dirs(paths: Sequence[str | Path]) -> list[Path]:
    """Run directories named by ``paths``: each is a run, or a folder of runs (such as a
    ``table1`` runs folder), of which the single-model runs are taken."""
    found: list[Path] = []
    for path in map(Path, paths):
        if (path / "config.json").exists():
            found.append(path)
        elif path.is_dir():
            models = set(attacker_names())
            for sub in sorted(path.iterdir()):
                if (sub / "config.json").exists() and _model_of(sub) in models:
                    found.append(sub)
        else:
            raise PatrolError(f"--teachers: {path}: no such run directory")
    if not found:
        raise PatrolError(f"--teachers: no single-model runs under {', '.join(map(str, paths))}")
    return found


def _model_of(run_dir: Path) -> str:
    """The attacker setting a run was trained against, read as every run is read."""
    return read_run(run_dir)[0].attacker.upper()


def load_teachers(
    paths: Sequence[str | Path], instance: Instance, env_params: EnvParams
) -> Teachers:
    """The teachers named by ``paths``, checked against the student's instance and game."""
    names = list(env_params.models.names)
    policies: list[TrainedPolicy | None] = [None] * len(names)
    for run_dir in teacher_dirs(paths):
        p = load_trained(run_dir)
        model = p.config.attacker.upper()
        if model not in names:
            raise PatrolError(
                f"--teachers: {run_dir} was trained against {p.config.attacker!r}; "
                "a teacher must be a single-model specialist"
            )
        if policies[names.index(model)] is not None:
            raise PatrolError(f"--teachers: two teachers for {model}")
        if p.instance != instance:
            raise PatrolError(
                f"--teachers: {run_dir} was trained on {p.instance.name}, "
                f"not on the student's instance {instance.name}"
            )
        if p.env_params.obs.belief and not env_params.obs.belief:
            raise PatrolError(f"--teachers: {run_dir} reads the belief block; give --belief")
        if p.env_params.obs.belief and (differ := _belief_differences(p.env_params, env_params)):
            raise PatrolError(
                f"--teachers: {run_dir} reads a belief of other settings than the student's "
                f"(its {', '.join(differ)}): it would read the student's filter as its own"
            )
        policies[names.index(model)] = p
    return Teachers(tuple(policies))


def _belief_differences(teacher: EnvParams, student: EnvParams) -> list[str]:
    """The settings of the teacher's belief filter that differ from the student's, as
    ``name=value``: a teacher reads its belief block from the student's game state, so the
    two filters must weigh the same hypotheses in the same way."""
    t, s = teacher.obs, student.obs
    fields = ["belief_mode", "belief_switch", "belief_hesitation"]
    if t.belief_mode == "particles":
        fields += ["particles", "pair_hypotheses"]
    differ = [f"{f}={getattr(t, f)!r}" for f in fields if getattr(t, f) != getattr(s, f)]
    known = [p.known.names if p.known is not None else () for p in (teacher, student)]
    if known[0] != known[1]:
        differ.append(f"models={','.join(known[0])}")
    return differ
