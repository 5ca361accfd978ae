"""The game's dynamics as pure JAX functions, in the manner of gymnax.

- :func:`make_params` (:mod:`patrolrl.game.params`, re-exported here) turns an
  :class:`~patrolrl.instances.Instance` and options into :class:`EnvParams`.
- :func:`reset` ``(key, params) -> (obs, state)`` and
  :func:`step` ``(key, state, action, params) -> (obs, state, reward, terminated, truncated, info)``
  follow SPEC section 2 literally. Both jit and vmap, over games and over params.
- :func:`transition` is the deterministic core of :func:`step`, given its random draws
  (:class:`StepDraws`); the plain-Python reference in :mod:`patrolrl.game.reference`
  replays the same draws, which is how the two are checked against each other.
- :func:`step_autoreset` resets finished games in place, for rollouts.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from patrolrl.game.attackers import view_of_state
from patrolrl.game.belief import belief_block, init_belief
from patrolrl.game.dynamics import arrive, move_time
from patrolrl.game.family import PRIOR_DRAWS, prior_theta, priority_pair
from patrolrl.game.graph_obs import graph_observation
from patrolrl.game.hidden_state import hidden_state
from patrolrl.game.indices import categorical_from_uniform, index_from_uniform
from patrolrl.game.params import (  # re-exported: the game's parameters
    AttackerSpec,
    ModelsSpec,
    attacker_weights,
    game_models,
    make_params,
    split_attackers,
    stack_params,
    with_attacker,
)
from patrolrl.game.team import team_draws, team_observation, team_reset, team_transition
from patrolrl.game.types import (
    EnvParams,
    EnvState,
    ResetDraws,
    StepDraws,
    family_draws,
)

__all__ = [
    "AttackerSpec",
    "ModelsSpec",
    "attack_pending",
    "attacker_weights",
    "game_models",
    "make_params",
    "observation",
    "reset",
    "reset_from_draws",
    "split_attackers",
    "stack_params",
    "start_attack",
    "step",
    "step_autoreset",
    "transition",
    "with_attacker",
]


# ---------------------------------------------------------------- observation
def observation(state: EnvState, params: EnvParams) -> jax.Array:
    """The patroller's observation vector (SPEC section 4; a team's, :mod:`patrolrl.game.team`,
    with the same optional blocks after it), float32; with ``critic_state``, the game's hidden
    state after it all, for the critic (:mod:`patrolrl.game.hidden_state`)."""
    cfg = params.obs
    obs = graph_observation(state, params) if cfg.layout == "graph" else _vector(state, params)
    if cfg.critic_state:
        return jnp.concatenate([obs, hidden_state(state, params)])
    return obs


def _vector(state: EnvState, params: EnvParams) -> jax.Array:
    """The flat layout's vector (:func:`observation` without the critic's block)."""
    cfg = params.obs
    k = params.num_vertices
    parts = []
    if params.patrollers > 1:  # the team's own layout (game.team), then the blocks
        parts.append(team_observation(state, params))
    else:
        if cfg.include_time:
            parts.append(state.t[None])
        if cfg.include_history:
            if cfg.one_hot_history:
                parts.append(jax.nn.one_hot(state.history, params.num_vertices).reshape(-1))
            else:
                parts.append(state.history.astype(state.t.dtype))
        if cfg.include_idleness:
            parts.append(jnp.where(params.vertex_mask, state.t - state.last, 0.0))
    if cfg.last_capture:
        count = jnp.minimum(state.captures, cfg.capture_cap).astype(state.t.dtype)
        parts.append(jnp.stack([state.t - state.t_cap, count]))
        parts.append(jax.nn.one_hot(state.v_cap, k, dtype=state.t.dtype))  # zeros for -1
    if cfg.mean_idleness:
        parts.append(jnp.where(params.vertex_mask, state.avg, 0.0))
    if cfg.belief:
        parts.extend(belief_block(state.belief, params))
    if cfg.oracle_model != "none":  # an ablation's upper bound (ObsConfig): the model itself
        shown = jnp.asarray(True) if cfg.oracle_model == "always" else state.captures > 0
        model = jax.nn.one_hot(state.attacker, params.num_models, dtype=state.t.dtype)
        parts.append(jnp.where(shown, model, 0.0))
    return jnp.concatenate(parts).astype(jnp.float32)


# ---------------------------------------------------------------- reset
def reset_from_draws(draws: ResetDraws, params: EnvParams) -> EnvState:
    """The state at reset, given its random draws."""
    k = params.num_vertices
    fdt = params.dist.dtype
    num_real = jnp.sum(params.vertex_mask).astype(jnp.int32)
    pos = index_from_uniform(draws.pos, num_real)
    first = params.deadlines[index_from_uniform(draws.deadline, params.num_deadlines)]
    state = EnvState(
        t=jnp.zeros((), fdt),
        pos=pos,
        last=jnp.zeros(k, fdt),
        avg=jnp.zeros(k, fdt),
        n=jnp.zeros((), jnp.int32),
        deadline=first,
        target=jnp.full((), -1, jnp.int32),
        end=jnp.full((), jnp.inf, fdt),
        attacker=categorical_from_uniform(draws.attacker, params.attacker_weights),
        history=jnp.full(params.history_length, pos, jnp.int32),
        captures=jnp.zeros((), jnp.int32),
        t_cap=jnp.zeros((), fdt),
        v_cap=jnp.full((), -1, jnp.int32),
        # The start vertex's draw leaves a fraction that is uniform and independent of the
        # vertex: the game's coin costs no extra draw, so every random stream stays as it was.
        coin=jnp.mod(draws.pos * num_real, 1.0).astype(fdt),
        theta=_reset_theta(draws, params),
    )
    if params.patrollers > 1:
        state = team_reset(state, draws, params)
    if not params.obs.belief:
        return state
    return state.replace(belief=init_belief(params, view_of_state(state, params)))


def _reset_theta(draws: ResetDraws, params: EnvParams) -> jax.Array | None:
    """The game's member of the scoring family, drawn from its prior (SPEC section 3), when
    the game's models include the family under its prior, followed by an intruder's pair of
    fixed priorities (``game.family.PRIORITY``) when they include those."""
    if not params.models.draws_members:
        return None
    fdt = params.dist.dtype
    u = jnp.asarray(draws.family if draws.family is not None else jnp.full(PRIOR_DRAWS, 0.5), fdt)
    theta = prior_theta(u)
    if params.models.draws_priorities:
        pair = priority_pair(u, jnp.sum(params.vertex_mask), params.priority_weights)
        theta = jnp.concatenate([theta, pair])
    return theta


def reset(key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
    """Start a game: ``(obs, state)``."""
    draws = ResetDraws.sample(key)
    if params.patrollers > 1:
        draws = draws.replace(others=team_draws(key, params.patrollers))
    state = reset_from_draws(draws, params)
    return observation(state, params), state


# ---------------------------------------------------------------- step
def transition(
    state: EnvState, action: jax.Array, draws: StepDraws, params: EnvParams
) -> tuple[EnvState, jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
    """One transition on ``action`` given its draws: ``(state, reward, term, trunc, info)``.
    A team game (``params.patrollers > 1``) plays SPEC section 7's transition."""
    if params.patrollers > 1:
        return team_transition(state, action, draws, params)
    j = jnp.asarray(action, jnp.int32)
    # 1. Move; then the arrival and what follows it (steps 2-5).
    t = state.t + move_time(state.pos, j, draws, params)
    return arrive(state, state.pos, state.t, j, t, draws, params)


def attack_pending(state: EnvState) -> jax.Array:
    """Whether the attacker is asked now: no attack under way and ``t >= deadline``."""
    return (state.target < 0) & (state.t >= state.deadline)


def start_attack(state: EnvState, target: jax.Array, params: EnvParams) -> EnvState:
    """Start an attack on ``target`` now, as step 4 of a transition does: what a driver
    calls for a learned attacker that decides outside the game (see ``EnvParams``)."""
    target = jnp.asarray(target, jnp.int32)
    return state.replace(target=target, end=state.t + params.attack_times[target])


def step(
    key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams
) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
    """One transition: ``(obs, state, reward, terminated, truncated, info)``."""
    new_state, reward, terminated, truncated, info = transition(
        state, action, StepDraws.sample(key), params
    )
    return observation(new_state, params), new_state, reward, terminated, truncated, info


def step_autoreset(
    key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams
) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
    """:func:`step`, then a fresh game where this one ended.

    The returned obs and state belong to the new game where one ended; the last
    observation of the ended game is ``info["final_obs"]`` (to bootstrap on truncation).
    """
    u = jax.random.uniform(key, (7,))  # one draw for both the step and the reset
    new_state, reward, terminated, truncated, info = transition(
        state, action, StepDraws(u[0], u[1], u[2], u[3]), params
    )
    obs = observation(new_state, params)
    done = terminated | truncated
    member = family_draws(key) if params.models.draws_members else None
    others = team_draws(key, params.patrollers) if params.patrollers > 1 else None
    reset_state = reset_from_draws(ResetDraws(u[4], u[5], u[6], member, others), params)
    reset_obs = observation(reset_state, params)
    info = dict(info, final_obs=obs)
    state_out = jax.tree.map(lambda r, s: jnp.where(done, r, s), reset_state, new_state)
    obs_out = jnp.where(done, reset_obs, obs)
    return obs_out, state_out, reward, terminated, truncated, info
