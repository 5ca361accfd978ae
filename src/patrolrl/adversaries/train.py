"""Best-response attackers: PPO on the attacker's side of the game, against a fixed patroller.

The learner is the patroller's jitted PPO turned around: the same clipped objective and update
epochs (:func:`~patrolrl.training.ppo.ppo_objective`, :func:`~patrolrl.training.ppo.run_epochs`),
GAE, observation normalization and actor-critic MLP, over the attacker's decisions
(:class:`~patrolrl.adversaries.env.AttackerGame`). Its targets are masked to the vertices
other than the patroller's. Rewards are divided by the capture reward, so that a capture
costs the attacker 1.

:func:`train_attacker` is the host loop: a progress bar, ``metrics.csv``, an atomic
checkpoint every few updates, ``--resume`` from it, and the final ``attacker.msgpack``.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct
from flax.training.train_state import TrainState
from rich.progress import TextColumn

from patrolrl.adversaries.env import AttackerCarry, AttackerGame
from patrolrl.adversaries.learned import ATTACKER, META, sight_mask
from patrolrl.errors import PatrolError
from patrolrl.fileio import atomic_write_text
from patrolrl.progress import progress_bar
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.checkpoint import load_tree, save_tree
from patrolrl.training.gae import compute_gae
from patrolrl.training.networks import ActorCritic
from patrolrl.training.normalization import RunningStats
from patrolrl.training.ppo import moving_average, ppo_objective, run_epochs, sample_action
from patrolrl.watchdog import heartbeat

CHECKPOINT = "checkpoint.msgpack"


@dataclass(frozen=True)
class AttackerConfig:
    """The attacker's PPO settings; ``total_steps`` counts decisions (attacks started)."""

    total_steps: int = 400_000
    num_envs: int = 128
    num_steps: int = 16
    update_epochs: int = 4
    num_minibatches: int = 4
    lr: float = 1e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    clip_value: bool = True
    vf_coef: float = 0.5
    ent_coef: float = 0.01
    max_grad_norm: float = 0.5
    hidden: tuple[int, ...] = (128, 128)
    activation: str = "tanh"
    obs_clip: float = 10.0
    sees: str = "all"  # what it reads of its observation (learned.sight_mask)
    seed: int = 0
    checkpoint_every: int = 10  # updates

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        return max(1, self.total_steps // self.batch_size)

    def validate(self) -> AttackerConfig:
        for f in ("total_steps", "num_envs", "num_steps", "update_epochs", "num_minibatches"):
            if getattr(self, f) < 1:
                raise PatrolError(f"attacker config: {f} must be >= 1, got {getattr(self, f)}")
        sight_mask(1, self.sees)
        if self.batch_size % self.num_minibatches:
            raise PatrolError(
                f"attacker config: num_envs * num_steps ({self.batch_size}) must divide into "
                f"num_minibatches ({self.num_minibatches})"
            )
        return self

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d


@struct.dataclass
class AttackerLearner:
    train_state: TrainState
    obs_stats: RunningStats
    carry: AttackerCarry
    obs: jax.Array
    allowed: jax.Array
    ep_return: jax.Array
    ema_return: jax.Array  # moving average of the patroller's return per finished game
    seen: jax.Array
    rng: jax.Array
    updates: jax.Array
    steps: jax.Array


def make_attacker_learner(
    config: AttackerConfig, num_vertices: int
) -> tuple[
    Callable[[jax.Array, AttackerGame], AttackerLearner],
    Callable[[AttackerLearner, AttackerGame], tuple],
]:
    """``(init(rng, game), update(learner, game))``, pure and jittable, for games of
    ``num_vertices`` (padded) vertices; the game is data, so one compilation serves every
    patroller of one network shape."""
    config.validate()
    n = config.num_envs
    net = ActorCritic(num_vertices, tuple(config.hidden), config.activation)
    schedule = optax.linear_schedule(
        config.lr, 0.0, config.num_updates * config.update_epochs * config.num_minibatches
    )
    tx = optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm), optax.adam(schedule, eps=1e-5)
    )
    sight = jnp.asarray(sight_mask(num_vertices, config.sees))

    def init(rng: jax.Array, game: AttackerGame) -> AttackerLearner:
        rng, k_net, k_env = jax.random.split(rng, 3)
        size = game.observation_size
        params = net.init(k_net, jnp.zeros(size), jnp.ones(num_vertices, bool))
        obs, allowed, carry = jax.vmap(game.reset)(jax.random.split(k_env, n))
        obs = obs * sight
        return AttackerLearner(
            train_state=TrainState.create(apply_fn=net.apply, params=params, tx=tx),
            obs_stats=RunningStats.create((size,)),
            carry=carry,
            obs=obs,
            allowed=allowed,
            ep_return=jnp.zeros(n),
            ema_return=jnp.zeros(()),
            seen=jnp.zeros((), bool),
            rng=rng,
            updates=jnp.zeros((), jnp.int32),
            steps=jnp.zeros((), jnp.int32),
        )

    def update(
        learner: AttackerLearner, game: AttackerGame
    ) -> tuple[AttackerLearner, dict[str, jax.Array]]:
        ts, stats = learner.train_state, learner.obs_stats
        scale = 1.0 / jnp.maximum(game.params.capture_reward, 1e-6)
        v_step = jax.vmap(game.step_autoreset)

        def env_step(c, _):
            carry, obs, allowed, rng, ep_ret = c
            rng, k_act, k_env = jax.random.split(rng, 3)
            logits, value = net.apply(ts.params, stats.normalize(obs, config.obs_clip), allowed)
            action, logp = sample_action(k_act, logits)
            n_obs, n_allowed, carry, reward, ended = v_step(
                jax.random.split(k_env, n), carry, action
            )
            n_obs = n_obs * sight
            ep_ret = ep_ret + reward
            out = {
                "obs": obs,
                "allowed": allowed,
                "action": action,
                "logp": logp,
                "value": value,
                "reward": reward * scale,
                "terminated": ended.failed,
                "done": ended.done,
                "final_obs": ended.final_obs * sight,
                "ep_return": ep_ret,
                "ep_captures": ended.captures,
            }
            return (carry, n_obs, n_allowed, rng, jnp.where(ended.done, 0.0, ep_ret)), out

        c0 = (learner.carry, learner.obs, learner.allowed, learner.rng, learner.ep_return)
        (carry, obs, allowed, rng, ep_ret), traj = jax.lax.scan(
            env_step, c0, None, config.num_steps
        )
        obs_n = stats.normalize(traj["obs"], config.obs_clip)
        # Bootstrap from the next decision's value; at a truncated game's end, its final obs.
        next_obs = jnp.concatenate([traj["obs"][1:], obs[None]])
        next_obs = jnp.where(traj["done"][..., None], traj["final_obs"], next_obs)
        _, next_values = net.apply(
            ts.params, stats.normalize(next_obs, config.obs_clip), traj["allowed"]
        )
        adv, targets = compute_gae(
            traj["reward"],
            traj["value"],
            next_values,
            traj["terminated"],
            traj["done"],
            config.gamma,
            config.gae_lambda,
        )
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731
        batch = {
            "obs": flat(obs_n),
            "allowed": flat(traj["allowed"]),
            "action": flat(traj["action"]),
            "logp": flat(traj["logp"]),
            "value": flat(traj["value"]),
            "adv": flat(adv),
            "target": flat(targets),
        }

        def loss_fn(params, mb):
            logits, value = net.apply(params, mb["obs"], mb["allowed"])
            total, _, aux = ppo_objective(logits, value, mb, config)
            return total, aux

        ts, rng, losses = run_epochs(ts, batch, loss_fn, rng, config)
        done = traj["done"]
        games = jnp.sum(done)
        # The patroller's return per finished game is minus the attacker's (in reward units).
        mean_patroller = -jnp.sum(jnp.where(done, traj["ep_return"], 0.0)) / jnp.maximum(games, 1)
        got = games > 0
        ema = moving_average(learner.ema_return, mean_patroller, learner.seen, got)
        new = AttackerLearner(
            train_state=ts,
            obs_stats=stats.update(traj["obs"]),
            carry=carry,
            obs=obs,
            allowed=allowed,
            ep_return=ep_ret,
            ema_return=ema,
            seen=learner.seen | got,
            rng=rng,
            updates=learner.updates + 1,
            steps=learner.steps + config.batch_size,
        )
        metrics = {k: v.mean() for k, v in losses.items()}
        metrics.update(
            steps=new.steps,
            games=games,
            patroller_return=mean_patroller,
            patroller_return_ema=ema,
            captures=jnp.sum(jnp.where(done, traj["ep_captures"], 0)) / jnp.maximum(games, 1),
        )
        return new, metrics

    return init, update


@functools.cache
def _programs(config: AttackerConfig, num_vertices: int) -> tuple[Any, Any]:
    """The jitted ``init`` and ``update``, shared by every training of one config and size
    (called with the seed and checkpoint period zeroed: the seed only enters through
    ``init``'s key)."""
    init, update = make_attacker_learner(config, num_vertices)
    return jax.jit(init), jax.jit(update)


def attacker_tree(learner: AttackerLearner) -> dict[str, Any]:
    """What playing a trained attacker needs: its network and observation statistics."""
    return {"params": learner.train_state.params, "obs_stats": learner.obs_stats}


METRIC_COLUMNS = (
    "steps",
    "wall_time",
    "games",
    "patroller_return",
    "patroller_return_ema",
    "captures",
    "loss",
    "actor_loss",
    "value_loss",
    "entropy",
    "approx_kl",
    "clip_frac",
)


def train_attacker(
    config: AttackerConfig,
    game: AttackerGame,
    out_dir: str | Path,
    *,
    meta: dict[str, Any] | None = None,
    resume: bool = False,
    show_progress: bool = True,
    label: str = "best response",
) -> dict[str, Any]:
    """Train (or resume) a best-response attacker into ``out_dir``; returns its status.

    ``meta`` (the patroller, the instance, the command) is recorded in ``attacker.json``. A
    directory whose training has finished is not trained again; one with a checkpoint
    continues from it with ``resume``.
    """
    out = Path(out_dir)
    config.validate()
    status_path = out / "status.json"
    if (out / ATTACKER).exists() and status_path.exists():
        status = json.loads(status_path.read_text())
        if status.get("finished"):
            return status
    if not resume and (out / CHECKPOINT).exists():
        raise PatrolError(f"--out: {out} already holds an attacker's training; use --resume")
    init_j, update_j = _programs(
        dataclasses.replace(config, seed=0, checkpoint_every=1), game.num_vertices
    )
    learner = init_j(jax.random.key(config.seed), game)
    status: dict[str, Any] = {"finished": False, "wall_time": 0.0, "steps": 0}
    if resume and (out / CHECKPOINT).exists():
        learner = load_tree(out / CHECKPOINT, learner)
        if status_path.exists():
            status.update(json.loads(status_path.read_text()))
    out.mkdir(parents=True, exist_ok=True)
    meta_doc = {
        "config": config.to_dict(),
        "num_vertices": game.num_vertices,
        "commit": git_commit(),
        "machine": machine_info(),
        **(meta or {}),
    }
    atomic_write_text(out / META, json.dumps(meta_doc, indent=1) + "\n")
    rows = _read_rows(out / "metrics.csv", int(learner.steps))
    wall_before = float(status.get("wall_time", 0.0))
    t0 = time.perf_counter()

    def save(finished: bool) -> None:
        save_tree(out / CHECKPOINT, learner)
        _write_rows(out / "metrics.csv", rows)
        status.update(
            finished=finished,
            steps=int(learner.steps),
            updates=int(learner.updates),
            wall_time=wall_before + time.perf_counter() - t0,
            patroller_return_ema=float(learner.ema_return),
        )
        atomic_write_text(status_path, json.dumps(status, indent=1) + "\n")

    info = TextColumn("{task.fields[info]}")
    total = config.num_updates * config.batch_size
    with progress_bar(show_progress, info) as bar:
        task = bar.add_task(label, total=total, completed=int(learner.steps), info="compiling")
        while int(learner.updates) < config.num_updates:
            learner, metrics = update_j(learner, game)
            metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
            heartbeat()
            metrics["wall_time"] = wall_before + time.perf_counter() - t0
            rows.append({k: metrics[k] for k in METRIC_COLUMNS})
            bar.update(
                task,
                completed=int(learner.steps),
                info=f"patroller's return {metrics['patroller_return_ema']:.1f}",
            )
            if int(learner.updates) % config.checkpoint_every == 0:
                save(False)
    save_tree(out / ATTACKER, attacker_tree(learner))
    save(True)
    return status


def _read_rows(path: Path, upto: int) -> list[dict[str, float]]:
    """The metrics rows already written, up to the checkpoint's step count (on resume)."""
    if not path.exists() or upto == 0:
        return []
    with path.open() as f:
        return [
            {k: float(v) for k, v in row.items()}
            for row in csv.DictReader(f)
            if float(row["steps"]) <= upto
        ]


def _write_rows(path: Path, rows: list[dict[str, float]]) -> None:
    lines = [",".join(METRIC_COLUMNS)]
    lines += [",".join(f"{r[c]:.6g}" for c in METRIC_COLUMNS) for r in rows]
    atomic_write_text(path, "\n".join(lines) + "\n")
