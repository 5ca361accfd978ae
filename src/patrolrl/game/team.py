"""The team game, SPEC section 7: ``N`` patrollers on one graph, one decision per transition.

:class:`TeamState` is the one-patroller :class:`~patrolrl.game.types.EnvState` plus each
patroller's vertex (``positions``, the vertex it last reached), destination, departure and
arrival times, the deciding patroller and how many have chosen at ``t = 0``. The inherited
``pos`` is the decider's vertex, so whatever reads a one-patroller state (``t``, ``last``,
``pos``) reads the decider's view of the team's.

A transition is the decider's choice (its move time, from the step's ``neighbour`` and
``stay`` draws); then, once every patroller has chosen at ``t = 0``, time moves to the next
arrival (ties to the lowest index) and :func:`~patrolrl.game.dynamics.arrive` plays SPEC
section 2's steps 2-5 for the arriving patroller, with every patroller's vertex occupied. With
``N = 1`` this is the one-patroller game draw for draw (tested). The game is reached through
:mod:`patrolrl.game.env`, which dispatches here when ``params.patrollers > 1``.

The team's observation (the implementation's, SPEC section 7) is the decider's view, the same
length for any ``N``: ``[t]`` followed by five per-vertex blocks, zero on padding vertices:
``idle``; the decider's vertex (one-hot); how many teammates are at each vertex; how many are
heading to it; and the time until the first teammate heading to it arrives (0 if none). The
optional blocks of the layout (last capture, mean idleness, the belief) follow it, as they
follow the paper's state (:func:`patrolrl.game.env.observation`); the belief filter reads
the team's arrivals as it reads one patroller's, with every patroller's vertex occupied.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from patrolrl.game.dynamics import arrive, move_time
from patrolrl.game.indices import index_from_uniform, occupied_by, playing
from patrolrl.game.types import EnvParams, EnvState, ResetDraws, StepDraws


@struct.dataclass
class TeamState(EnvState):
    """A team game's state: :class:`~patrolrl.game.types.EnvState` (``pos`` the decider's
    vertex) and per patroller ``(N,)``: ``positions`` (the vertex it last reached), ``dest``,
    ``depart`` and ``arrive``; ``decider`` (who chooses next) and ``chosen`` (how many have
    chosen at ``t = 0``; ``N`` once all have)."""

    positions: Any = None
    dest: Any = None
    depart: Any = None
    arrive: Any = None
    decider: Any = None
    chosen: Any = None


def team_count(params: EnvParams) -> Any:
    """How many patrollers play: N, or a padded team's ``team_size`` (traced)."""
    return params.patrollers if params.team_size is None else params.team_size


def team_draws(key: jax.Array, patrollers: int) -> jax.Array:
    """The ``N - 1`` uniforms for the other patrollers' start vertices, from ``key`` folded
    (so patroller 0 starts where the one-patroller game would)."""
    return jax.random.uniform(jax.random.fold_in(key, 2), (patrollers - 1,))


def start_vertices(draws: ResetDraws, params: EnvParams) -> jax.Array:
    """``(N,)`` start vertices (SPEC section 7): patroller 0 at ``floor(u * K)``, as in the
    one-patroller game, and each next one at the ``floor(u * r)``-th of the ``r`` real vertices
    still free (in index order): without replacement. With replacement (``floor(u * K)``
    each) when ``N > K``."""
    num_real = jnp.sum(params.vertex_mask).astype(jnp.int32)
    first = index_from_uniform(draws.pos, num_real)
    others = jnp.full(params.patrollers - 1, 0.5) if draws.others is None else draws.others
    replace = team_count(params) > num_real
    free = params.vertex_mask.at[first].set(False)
    chosen = [first]
    for i in range(params.patrollers - 1):
        u = others[i]
        nth = index_from_uniform(u, jnp.maximum(num_real - 1 - i, 1))
        picked = jnp.argmax(jnp.cumsum(free) > nth).astype(jnp.int32)
        vertex = jnp.where(replace, index_from_uniform(u, num_real), picked)
        free = free.at[vertex].set(False)
        chosen.append(vertex)
    return jnp.stack(chosen)


def team_reset(state: EnvState, draws: ResetDraws, params: EnvParams) -> TeamState:
    """The team's state at reset, from the one-patroller state ``state`` on the same draws
    (time, idleness, deadline and attacker): every patroller at its start vertex, patroller 0
    to choose first."""
    n = params.patrollers
    positions = start_vertices(draws, params)
    zeros = jnp.zeros(n, state.t.dtype)
    never = jnp.where(playing(params), zeros, jnp.inf)  # a padded team's others never arrive
    fields = {f: getattr(state, f) for f in EnvState.__dataclass_fields__}
    fields.update(pos=positions[0], history=jnp.full_like(state.history, positions[0]))
    return TeamState(
        **fields,
        positions=positions,
        dest=positions,
        depart=zeros,
        arrive=never,
        decider=jnp.zeros((), jnp.int32),
        chosen=jnp.zeros((), jnp.int32),
    )


def team_transition(
    state: TeamState, action: jax.Array, draws: StepDraws, params: EnvParams
) -> tuple[TeamState, jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
    """One decision of SPEC section 7: ``(state, reward, terminated, truncated, info)``."""
    j = jnp.asarray(action, jnp.int32)
    k = state.decider
    # 1. The decider departs now.
    dt = move_time(state.positions[k], j, draws, params)
    dest = state.dest.at[k].set(j)
    depart = state.depart.at[k].set(state.t)
    arrival = state.arrive.at[k].set(state.t + dt)
    count = team_count(params)
    chosen = jnp.minimum(state.chosen + 1, count)
    # 2. While some patroller has not chosen at t = 0, the lowest such index decides next.
    waiting = chosen < count
    chose = state.replace(
        dest=dest,
        depart=depart,
        arrive=arrival,
        chosen=chosen,
        decider=chosen,
        pos=state.positions[jnp.minimum(chosen, count - 1)],
    )
    # 3. Otherwise time moves to the next arrival (ties to the lowest index).
    nxt = jnp.argmin(arrival).astype(jnp.int32)
    to = dest[nxt]
    positions = state.positions.at[nxt].set(to)
    occupied = occupied_by(positions, params.num_vertices, playing(params))
    moved, reward, term, trunc, info = arrive(
        chose, state.positions[nxt], depart[nxt], to, arrival[nxt], draws, params, occupied
    )
    moved = moved.replace(positions=positions, decider=nxt)
    out = jax.tree.map(lambda a, b: jnp.where(waiting, a, b), chose, moved)
    zero = jnp.zeros((), bool)
    info = {key: jnp.where(waiting, jnp.zeros_like(v), v) for key, v in info.items()}
    info["length"] = out.n
    info["captures"] = out.captures
    info["attacker"] = state.attacker
    return (
        out,
        jnp.where(waiting, 0.0, reward).astype(reward.dtype),
        jnp.where(waiting, zero, term),
        jnp.where(waiting, zero, trunc),
        info,
    )


def teammates(state: TeamState, params: EnvParams) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The decider's view of the other patrollers, per vertex ``(K,)``: how many stand there,
    how many head there, and the time until the first of them heading there arrives (0 if
    none)."""
    k = params.num_vertices
    others = (jnp.arange(params.patrollers) != state.decider) & playing(params)
    at = jnp.zeros(k).at[state.positions].add(others.astype(jnp.float32))
    heading = jnp.zeros(k).at[state.dest].add(others.astype(jnp.float32))
    left = jnp.where(others, state.arrive - state.t, jnp.inf)
    soonest = jnp.full(k, jnp.inf).at[state.dest].min(left)
    return at, heading, jnp.where(jnp.isfinite(soonest), soonest, 0.0)


def team_observation(state: TeamState, params: EnvParams) -> jax.Array:
    """The decider's view (module docstring, before the optional blocks): ``1 + 5K``
    numbers, float32."""
    k = params.num_vertices
    mask = params.vertex_mask
    blocks = [state.t - state.last, jax.nn.one_hot(state.pos, k), *teammates(state, params)]
    per_vertex = [jnp.where(mask, b, 0.0).astype(jnp.float32) for b in blocks]
    return jnp.concatenate([state.t[None].astype(jnp.float32), *per_vertex])
