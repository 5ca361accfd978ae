"""The patroller learner's rollouts, in PureJaxRL's manner: a feed-forward policy's
(:class:`FeedForward`, as its ``ppo.py``) and a recurrent one's (:class:`Recurrent`, as its
``ppo_rnn.py``).

Each kind gives its network's initialization, its rollout of ``T`` steps of every game (the
trajectory, and the value each step bootstraps from), the layout of its minibatches and the
forward pass of its update epochs. Both play the games through :func:`game_step`, which also
gives each step's distillation targets. Time-limit truncation is bootstrapped with the
critic's value of the game's final observation; only termination (an attack that succeeded)
cuts the return.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from patrolrl.game import dynamics
from patrolrl.game.family import PRIORITY, THETA_SIZE
from patrolrl.game.graph_obs import mean_distance
from patrolrl.game.types import EnvParams, EnvState
from patrolrl.training.distill import Teachers, distill_weight, teacher_log_probs
from patrolrl.training.games import Games
from patrolrl.training.networks import unroll

Batch = dict[str, jax.Array]


class Segment(NamedTuple):
    """What a rollout carries from step to step: the learner's fields of these names."""

    env_state: EnvState
    obs: jax.Array
    rng: jax.Array
    ep_return: jax.Array
    memory: jax.Array  # (num_envs, M): a recurrent policy's memory (M = 1, unused, for an MLP)
    start: jax.Array  # (num_envs,): the next step is the first of its game
    instance: jax.Array

    @classmethod
    def of(cls, learner: Any) -> Segment:
        return cls(*(getattr(learner, f) for f in cls._fields))


# step(key, state, instance, action) -> (next obs, state, instance, what the update keeps)
Step = Callable[[jax.Array, EnvState, jax.Array, jax.Array], tuple[Any, EnvState, Any, Batch]]


def sample_action(key: jax.Array, logits: jax.Array) -> tuple[jax.Array, jax.Array]:
    """An action drawn from each row of ``logits``, and its log-probability."""
    action = jax.random.categorical(key, logits)
    logp = jnp.take_along_axis(jax.nn.log_softmax(logits), action[:, None], 1)[:, 0]
    return action, logp


def favourite_of(state: EnvState, params: EnvParams) -> jax.Array:
    """Each game's favourite vertex where it faces an intruder of fixed priorities
    (``priority``, its pair after the family's member in ``theta``), else -1."""
    models = params.models
    if models is None or not models.draws_priorities:
        return jnp.full(state.attacker.shape, -1, jnp.int32)
    is_priority = state.attacker == models.index(PRIORITY)
    return jnp.where(is_priority, state.theta[..., THETA_SIZE].astype(jnp.int32), -1)


def paying_model(config: Any) -> int:
    """The index of the model whose games alone pay the idleness costs (a ``TrainConfig``'s
    ``idleness_games``), or -1: every game pays them."""
    games = config.idleness_games
    return -1 if games == "all" else config.model_names.index(games)


def game_step(
    games: Games,
    weights: jax.Array,
    env_params: EnvParams,
    teachers: Teachers | None,
    distill_when: str,
    reward_signal: str = "sampled",
    idleness_cost: float = 0.0,
    idleness_limit: float = 0.0,
    overdue_cost: float = 0.0,
    paying_model: int = -1,
    overdue_time: bool = False,
) -> Step:
    """One step of every game (the attacker models drawn by ``weights`` where a game starts
    afresh), and what the update keeps of it: the learner's reward (``reward_signal``: the
    sampled one, or the belief's expected capture), the sampled one (``score``), how the game
    ended, its final observation, its model (and favourite, :func:`favourite_of`) and running
    length and captures (the learner's reward less ``idleness_cost`` times the transition's
    idleness integral, and ``overdue_cost`` times the integral of each vertex's idleness
    beyond ``idleness_limit`` (``dynamics.overdue_area``), both in units of ``m^2``, where they
    are on (with ``overdue_time``, the time beyond the limit, ``dynamics.overdue_time``, in units
    of ``m``), in every game or, with ``paying_model >= 0``, in that model's games only); and,
    with ``teachers``, the
    log-probabilities of the teacher of each game's model and the weight of its term."""

    def step(key: jax.Array, state: EnvState, instance: jax.Array, action: jax.Array):
        n = action.shape[0]
        attacker = state.attacker
        favourite = favourite_of(state, env_params)
        if teachers is not None:
            t_logp, has = teacher_log_probs(teachers, state, env_params)
            d_w = distill_weight(distill_when, state, has, env_params)
        else:
            t_logp, d_w = jnp.zeros((n, 1)), jnp.zeros(n)
        next_obs, state, instance, reward, term, trunc, info = games.step(
            key, state, instance, action, weights
        )
        paid, cost = reward, jnp.zeros_like(reward)
        if reward_signal == "expected":  # the failure penalty stays as it happened
            paid = reward - jnp.where(info["captured"], env_params.capture_reward, 0.0)
            paid = paid + env_params.capture_reward * info["capture_odds"]
        if idleness_cost:  # one instance (TrainConfig.validate): its m
            cost = cost + idleness_cost * info["idle_area"] / mean_distance(env_params) ** 2
        if idleness_limit and overdue_cost:  # one instance too
            measure = dynamics.overdue_time if overdue_time else dynamics.overdue_area
            power = 1 if overdue_time else 2  # the time overdue in units of m, its area of m^2
            over = measure(
                info["idle_start"], info["elapsed"], idleness_limit, env_params.vertex_mask
            )
            cost = cost + overdue_cost * over / mean_distance(env_params) ** power
        paying = attacker == paying_model if paying_model >= 0 else True
        paid = paid - jnp.where(paying, cost, 0.0)
        out = {
            "reward": paid,
            "score": reward,
            "terminated": term,
            "truncated": trunc,
            "done": term | trunc,
            "final_obs": info["final_obs"],
            "attacker": attacker,
            "favourite": favourite,
            "ep_length": info["length"],
            "ep_captures": info["captures"],
            "teacher_logp": t_logp,
            "distill_w": d_w,
        }
        return next_obs, state, instance, out

    return step


def flatten_steps(x: jax.Array) -> jax.Array:
    """``(T, N, ...) -> (T N, ...)``."""
    return x.reshape((-1,) + x.shape[2:])


def _recorded(seg: Segment, out: Batch, action, logp, value) -> tuple[jax.Array, Batch]:
    """The games' running returns after a step, and the step's record."""
    ep_return = seg.ep_return + out["score"]
    out.update(
        obs=seg.obs, action=action, logp=logp, value=value, ep_return=ep_return, start=seg.start
    )
    return jnp.where(out["done"], 0.0, ep_return), out


@dataclass(frozen=True)
class FeedForward:
    """A feed-forward policy (the MLP, the graph network): ``net.apply(params, obs, mask) ->
    (logits, value)``. Its minibatches are of single steps."""

    net: Any
    normalize: Callable[[Any, jax.Array], jax.Array]  # (obs_stats, obs) -> network input
    mask: jax.Array  # the actions the network may pick
    axis: int = 0  # the samples' axis in a batch

    def init(self, key: jax.Array, obs_dim: int, memory_size: int) -> Any:
        return self.net.init(key, jnp.zeros((obs_dim,)), self.mask)

    def rollout(
        self, params: Any, obs_stats: Any, step: Step, seg: Segment, num_steps: int
    ) -> tuple[Segment, Batch, jax.Array]:
        """``num_steps`` steps of every game: ``(carry, trajectory (T, N, ...), the value
        each step bootstraps from)``."""

        def env_step(seg: Segment, _):
            rng, k_act, k_env = jax.random.split(seg.rng, 3)
            logits, value = self.net.apply(params, self.normalize(obs_stats, seg.obs), self.mask)
            action, logp = sample_action(k_act, logits)
            obs, state, instance, out = step(k_env, seg.env_state, seg.instance, action)
            ep_return, out = _recorded(seg, out, action, logp, value)
            return Segment(state, obs, rng, ep_return, seg.memory, out["done"], instance), out

        seg, traj = jax.lax.scan(env_step, seg, None, num_steps)
        # Each step's next observation, or a game's final one where it ended: its value.
        _, next_values = self.net.apply(
            params, self.normalize(obs_stats, traj["final_obs"]), self.mask
        )
        return seg, traj, next_values

    def batch(self, batch: Batch, traj: Batch, memory: jax.Array) -> Batch:
        """The update's samples: every step of every game."""
        return {k: flatten_steps(v) for k, v in batch.items()}

    def outputs(self, params: Any, mb: Batch) -> tuple[jax.Array, jax.Array, Batch]:
        """``(logits, values, samples)`` of a minibatch."""
        logits, value = self.net.apply(params, mb["obs"], self.mask)
        return logits, value, mb


@dataclass(frozen=True)
class Recurrent:
    """A recurrent policy (the GRU): ``net.apply(params, memory, obs, start, mask) ->
    (memory, logits, value)``, its memory reset at each game's start. Its minibatches are
    whole sequences of some of the games, replayed from the memory they began with."""

    net: Any
    normalize: Callable[[Any, jax.Array], jax.Array]
    mask: jax.Array
    axis: int = 1  # batches are (T, N, ...): the games are the samples

    def init(self, key: jax.Array, obs_dim: int, memory_size: int) -> Any:
        zeros = jnp.zeros((obs_dim,))
        return self.net.init(key, jnp.zeros(memory_size), zeros, jnp.asarray(True), self.mask)

    def rollout(
        self, params: Any, obs_stats: Any, step: Step, seg: Segment, num_steps: int
    ) -> tuple[Segment, Batch, jax.Array]:
        """As :meth:`FeedForward.rollout`, carrying the memory."""

        def env_step(seg: Segment, _):
            rng, k_act, k_env = jax.random.split(seg.rng, 3)
            x = self.normalize(obs_stats, seg.obs)
            memory, logits, value = self.net.apply(params, seg.memory, x, seg.start, self.mask)
            action, logp = sample_action(k_act, logits)
            obs, state, instance, out = step(k_env, seg.env_state, seg.instance, action)
            ep_return, out = _recorded(seg, out, action, logp, value)
            # The value of the final observation of a truncated game, to bootstrap it (other
            # steps bootstrap from the next step's value; a termination needs none). Only the
            # steps where some game was truncated pay for the extra pass.
            n = action.shape[0]
            out["final_value"] = jax.lax.cond(
                jnp.any(out["truncated"]),
                lambda: self.net.apply(
                    params,
                    memory,
                    self.normalize(obs_stats, out["final_obs"]),
                    jnp.zeros(n, bool),
                    self.mask,
                )[2],
                lambda: jnp.zeros(n),
            )
            return Segment(state, obs, rng, ep_return, memory, out["done"], instance), out

        seg, traj = jax.lax.scan(env_step, seg, None, num_steps)
        x = self.normalize(obs_stats, seg.obs)
        _, _, last_value = self.net.apply(params, seg.memory, x, seg.start, self.mask)
        following = jnp.concatenate([traj["value"][1:], last_value[None]])
        return seg, traj, jnp.where(traj["done"], traj["final_value"], following)

    def batch(self, batch: Batch, traj: Batch, memory: jax.Array) -> Batch:
        """The update's samples: each game's sequence, its starts, and the memory it began
        with (``memory``, of the rollout's first step)."""
        return {**batch, "start": traj["start"], "memory0": memory[None]}

    def outputs(self, params: Any, mb: Batch) -> tuple[jax.Array, jax.Array, Batch]:
        _, logits, value = unroll(
            self.net, params, mb["memory0"][0], mb["obs"], mb["start"], self.mask
        )
        rest = {k: flatten_steps(v) for k, v in mb.items() if k != "memory0"}
        return flatten_steps(logits), flatten_steps(value), rest
