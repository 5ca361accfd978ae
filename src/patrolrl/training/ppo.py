"""Clipped PPO with domain randomization over attacker models, jitted end to end.

In PureJaxRL's manner, :func:`make_learner` returns a pure ``init(rng)`` and a pure
``update(learner)`` (one rollout, GAE and the update epochs), and :func:`make_train` returns
a pure ``train(rng)`` that scans ``update`` over the whole run; both vmap over seeds and over
attacker settings (:class:`DRSetting`), so several runs train in one program.

Unlike PureJaxRL, time-limit truncation is bootstrapped with the critic's value of the final
observation; only termination (an attack that succeeded) cuts the return.

The trainer sees each game's attacker model (the policy never does). It logs returns,
captures and lengths per model, and its sampling weights can be rebalanced each update:
equal shares of steps per model (``balanced``), towards the weakest model (``adaptive``), or
towards the model with the lowest normalized return, return / a per-model reference
(``regret``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct
from flax.training.train_state import TrainState

from patrolrl.errors import PatrolError
from patrolrl.game.env import attacker_weights, make_params, stack_params
from patrolrl.game.graph_obs import graph_feature_names
from patrolrl.game.types import EnvParams, EnvState, ObsConfig
from patrolrl.instances import Instance
from patrolrl.training.config import TrainConfig
from patrolrl.training.distill import (
    Teachers,
    distill_weight,
    kl_to_teacher,
    teacher_log_probs,
)
from patrolrl.training.gae import compute_gae
from patrolrl.training.games import Games
from patrolrl.training.graph_networks import GraphActorCritic
from patrolrl.training.networks import ActorCritic, GRUActorCritic, unroll
from patrolrl.training.normalization import ObsNormalizer, RewardScaler, RunningStats

DR_MODES = {"uniform": 0, "balanced": 1, "adaptive": 2, "regret": 3}
EMA = 0.1


@struct.dataclass
class DRSetting:
    """How games draw their attacker model; data, so settings vmap."""

    base_weights: jax.Array  # (A,) the user's weights over models
    mode: jax.Array  # 0 uniform, 1 balanced, 2 adaptive, 3 regret
    per_model_advantages: jax.Array  # bool
    temperature: jax.Array
    floor: jax.Array
    reference: jax.Array  # (A,) regret's per-model reference returns; 0: the running best

    @staticmethod
    def from_config(config: TrainConfig) -> DRSetting:
        spec: Any = config.attacker
        models = config.model_names
        if config.attacker_weights is not None:
            names = [a.strip() for a in config.attacker.split(",")]
            if config.attacker.lower() in ("dr", "all"):
                names = models
            if len(names) != len(config.attacker_weights):
                raise PatrolError(
                    f"config: {len(config.attacker_weights)} attacker_weights "
                    f"for {len(names)} models"
                )
            spec = dict(zip(names, config.attacker_weights, strict=True))
        return DRSetting(
            base_weights=jnp.asarray(attacker_weights(spec, models), jnp.float32),
            mode=jnp.asarray(DR_MODES[config.dr_mode], jnp.int32),
            per_model_advantages=jnp.asarray(config.per_model_advantages),
            temperature=jnp.asarray(config.adaptive_temperature, jnp.float32),
            floor=jnp.asarray(config.adaptive_floor, jnp.float32),
            reference=jnp.asarray(
                config.dr_reference or (0.0,) * len(models), jnp.float32
            ),
        )


@struct.dataclass
class ModelStats:
    """Moving averages, per attacker model, of finished games' returns and lengths, and the
    best moving average of the return so far."""

    returns: jax.Array
    lengths: jax.Array
    seen: jax.Array
    best: jax.Array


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


def obs_config(config: TrainConfig) -> ObsConfig:
    return ObsConfig(
        include_time=config.include_time,
        include_history=config.include_history,
        include_idleness=config.include_idleness,
        one_hot_history=config.one_hot_history,
        last_capture=config.last_capture,
        mean_idleness=config.mean_idleness,
        belief=config.belief,
        oracle_model=config.oracle_model,
        layout="graph" if config.policy == "gnn" else "flat",
        targets=config.targets,
        known=tuple(config.model_names),
    )


def env_params_for(
    config: TrainConfig,
    instance: Instance,
    pad_to: int | None = None,
    pad_deadlines_to: int | None = None,
) -> EnvParams:
    """The game parameters a config trains on (padded, to stack with other instances)."""
    return make_params(
        instance,
        "dr",
        capture_reward=config.capture_reward,
        failure_penalty=config.failure_penalty,
        horizon=config.horizon,
        obs=obs_config(config),
        pad_to=pad_to,
        pad_deadlines_to=pad_deadlines_to,
        models=config.model_names,
    )


def lr_schedule(config: TrainConfig) -> optax.Schedule | float:
    total = config.num_updates * config.update_epochs * config.num_minibatches
    if config.lr_schedule == "linear":
        return optax.linear_schedule(config.lr, 0.0, total)
    if config.lr_schedule == "exponential":
        return optax.exponential_decay(config.lr, total, config.lr_decay_rate)
    return config.lr


def sampling_weights(dr: DRSetting, stats: ModelStats) -> jax.Array:
    """The per-game model weights for the next rollout."""
    base = dr.base_weights
    active = base > 0
    seen = stats.seen & active
    mean_len = jnp.sum(jnp.where(seen, stats.lengths, 0.0)) / jnp.maximum(jnp.sum(seen), 1)
    lengths = jnp.where(seen, stats.lengths, jnp.where(jnp.any(seen), mean_len, 1.0))
    balanced = base / jnp.maximum(lengths, 1.0)
    mean_ret = jnp.sum(jnp.where(seen, stats.returns, 0.0)) / jnp.maximum(jnp.sum(seen), 1)
    rel = jnp.where(seen, stats.returns, mean_ret) / (jnp.abs(mean_ret) + 1e-3)
    tilt = jnp.where(
        active, jnp.exp(-dr.temperature * (rel - jnp.min(jnp.where(active, rel, jnp.inf)))), 0.0
    )
    adaptive = balanced * tilt
    w = jnp.stack([base, balanced, adaptive, balanced * regret_tilt(dr, stats)])[dr.mode]
    w = w / jnp.sum(w)
    mixed = (1.0 - dr.floor) * w + dr.floor * base
    return jnp.where(dr.mode == DR_MODES["uniform"], base, mixed)


def regret_tilt(dr: DRSetting, stats: ModelStats) -> jax.Array:
    """``exp(-T (n_m - min n))`` over the active models, ``n_m`` = return / reference.

    The reference is ``dr.reference`` where given (> 0), else the best moving-average
    return seen against that model so far. Models not yet seen count as normalized 0.
    """
    active = dr.base_weights > 0
    ref = jnp.where(dr.reference > 0, dr.reference, stats.best)
    norm = jnp.where(stats.seen & (ref > 0), stats.returns / jnp.maximum(ref, 1e-6), 0.0)
    lowest = jnp.min(jnp.where(active, norm, jnp.inf))
    return jnp.where(active, jnp.exp(-dr.temperature * (norm - lowest)), 0.0)


def sample_action(key: jax.Array, logits: jax.Array) -> tuple[jax.Array, jax.Array]:
    """An action drawn from each row of ``logits``, and its log-probability."""
    action = jax.random.categorical(key, logits)
    logp = jnp.take_along_axis(jax.nn.log_softmax(logits), action[:, None], 1)[:, 0]
    return action, logp


def moving_average(old: jax.Array, new: jax.Array, seen: jax.Array, got: jax.Array) -> jax.Array:
    """The exponential moving average (weight ``EMA``) of statistics that got a new value
    (``got``); the first value seen is taken as it is."""
    return jnp.where(got, jnp.where(seen, (1 - EMA) * old + EMA * new, new), old)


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
) -> tuple[TrainState, jax.Array, dict[str, jax.Array]]:
    """``config.update_epochs`` passes over ``batch`` in ``config.num_minibatches`` shuffled
    minibatches: ``(train state, rng, losses)``. The samples lie along ``axis`` of every
    leaf: 0 for flat samples, 1 for a recurrent policy's ``(T, envs, ...)`` sequences, whose
    minibatches are whole sequences of some of the envs. Each minibatch's gradient is
    accumulated over ``chunks`` parts (:func:`accumulated`)."""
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
            return ts.apply_gradients(grads=grads), aux

        ts, aux = jax.lax.scan(minibatch, ts, mbs)
        return (ts, rng), aux

    (ts, rng), losses = jax.lax.scan(epoch, (ts, rng), None, config.update_epochs)
    return ts, rng, losses


def _segment_mean(x: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean of ``x`` over ``mask`` (True entries) for each of the A masks ``(A, ...)``."""
    n = jnp.sum(mask, axis=tuple(range(1, mask.ndim)))
    s = jnp.sum(jnp.where(mask, x[None], 0.0), axis=tuple(range(1, mask.ndim)))
    return s / jnp.maximum(n, 1), n


def make_learner(
    config: TrainConfig, env_params: EnvParams, teachers: Teachers | None = None
) -> tuple[
    Callable[[jax.Array, DRSetting], Learner], Callable[[Learner, DRSetting], tuple[Learner, dict]]
]:
    """``(init(rng, dr), update(learner, dr))``: pure, jittable and vmappable.

    With ``teachers``, the loss adds the distillation term of
    :mod:`patrolrl.training.distill`.
    """
    config.validate()
    n_envs, n_steps = config.num_envs, config.num_steps
    chunks = gradient_chunks(config, env_params.num_vertices)
    games = Games(env_params)
    if games.multi and teachers is not None:
        raise PatrolError("distillation trains on one instance, not a set of instances")
    num_models = env_params.attacker_weights.shape[-1]
    net = policy_network(config, games.template.num_vertices)
    recurrent = config.policy == "gru"
    mem_size = config.memory_size if recurrent else 1
    tx = optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm),
        optax.adam(lr_schedule(config), eps=1e-5),
    )
    action_mask = games.action_mask

    normalizer = obs_normalizer(config)
    normalize = normalizer.normalize

    def init(rng: jax.Array, dr: DRSetting) -> Learner:
        rng, k_net, k_env = jax.random.split(rng, 3)
        obs_dim = games.template.observation_size
        if recurrent:
            net_params = net.init(
                k_net, jnp.zeros(mem_size), jnp.zeros((obs_dim,)), jnp.asarray(True), action_mask
            )
        else:
            net_params = net.init(k_net, jnp.zeros((obs_dim,)), action_mask)
        ts = TrainState.create(apply_fn=net.apply, params=net_params, tx=tx)
        weights = dr.base_weights
        obs, env_state, instance = games.reset(k_env, n_envs, weights)
        zeros = jnp.zeros(num_models)
        return Learner(
            train_state=ts,
            # A graph network's statistics have one entry per feature (or, unused, one in
            # all): its policy has no array whose shape depends on the instance.
            obs_stats=normalizer.create(obs_dim),
            reward_scaler=RewardScaler.create(n_envs),
            env_state=env_state,
            obs=obs,
            ep_return=jnp.zeros(n_envs),
            model_stats=ModelStats(zeros, zeros, jnp.zeros(num_models, bool), zeros),
            weights=weights,
            rng=rng,
            updates=jnp.zeros((), jnp.int32),
            env_steps=jnp.zeros((), jnp.int32),
            memory=jnp.zeros((n_envs, mem_size)),
            start=jnp.ones(n_envs, bool),
            instance=instance,
        )

    def update(learner: Learner, dr: DRSetting) -> tuple[Learner, dict[str, jax.Array]]:
        ts = learner.train_state
        params_env = env_params.replace(attacker_weights=learner.weights)
        obs_stats = learner.obs_stats

        # ---------------------------------------------------------- rollout
        def env_step(carry, _):
            env_state, obs, rng, ep_ret, memory, start, instance = carry
            rng, k_act, k_env = jax.random.split(rng, 3)
            if recurrent:
                memory, logits, value = net.apply(
                    ts.params, memory, normalize(obs_stats, obs), start, action_mask
                )
            else:
                logits, value = net.apply(ts.params, normalize(obs_stats, obs), action_mask)
            action, logp = sample_action(k_act, logits)
            attacker = env_state.attacker
            if teachers is not None:
                t_logp, has = teacher_log_probs(teachers, env_state, params_env)
                d_w = distill_weight(config.distill_when, env_state, has, params_env)
            else:
                t_logp, d_w = jnp.zeros((n_envs, 1)), jnp.zeros(n_envs)
            next_obs, env_state, instance, reward, term, trunc, info = games.step(
                k_env, env_state, instance, action, learner.weights
            )
            done = term | trunc
            ep_ret = ep_ret + reward
            out = {
                "obs": obs,
                "action": action,
                "logp": logp,
                "value": value,
                "reward": reward,
                "terminated": term,
                "done": done,
                "final_obs": info["final_obs"],
                "attacker": attacker,
                "ep_return": ep_ret,
                "ep_length": info["length"],
                "ep_captures": info["captures"],
                "teacher_logp": t_logp,
                "distill_w": d_w,
                "start": start,
            }
            if recurrent:
                # The value of the final observation of a truncated game, to bootstrap it (other
                # steps bootstrap from the next step's value; a termination needs none). Only the
                # steps where some game was truncated pay for the extra pass.
                out["final_value"] = jax.lax.cond(
                    jnp.any(trunc),
                    lambda: net.apply(
                        ts.params,
                        memory,
                        normalize(obs_stats, info["final_obs"]),
                        jnp.zeros(n_envs, bool),
                        action_mask,
                    )[2],
                    lambda: jnp.zeros(n_envs),
                )
            carry = (env_state, next_obs, rng, jnp.where(done, 0.0, ep_ret), memory, done, instance)
            return carry, out

        carry = (
            learner.env_state,
            learner.obs,
            learner.rng,
            learner.ep_return,
            learner.memory,
            learner.start,
            learner.instance,
        )
        (env_state, last_obs, rng, ep_ret, memory, start, instance), traj = jax.lax.scan(
            env_step, carry, None, n_steps
        )

        # ---------------------------------------------------------- advantages
        obs_n = normalize(obs_stats, traj["obs"])
        if recurrent:
            _, _, last_value = net.apply(
                ts.params, memory, normalize(obs_stats, last_obs), start, action_mask
            )
            following = jnp.concatenate([traj["value"][1:], last_value[None]])
            next_values = jnp.where(traj["done"], traj["final_value"], following)
        else:
            _, next_values = net.apply(
                ts.params, normalize(obs_stats, traj["final_obs"]), action_mask
            )
        if config.normalize_reward:
            rewards = learner.reward_scaler.scale(traj["reward"])
            scaler = learner.reward_scaler.update(traj["reward"], traj["done"], config.gamma)
        else:
            rewards, scaler = traj["reward"], learner.reward_scaler
        adv, targets = compute_gae(
            rewards,
            traj["value"],
            next_values,
            traj["terminated"],
            traj["done"],
            config.gamma,
            config.gae_lambda,
        )
        model_masks = traj["attacker"][None] == jnp.arange(num_models)[:, None, None]
        adv_mean, _ = _segment_mean(adv, model_masks)
        adv_sq, _ = _segment_mean(adv**2, model_masks)
        adv_std = jnp.sqrt(jnp.maximum(adv_sq - adv_mean**2, 0.0))
        per_model = (adv - adv_mean[traj["attacker"]]) / (adv_std[traj["attacker"]] + 1e-8)
        global_norm = (adv - adv.mean()) / (adv.std() + 1e-8)
        adv = jnp.where(dr.per_model_advantages, per_model, global_norm)

        # ---------------------------------------------------------- update epochs
        batch = {
            "obs": obs_n,
            "action": traj["action"],
            "logp": traj["logp"],
            "value": traj["value"],
            "adv": adv,
            "target": targets,
            "teacher_logp": traj["teacher_logp"],
            "distill_w": traj["distill_w"],
        }
        flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731  (T, N, ...) -> (T N, ...)
        if recurrent:  # minibatches of whole sequences: games (envs) are the samples
            batch.update(start=traj["start"], memory0=learner.memory[None])
        else:
            batch = {k: flat(v) for k, v in batch.items()}

        def loss_fn(params, mb):
            if recurrent:
                _, logits, value = unroll(
                    net, params, mb["memory0"][0], mb["obs"], mb["start"], action_mask
                )
                logits, value = flat(logits), flat(value)
                mb = {k: flat(v) for k, v in mb.items() if k != "memory0"}
            else:
                logits, value = net.apply(params, mb["obs"], action_mask)
            total, logp_all, aux = ppo_objective(logits, value, mb, config)
            if teachers is not None:
                distill = jnp.mean(mb["distill_w"] * kl_to_teacher(mb["teacher_logp"], logp_all))
                total = total + config.distill_coef * distill
            else:
                distill = jnp.zeros(())
            aux.update(loss=total, distill_loss=distill, distill_share=jnp.mean(mb["distill_w"]))
            return total, aux

        ts, rng, losses = run_epochs(ts, batch, loss_fn, rng, config, 1 if recurrent else 0, chunks)

        # ---------------------------------------------------------- statistics
        finished = traj["done"][None] & model_masks
        m_ret, m_eps = _segment_mean(traj["ep_return"], finished)
        m_len, _ = _segment_mean(traj["ep_length"].astype(jnp.float32), finished)
        m_cap, _ = _segment_mean(traj["ep_captures"].astype(jnp.float32), finished)
        m_first, _ = _segment_mean((traj["ep_captures"] > 0).astype(jnp.float32), finished)
        share = jnp.mean(model_masks, axis=(1, 2))
        got = m_eps > 0
        old = learner.model_stats
        returns = moving_average(old.returns, m_ret, old.seen, got)
        stats = ModelStats(
            returns=returns,
            lengths=moving_average(old.lengths, m_len, old.seen, got),
            seen=old.seen | got,
            best=jnp.where(got, jnp.maximum(old.best, returns), old.best),
        )
        n_done = jnp.sum(traj["done"])
        new_obs_stats = normalizer.update(obs_stats, traj["obs"])
        new = Learner(
            train_state=ts,
            obs_stats=new_obs_stats,
            reward_scaler=scaler,
            env_state=env_state,
            obs=last_obs,
            ep_return=ep_ret,
            model_stats=stats,
            weights=sampling_weights(dr, stats),
            rng=rng,
            updates=learner.updates + 1,
            env_steps=learner.env_steps + config.batch_size,
            memory=memory,
            start=start,
            instance=instance,
        )
        metrics = {k: v.mean() for k, v in losses.items()}
        metrics.update(
            env_steps=new.env_steps,
            episodes=n_done,
            mean_return=jnp.sum(jnp.where(traj["done"], traj["ep_return"], 0.0))
            / jnp.maximum(n_done, 1),
            model_return=m_ret,
            model_captures=m_cap,
            model_first_catch=m_first,
            model_length=m_len,
            model_episodes=m_eps,
            model_step_share=share,
            model_weight=learner.weights,
        )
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


def graph_features(config: TrainConfig) -> int:
    """The graph network's features per vertex under the config's observation blocks."""
    return len(graph_feature_names(obs_config(config), config.model_names))


def obs_normalizer(config: TrainConfig) -> ObsNormalizer:
    """How the config's learner normalizes its observations (and how its policy plays)."""
    if not config.normalizes_obs:
        return ObsNormalizer("none", clip=config.obs_clip)
    if config.policy == "gnn":
        return ObsNormalizer("graph", graph_features(config), config.obs_clip)
    return ObsNormalizer("flat", clip=config.obs_clip)


def policy_network(config: TrainConfig, num_vertices: int) -> Any:
    """The config's network (``config.policy``): the MLP actor-critic, the GRU one, or the
    graph network (which plays any number of vertices)."""
    if config.policy == "gnn":
        return GraphActorCritic(
            graph_features(config),
            config.gnn_width,
            config.gnn_layers,
            config.gnn_ego,
        )
    if config.policy == "gru":
        return GRUActorCritic(
            num_vertices, tuple(config.hidden), config.activation, config.memory_size
        )
    return ActorCritic(num_vertices, tuple(config.hidden), config.activation)


def policy_logits(config: TrainConfig, env_params: EnvParams):
    """``logits(net_params, obs_stats, obs)`` of a trained MLP or graph network, for playing
    (a recurrent one plays through :func:`recurrent_logits`)."""
    net = policy_network(config, env_params.num_vertices)
    normalize = obs_normalizer(config).normalize

    def logits(net_params: Any, obs_stats: RunningStats, obs: jax.Array) -> jax.Array:
        x = normalize(obs_stats, obs)
        return net.apply(net_params, x, env_params.vertex_mask)[0]

    return logits


def recurrent_logits(config: TrainConfig, env_params: EnvParams):
    """``logits(net_params, obs_stats, memory, obs, start) -> (memory, logits)`` of a trained
    GRU network, one step: the memory is reset where ``start``."""
    net = policy_network(config, env_params.num_vertices)
    normalize = obs_normalizer(config).normalize

    def logits(net_params: Any, obs_stats: RunningStats, memory, obs, start):
        x = normalize(obs_stats, obs)
        memory, out, _ = net.apply(net_params, memory, x, start, env_params.vertex_mask)
        return memory, out

    return logits


def stack_settings(settings: list[DRSetting]) -> DRSetting:
    """Settings stacked along a new leading axis, for ``vmap`` over runs."""
    return stack_params(settings)  # any pytrees of equal shapes stack alike
