"""Team baselines (SPEC section 7): the MI-P team, HCR and Cyclic.

Each is a patroller like any other, ``act(key, obs, state, params) -> action`` for the
deciding patroller, and reads the game state: a team's
(:class:`~patrolrl.game.team.TeamState`) or, with one patroller, the one-patroller game's.

- **MI-P team** (:func:`mip_team`): the vertex of largest idleness that is neither occupied
  nor a teammate's destination (any vertex but its own if none is left); ties uniformly at
  random. With one patroller it is MI-P exactly (SPEC section 5), action for action.
- **HCR** (:func:`hcr_team`, heuristic conscientious reactive, as in patrolling_sim): the
  same candidates, scored by ``idle[i] / d[pos][i]``.
- **Cyclic** (:func:`cyclic_spec`): one closed tour of every vertex, the shortest
  (:func:`~patrolrl.patrollers.tour.cyclic_tour`), cut into ``N`` arcs of equal length
  (:func:`cyclic_plan`; an arc starts at the first tour vertex at or past its share of the
  length, the tour starting at vertex 0). At its first decision each patroller heads
  for the start of its arc, under the assignment of patrollers to arcs of least total
  distance (:func:`min_cost_assignment`), then walks the tour in one direction.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.game.indices import occupied_by, playing
from patrolrl.game.team import team_count
from patrolrl.game.types import EnvParams, EnvState
from patrolrl.patrollers.baselines import uniform_best
from patrolrl.patrollers.tour import cyclic_tour

COST_APART = 1e30  # a padded team: a real arc for a patroller that plays, and no other


def team_view(
    state: EnvState, params: EnvParams
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, Any]:
    """``(positions (N,), destinations (N,), decider, first, plays)`` of a team's state, or
    of a one-patroller state as a team of one; ``first``: this is the decider's first
    decision; ``plays``: the patrollers that play (a padded team's first ``team_size``)."""
    positions = getattr(state, "positions", None)
    if positions is None:
        pos = jnp.asarray(state.pos)[None]
        return pos, pos, jnp.zeros((), jnp.int32), state.n == 0, True
    first = state.chosen < team_count(params)
    return positions, state.dest, state.decider, first, playing(params)


def _candidates(state: EnvState, params: EnvParams) -> tuple[jax.Array, jax.Array]:
    """``(own vertex, candidates)``: the real vertices neither occupied nor a teammate's
    destination, or, if none is left, every real vertex but the decider's own."""
    positions, dest, k, _, plays = team_view(state, params)
    size = params.num_vertices
    mates = (jnp.arange(positions.shape[0]) != k) & plays
    taken = occupied_by(positions, size, plays)
    taken = taken | jnp.zeros(size, bool).at[dest].max(mates)
    own = positions[k]
    allowed = params.vertex_mask & ~taken
    fallback = params.vertex_mask & (jnp.arange(size) != own)
    return own, jnp.where(jnp.any(allowed), allowed, fallback)


def mip_team(key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams) -> jax.Array:
    """The MI-P team's move for the decider (module docstring)."""
    _, allowed = _candidates(state, params)
    return uniform_best(key, state.t - state.last, allowed)


def hcr_team(key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams) -> jax.Array:
    """HCR's move for the decider: the candidate of largest ``idle / distance``."""
    own, allowed = _candidates(state, params)
    dist = jnp.where(allowed, params.dist[own], 1.0)
    return uniform_best(key, (state.t - state.last) / dist, allowed)


def min_cost_assignment(cost: jax.Array) -> jax.Array:
    """``(N,)``: the column assigned to each row of the square ``cost`` matrix, of least
    total cost (dynamic programming over subsets of columns, ``O(2^N N^2)``; jittable)."""
    n = cost.shape[0]
    masks = jnp.arange(1 << n)
    bits = (masks[:, None] >> jnp.arange(n)) & 1
    count = jnp.sum(bits, axis=1)
    best = jnp.full(1 << n, jnp.inf, cost.dtype).at[0].set(0.0)
    last = jnp.zeros(1 << n, jnp.int32)
    for row in range(n):  # row r takes one more column: the masks with r + 1 bits
        before = best[masks[:, None] ^ (1 << jnp.arange(n))]
        options = jnp.where(bits > 0, before + cost[row], jnp.inf)
        layer = count == row + 1
        best = jnp.where(layer, jnp.min(options, axis=1), best)
        last = jnp.where(layer, jnp.argmin(options, axis=1).astype(jnp.int32), last)
    columns = []
    mask = (1 << n) - 1
    for _ in range(n):  # rows n-1, ..., 0: undo the last choice
        col = last[mask]
        columns.append(col)
        mask = mask ^ (1 << col)
    return jnp.stack(columns[::-1])


def cyclic_plan(params: EnvParams) -> dict[str, jax.Array]:
    """The Cyclic team's plan on ``params``'s instance, on the host: each vertex's
    successor on the tour and the start vertex of each of the ``N`` arcs."""
    real = int(np.sum(np.asarray(params.vertex_mask)))
    d = np.asarray(params.dist, dtype=np.float64)[:real, :real]
    tour = cyclic_tour(d)
    size = params.num_vertices
    succ = np.arange(size)
    for a, b in zip(tour, tour[1:] + tour[:1], strict=True):
        succ[a] = b
    steps = [d[a, b] for a, b in zip(tour, tour[1:] + tour[:1], strict=True)]
    at = np.concatenate([[0.0], np.cumsum(steps)[:-1]])  # each tour vertex's offset
    length = float(np.sum(steps))
    n = int(team_count(params))  # a padded team's others get arcs at the tour's start
    starts = []
    for a in range(n):
        share = a * length / n
        later = np.nonzero(at >= share - 1e-9)[0]
        starts.append(tour[int(later[0])] if len(later) else tour[0])
    starts += [tour[0]] * (params.patrollers - n)
    return {"succ": jnp.asarray(succ, jnp.int32), "starts": jnp.asarray(starts, jnp.int32)}


def cyclic_apply(
    plan: dict[str, jax.Array], key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams
) -> jax.Array:
    """The Cyclic team's move for the decider, given its plan (:func:`cyclic_plan`)."""
    positions, _, k, first, plays = team_view(state, params)
    succ, starts = plan["succ"], plan["starts"]
    cost = params.dist[positions[:, None], starts[None, :]]
    # A padded team: the patrollers that play take the real arcs, the others the rest.
    real_arc = jnp.arange(starts.shape[0]) < team_count(params)
    plays = jnp.broadcast_to(plays, positions.shape)
    cost = jnp.where(plays[:, None] == real_arc[None, :], cost, COST_APART)
    own_start = starts[min_cost_assignment(cost)[k]]
    own = positions[k]
    head = jnp.where(own == own_start, succ[own], own_start)
    return jnp.where(first, head, succ[own]).astype(jnp.int32)


def cyclic_spec() -> Any:
    """The Cyclic team as a :class:`~patrolrl.patrollers.base.PatrollerSpec` whose plan
    comes from the game (:func:`~patrolrl.patrollers.base.bind` makes it)."""
    from patrolrl.patrollers.base import PatrollerSpec

    def unbound(key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams) -> jax.Array:
        from patrolrl.errors import PatrolError

        raise PatrolError("Cyclic plans its tour on the game: bind(spec, params) first")

    return PatrollerSpec("Cyclic", unbound, apply=cyclic_apply, plan=cyclic_plan)
