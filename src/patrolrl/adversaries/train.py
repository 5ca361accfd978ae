"""Best-response attackers: PPO on the attacker's side of the game, against a fixed patroller.

The learner is the patroller's jitted PPO turned around: the same clipped objective, update
epochs and optimizer (:func:`~patrolrl.training.ppo.ppo_objective`,
:func:`~patrolrl.training.ppo.run_epochs`, :func:`~patrolrl.training.ppo.optimizer`), GAE,
observation normalization and actor-critic MLP, over the attacker's decisions
(:class:`~patrolrl.adversaries.env.AttackerGame`). Its targets are masked to the vertices
other than the patroller's. Rewards are divided by the capture reward, so that a capture
costs the attacker 1.

:func:`train_attacker` runs it in the trainer's host loop
(:func:`~patrolrl.training.loop.train_loop`): a progress bar, ``metrics.csv`` (and TensorBoard
events), a checkpoint every few updates, ``--resume`` from it, and the final
``attacker.msgpack``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from flax.training.train_state import TrainState

from patrolrl.adversaries.env import AttackerCarry, AttackerGame
from patrolrl.adversaries.learned import ATTACKER, META, attacker_network, sight_mask
from patrolrl.errors import PatrolError
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.checkpoint import save_tree
from patrolrl.training.curriculum import moving_average
from patrolrl.training.gae import rollout_gae, standardized
from patrolrl.training.logger import LOSSES, MetricsLogger
from patrolrl.training.loop import RunFiles, train_loop, write_json
from patrolrl.training.normalization import RunningStats
from patrolrl.training.policy import policy_tree
from patrolrl.training.ppo import optimizer, ppo_objective, run_epochs, samples
from patrolrl.training.rollouts import flatten_steps, sample_action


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
    net = attacker_network(num_vertices, config.hidden, config.activation)
    tx = optimizer(config)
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
        adv, targets = rollout_gae(traj, next_values, config)
        batch = samples(traj, obs_n, standardized(adv), targets, allowed=traj["allowed"])
        batch = jax.tree.map(flatten_steps, batch)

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


METRIC_COLUMNS = (
    "steps",
    "wall_time",
    "games",
    "patroller_return",
    "patroller_return_ema",
    "captures",
    *LOSSES,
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
    files = RunFiles(out)
    done = files.read_status()
    if (out / ATTACKER).exists() and done.get("finished"):
        return done
    if not resume and files.has_checkpoint():
        raise PatrolError(f"--out: {out} already holds an attacker's training; use --resume")
    init_j, update_j = _programs(
        dataclasses.replace(config, seed=0, checkpoint_every=1), game.num_vertices
    )
    learner = init_j(jax.random.key(config.seed), game)
    status: dict[str, Any] = {"wall_time": 0.0, "finished": False}
    if resume:
        learner, status = files.resume(learner)
    out.mkdir(parents=True, exist_ok=True)
    meta_doc = {
        "config": config.to_dict(),
        "num_vertices": game.num_vertices,
        "commit": git_commit(),
        "machine": machine_info(),
        **(meta or {}),
    }
    write_json(out / META, meta_doc)
    total = config.num_updates * config.batch_size
    resume_steps = int(learner.steps) if resume else None
    logger = MetricsLogger(out, METRIC_COLUMNS, resume_steps, step="steps", total=total)

    def report(updates: int, metrics: dict[str, Any]) -> str:
        row = {k: float(metrics[k]) for k in METRIC_COLUMNS}
        logger.log(row)
        return f"patroller's return {row['patroller_return_ema']:.1f}"

    train_loop(
        learner,
        lambda learner: update_j(learner, game),
        files,
        status,
        num_updates=config.num_updates,
        steps_per_update=config.batch_size,
        report=report,
        loggers=[logger],
        checkpoint_every_steps=config.checkpoint_every * config.batch_size,
        describe=lambda learner: {
            "steps": int(learner.steps),
            "patroller_return_ema": float(learner.ema_return),
        },
        finish=lambda learner: save_tree(out / ATTACKER, policy_tree(learner)),
        label=label,
        show_progress=show_progress,
    )
    return status
