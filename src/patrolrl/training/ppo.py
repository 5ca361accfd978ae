"""Clipped PPO with domain randomization over attacker models, jitted end to end.

In PureJaxRL's manner, :func:`make_learner` returns a pure ``init(rng)`` and a pure
``update(learner)`` (one rollout, GAE and the update epochs), and :func:`make_train` returns
a pure ``train(rng)`` that scans ``update`` over the whole run; both vmap over seeds and over
attacker settings (:class:`~patrolrl.training.curriculum.DRSetting`), so several runs train in
one program. The rollout is a feed-forward policy's or a recurrent one's
(:mod:`patrolrl.training.rollouts`); the attacker model each game draws follows the
curriculum of :mod:`patrolrl.training.curriculum`; the network, the observation normalizer and
the game come from the config (:mod:`patrolrl.training.factories`).

Unlike PureJaxRL, time-limit truncation is bootstrapped with the critic's value of the final
observation; only termination (an attack that succeeded) cuts the return.

The objective (:func:`ppo_objective`), the update epochs (:func:`run_epochs`) and the
optimizer (:func:`optimizer`) also serve the attacker's trainer
(:mod:`patrolrl.adversaries.train`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct
from flax.training.train_state import TrainState

from patrolrl.errors import PatrolError
from patrolrl.game.types import EnvParams, EnvState
from patrolrl.training.config import TrainConfig
from patrolrl.training.curriculum import (
    DR_MODES,
    DRSetting,
    ModelStats,
    favoured,
    model_statistics,
    normalized_advantages,
    sampling_weights,
)
from patrolrl.training.distill import Teachers, kl_to_teacher
from patrolrl.training.factories import env_params_for, obs_normalizer, policy_network
from patrolrl.training.gae import rollout_gae
from patrolrl.training.games import Games
from patrolrl.training.normalization import RewardScaler, RunningStats
from patrolrl.training.rollouts import FeedForward, Recurrent, Segment, game_step, paying_model
from patrolrl.training.tunables import Tuned

# DR_MODES, DRSetting and env_params_for are imported from here by many callers.
__all__ = ["DR_MODES", "DRSetting", "Learner", "env_params_for", "make_learner", "make_train"]


@struct.dataclass
class Learner:
    """Everything a training run carries from one update to the next (and checkpoints)."""

    train_state: TrainState
    obs_stats: RunningStats
    reward_scaler: RewardScaler
    env_state: EnvState
    obs: jax.Array
    ep_return: jax.Array
    model_stats: ModelStats
    weights: jax.Array
    rng: jax.Array
    updates: jax.Array
    env_steps: jax.Array
    memory: jax.Array  # (num_envs, M): a recurrent policy's memory (M = 1, unused, for an MLP)
    start: jax.Array  # (num_envs,): the next step is the first of its game
    instance: jax.Array  # (num_envs,): each game's instance, in a set of instances (Games)


def optimizer(
    config: Any, schedule: str = "linear", decay_rate: float = 0.1
) -> optax.GradientTransformation:
    """Adam (eps 1e-5) on gradients clipped to ``config.max_grad_norm``. Its step size starts
    at ``config.lr`` and, over the run's gradient steps, decays linearly to 0 (``linear``),
    exponentially to ``decay_rate`` times it (``exponential``), or not at all."""
    total = config.num_updates * config.update_epochs * config.num_minibatches
    lr: optax.ScalarOrSchedule = config.lr
    if schedule == "linear":
        lr = optax.linear_schedule(config.lr, 0.0, total)
    elif schedule == "exponential":
        lr = optax.exponential_decay(config.lr, total, decay_rate)
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(lr, eps=1e-5))


def clipped_surrogate(ratio: jax.Array, adv: jax.Array, clip_eps: float) -> jax.Array:
    """PPO's clipped policy loss: ``-mean(min(r A, clip(r, 1-eps, 1+eps) A))``."""
    clipped = jnp.clip(ratio, 1 - clip_eps, 1 + clip_eps)
    return -jnp.mean(jnp.minimum(ratio * adv, clipped * adv))


def value_loss(
    value: jax.Array, old_value: jax.Array, target: jax.Array, clip_eps: float, clip: bool
) -> jax.Array:
    """Half the squared error, with PPO's optional clipping of the value change."""
    err = (value - target) ** 2
    if clip:
        v_clip = old_value + jnp.clip(value - old_value, -clip_eps, clip_eps)
        err = jnp.maximum(err, (v_clip - target) ** 2)
    return 0.5 * jnp.mean(err)


def ppo_objective(
    logits: jax.Array, value: jax.Array, mb: dict[str, jax.Array], config: Any
) -> tuple[jax.Array, jax.Array, dict[str, jax.Array]]:
    """PPO's loss on a minibatch: ``(loss, log-probabilities of every action, metrics)``.

    ``mb`` holds the rollout's ``action``, ``logp``, ``value``, ``adv`` and ``target``;
    ``config`` gives ``clip_eps``, ``clip_value``, ``vf_coef`` and ``ent_coef``. The patroller's
    and the attacker's trainers (:mod:`patrolrl.adversaries.train`) share it.
    """
    logp_all = jax.nn.log_softmax(logits)
    logp = jnp.take_along_axis(logp_all, mb["action"][:, None], 1)[:, 0]
    ratio = jnp.exp(logp - mb["logp"])
    actor = clipped_surrogate(ratio, mb["adv"], config.clip_eps)
    v_loss = value_loss(value, mb["value"], mb["target"], config.clip_eps, config.clip_value)
    probs = jnp.exp(logp_all)
    entropy = -jnp.mean(jnp.sum(jnp.where(probs > 0, probs * logp_all, 0.0), -1))
    total = actor + config.vf_coef * v_loss - config.ent_coef * entropy
    return (
        total,
        logp_all,
        {
            "loss": total,
            "actor_loss": actor,
            "value_loss": v_loss,
            "entropy": entropy,
            "approx_kl": jnp.mean((ratio - 1) - (logp - mb["logp"])),
            "clip_frac": jnp.mean(jnp.abs(ratio - 1) > config.clip_eps),
        },
    )


def samples(
    traj: dict[str, jax.Array],
    obs: jax.Array,
    adv: jax.Array,
    targets: jax.Array,
    **extra: jax.Array,
) -> dict[str, jax.Array]:
    """The update's samples of a rollout ``traj``: the observations as the network reads them
    (``obs``), the actions, their log-probabilities and values, the advantages and the value
    targets (what :func:`ppo_objective` reads), and ``extra``."""
    return {
        "obs": obs,
        "action": traj["action"],
        "logp": traj["logp"],
        "value": traj["value"],
        "adv": adv,
        "target": targets,
        **extra,
    }


def gradient_chunks(config: TrainConfig, num_vertices: int) -> int:
    """How many passes a minibatch's gradient is accumulated over (``config.grad_chunk``
    samples each). Automatic (``grad_chunk`` 0): one, except for the graph network on a CPU,
    whose passes of about ``800 / sqrt(K)`` samples keep its ``(samples, K, H)`` tensors in
    cache: at 10 vertices, 16 passes of 256 samples take about 0.6 of the time of one pass
    over 4,096 (``benchmarks/gnn_gradient.py`` measures both)."""
    samples = config.minibatch_samples
    if config.grad_chunk:
        return samples // config.grad_chunk
    if config.policy != "gnn" or jax.default_backend() != "cpu":
        return 1
    target = 800 / math.sqrt(num_vertices)
    sizes = [d for d in range(1, samples + 1) if samples % d == 0]
    best = min(sizes, key=lambda d: abs(math.log(d / target)))
    return samples // best


def chunked(x: jax.Array, n: int, axis: int = 0) -> jax.Array:
    """``x`` split along ``axis`` into ``n`` equal parts, stacked along a new axis 0."""
    x = x.reshape(x.shape[:axis] + (n, -1) + x.shape[axis + 1 :])
    return jnp.moveaxis(x, axis, 0)


def accumulated(grad_fn: Callable, chunks: int, axis: int = 0) -> Callable:
    """``grad_fn(params, mb) -> ((loss, aux), grads)`` of a mean loss, computed over ``chunks``
    equal parts of ``mb`` in turn and averaged: the same result, up to rounding, with the
    working set of one part (gradient accumulation)."""
    if chunks == 1:
        return grad_fn

    def fn(params: Any, mb: dict[str, jax.Array]):
        parts = jax.tree.map(lambda x: chunked(x, chunks, axis), mb)
        first = jax.tree.map(lambda x: x[0], parts)
        shapes = jax.eval_shape(grad_fn, params, first)
        zeros = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)

        def part(total, piece):
            return jax.tree.map(jnp.add, total, grad_fn(params, piece)), None

        total, _ = jax.lax.scan(part, zeros, parts)
        return jax.tree.map(lambda x: x / chunks, total)

    return fn


def run_epochs(
    ts: TrainState,
    batch: dict[str, jax.Array],
    loss_fn: Callable[[Any, dict[str, jax.Array]], tuple[jax.Array, dict]],
    rng: jax.Array,
    config: Any,
    axis: int = 0,
    chunks: int = 1,
    tx: optax.GradientTransformation | None = None,
) -> tuple[TrainState, jax.Array, dict[str, jax.Array]]:
    """``config.update_epochs`` passes over ``batch`` in ``config.num_minibatches`` shuffled
    minibatches: ``(train state, rng, losses)``. The samples lie along ``axis`` of every
    leaf: 0 for flat samples, 1 for a recurrent policy's ``(T, envs, ...)`` sequences, whose
    minibatches are whole sequences of some of the envs. Each minibatch's gradient is
    accumulated over ``chunks`` parts (:func:`accumulated`). ``tx`` (default: the train
    state's own) is the optimizer that applies the gradients, of the train state's structure."""
    grad_fn = accumulated(jax.value_and_grad(loss_fn, has_aux=True), chunks, axis)
    size = jax.tree.leaves(batch)[0].shape[axis]

    def split(x: jax.Array, perm: jax.Array) -> jax.Array:
        return chunked(jnp.take(x, perm, axis=axis), config.num_minibatches, axis)

    def epoch(carry, _):
        ts, rng = carry
        rng, k_perm = jax.random.split(rng)
        perm = jax.random.permutation(k_perm, size)
        mbs = jax.tree.map(lambda x: split(x, perm), batch)

        def minibatch(ts, mb):
            (_, aux), grads = grad_fn(ts.params, mb)
            if tx is None:
                return ts.apply_gradients(grads=grads), aux
            updates, opt_state = tx.update(grads, ts.opt_state, ts.params)
            params = optax.apply_updates(ts.params, updates)
            return ts.replace(step=ts.step + 1, params=params, opt_state=opt_state), aux

        ts, aux = jax.lax.scan(minibatch, ts, mbs)
        return (ts, rng), aux

    (ts, rng), losses = jax.lax.scan(epoch, (ts, rng), None, config.update_epochs)
    return ts, rng, losses


def make_learner(
    config: TrainConfig, env_params: EnvParams, teachers: Teachers | None = None
) -> tuple[Callable[..., Learner], Callable[..., tuple[Learner, dict]]]:
    """``(init(rng, dr, game=None), update(learner, dr, game=None))``: pure, jittable and
    vmappable.

    ``game`` is the game's params, of ``env_params``'s shapes and static fields; None plays
    ``env_params`` itself, which the program then closes over. Given as an argument of the
    jitted function (as :func:`patrolrl.training.run.train_run` does), the game is data, so
    one compiled update trains every instance of one size and layout (and XLA does not
    constant-fold the game's arrays). With ``teachers``, the loss adds the distillation term
    of :mod:`patrolrl.training.distill`.
    """
    config.validate()
    n_envs, n_steps = config.num_envs, config.num_steps
    chunks = gradient_chunks(config, env_params.num_vertices)
    shapes = Games(env_params)  # what the static settings read; each call has its own game
    if shapes.multi and teachers is not None:
        raise PatrolError("distillation trains on one instance, not a set of instances")
    num_models = env_params.attacker_weights.shape[-1]
    net = policy_network(config, shapes.template.num_vertices)
    recurrent = config.policy == "gru"
    mem_size = config.memory_size if recurrent else 1
    tx = optimizer(config, config.lr_schedule, config.lr_decay_rate)
    normalizer = obs_normalizer(config)
    kind = Recurrent if recurrent else FeedForward
    favourites = config.priority_temperature  # > 0: the worst-case curriculum within priority

    def played(game: EnvParams | None, stats: Any = None) -> tuple[EnvParams, Games, Any]:
        """The game's params (with the curriculum's favourites, given ``stats``), its batch
        of games and the policy that plays them."""
        game = env_params if game is None else game
        games = Games(game if stats is None else favoured(game, stats))
        return game, games, kind(net, normalizer.normalize, games.action_mask)

    def init(rng: jax.Array, dr: DRSetting, game: EnvParams | None = None) -> Learner:
        game, games, policy = played(game)
        rng, k_net, k_env = jax.random.split(rng, 3)
        obs_dim = games.template.observation_size
        net_params = policy.init(k_net, obs_dim, mem_size)
        ts = TrainState.create(apply_fn=net.apply, params=net_params, tx=tx)
        weights = dr.base_weights
        obs, env_state, instance = games.reset(k_env, n_envs, weights)
        return Learner(
            train_state=ts,
            # A graph network's statistics have one entry per feature (or, unused, one in
            # all): its policy has no array whose shape depends on the instance.
            obs_stats=normalizer.create(obs_dim),
            reward_scaler=RewardScaler.create(n_envs),
            env_state=env_state,
            obs=obs,
            ep_return=jnp.zeros(n_envs),
            model_stats=ModelStats.create(num_models, game.vertex_mask if favourites else None),
            weights=weights,
            rng=rng,
            updates=jnp.zeros((), jnp.int32),
            env_steps=jnp.zeros((), jnp.int32),
            memory=jnp.zeros((n_envs, mem_size)),
            start=jnp.ones(n_envs, bool),
            instance=instance,
        )

    def loss_fn(policy: Any, cfg: Any, params: Any, mb: dict[str, jax.Array]):
        logits, value, mb = policy.outputs(params, mb)
        total, logp_all, aux = ppo_objective(logits, value, mb, cfg)
        if teachers is not None:
            distill = jnp.mean(mb["distill_w"] * kl_to_teacher(mb["teacher_logp"], logp_all))
            total = total + config.distill_coef * distill
        else:
            distill = jnp.zeros(())
        aux.update(loss=total, distill_loss=distill, distill_share=jnp.mean(mb["distill_w"]))
        return total, aux

    def update(
        learner: Learner, dr: DRSetting, game: EnvParams | None = None, tuned: Any = None
    ) -> tuple[Learner, dict[str, jax.Array]]:
        game, games, policy = played(game, learner.model_stats)
        # tuned: the numeric settings as data (training.tunables), else the config's own; the
        # optimizer is built from them (a train state's own may be another run's, whose
        # program this one shares)
        cfg = config if tuned is None else Tuned(config, tuned)
        tx_now = optimizer(cfg, config.lr_schedule, config.lr_decay_rate)
        ts, obs_stats = learner.train_state, learner.obs_stats
        params_env = game.replace(attacker_weights=learner.weights)
        step = game_step(
            games,
            learner.weights,
            params_env,
            teachers,
            config.distill_when,
            config.reward_signal,
            config.idleness_cost,
            config.idleness_limit,
            config.overdue_cost,
            paying_model(config),
            config.overdue_time,
        )
        seg, traj, next_values = policy.rollout(
            ts.params, obs_stats, step, Segment.of(learner), n_steps
        )

        # ---------------------------------------------------------- advantages
        if config.normalize_reward:
            rewards = learner.reward_scaler.scale(traj["reward"])
            scaler = learner.reward_scaler.update(traj["reward"], traj["done"], cfg.gamma)
        else:
            rewards, scaler = traj["reward"], learner.reward_scaler
        adv, targets = rollout_gae(traj, next_values, cfg, rewards)
        adv = normalized_advantages(adv, traj["attacker"], num_models, dr)

        # ---------------------------------------------------------- update epochs
        obs = normalizer.normalize(obs_stats, traj["obs"])
        taught = {k: traj[k] for k in ("teacher_logp", "distill_w")}
        batch = policy.batch(samples(traj, obs, adv, targets, **taught), traj, learner.memory)
        loss = functools.partial(loss_fn, policy, cfg)
        ts, rng, losses = run_epochs(ts, batch, loss, seg.rng, cfg, policy.axis, chunks, tx_now)

        # ---------------------------------------------------------- statistics
        old = learner.model_stats
        stats, per_model = model_statistics(old, traj, num_models, favourites, dr.floor)
        new = learner.replace(**seg._asdict()).replace(
            train_state=ts,
            obs_stats=normalizer.update(obs_stats, traj["obs"]),
            reward_scaler=scaler,
            model_stats=stats,
            weights=sampling_weights(dr, stats),
            rng=rng,
            updates=learner.updates + 1,
            env_steps=learner.env_steps + config.batch_size,
        )
        n_done = jnp.sum(traj["done"])
        returned = jnp.sum(jnp.where(traj["done"], traj["ep_return"], 0.0))
        metrics = {k: v.mean() for k, v in losses.items()}
        metrics.update(env_steps=new.env_steps, episodes=n_done, **per_model)
        metrics.update(mean_return=returned / jnp.maximum(n_done, 1), model_weight=learner.weights)
        return new, metrics

    return init, update


def make_train(
    config: TrainConfig, env_params: EnvParams
) -> Callable[[jax.Array, DRSetting], tuple[Learner, dict]]:
    """A pure ``train(rng, dr) -> (learner, metrics per update)`` for the whole run."""
    init, update = make_learner(config, env_params)

    def train(rng: jax.Array, dr: DRSetting):
        learner = init(rng, dr)
        return jax.lax.scan(lambda lr, _: update(lr, dr), learner, None, config.num_updates)

    return train
