"""The two halves of a transition (SPEC section 2), shared by the one-patroller game
(:mod:`patrolrl.game.env`) and the team game (:mod:`patrolrl.game.team`, SPEC section 7):

- :func:`move_time`: how long the chosen move takes (a stay goes out along a random edge and
  comes back);
- :func:`arrive`: a patroller reaches its destination, and everything that follows in
  SPEC section 2's order: the visit, the idleness statistics, resolving the attack under way,
  starting an attack and truncation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from patrolrl.game.attackers import AttackerView
from patrolrl.game.belief import capture_odds, update_belief
from patrolrl.game.indices import index_from_uniform
from patrolrl.game.learned_attackers import attacker_observation, learned_pick
from patrolrl.game.types import EnvParams, EnvState, StepDraws


def move_time(pos: jax.Array, j: jax.Array, draws: StepDraws, params: EnvParams) -> jax.Array:
    """The time a move from ``pos`` to ``j`` takes: ``d[pos][j]``, or for a stay ``2 x
    w(pos, u)`` (``stay_scale``) with ``u`` a uniformly drawn neighbour of the original graph."""
    row = params.weights[pos] > 0
    deg = jnp.sum(row).astype(jnp.int32)
    nth = index_from_uniform(draws.neighbour, deg)
    neighbour = jnp.argmax(jnp.cumsum(row) > nth)
    stay_dt = params.stay_scale * draws.stay * params.weights[pos, neighbour]
    return jnp.where(j == pos, stay_dt, params.dist[pos, j])


def arrive(
    state: EnvState,
    origin: jax.Array,
    depart: jax.Array,
    j: jax.Array,
    t: jax.Array,
    draws: StepDraws,
    params: EnvParams,
    occupied: jax.Array | None = None,
) -> tuple[EnvState, jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
    """A patroller that left ``origin`` at ``depart`` reaches ``j`` at time ``t``:
    ``(state, reward, terminated, truncated, info)``. ``occupied`` is the ``(K,)`` mask of
    every patroller's vertex after the arrival in a team game (None: ``j`` alone)."""
    n = state.n + 1
    mask = params.vertex_mask
    elapsed = t - state.t
    # The integral of the mean idleness over the real vertices since the last arrival (each
    # grows at rate 1 until this visit): the idleness metrics' and the idleness cost's.
    idle_start = jnp.where(mask, state.t - state.last, 0.0)
    idle_area = jnp.sum(idle_start) / jnp.sum(mask) * elapsed + 0.5 * elapsed * elapsed
    last = state.last
    if params.pass_through:
        off = params.pass_offsets[origin, j]
        last = jnp.where(off >= 0, jnp.maximum(last, depart + off), last)
    last = last.at[j].set(t)

    # 2. Idleness statistics.
    idle = t - last
    avg = state.avg + (idle - state.avg) / (n + 1)

    # 3. Resolve the attack under way.
    active = state.target >= 0
    captured = active & (j == state.target) & (t <= state.end)
    failed = active & ~captured & (t > state.end)
    respawn = params.deadlines[index_from_uniform(draws.deadline, params.num_deadlines)]
    deadline = jnp.where(captured, t + respawn, state.deadline)
    target = jnp.where(captured, -1, state.target)
    end = jnp.where(captured, jnp.inf, state.end)

    # 4. Start an attack.
    view = AttackerView(
        pos=j,
        idle=idle,
        avg=avg,
        values=params.values,
        subset_mask=params.subset_mask,
        preference=params.preference,
        vertex_mask=params.vertex_mask,
        draw=draws.target,
        attack_times=params.attack_times,
        dist=params.dist[j],
        theta=state.theta,
        occupied=occupied,
    )
    picked, can_pick = params.models.pick(state.attacker, view)
    num_models = params.num_models
    learned = state.attacker >= num_models
    if params.attacker_policy is not None:
        slot = jnp.clip(state.attacker - num_models, 0)
        member = jax.tree.map(lambda x: x[slot], params.attacker_policy_params)
        obs_a = attacker_observation(t - deadline, view, params.attack_times)
        own = learned_pick(params.attacker_policy, member, obs_a, view)
        picked = jnp.where(learned, own, picked)
        can_pick = jnp.where(learned, jnp.any(view.allowed), can_pick)
    else:  # a learned slot without a policy: the driver starts its attacks (start_attack)
        can_pick = can_pick & ~learned
    start = (target < 0) & (t >= deadline) & ~failed & can_pick
    target = jnp.where(start, picked, target)
    end = jnp.where(start, t + params.attack_times[picked], end)

    # 5. Truncation.
    terminated = failed
    truncated = (n >= params.horizon) & ~terminated
    reward = jnp.where(captured, params.capture_reward, 0.0) - jnp.where(
        failed, params.failure_penalty, 0.0
    )
    history = jnp.concatenate([state.history[1:], j[None]])
    belief = None
    odds = captured.astype(t.dtype)  # without a belief, the capture itself
    if params.obs.belief:
        odds = capture_odds(state.belief, t, j, params)
        belief = update_belief(state.belief, t, view, captured, params)
    new_state = state.replace(
        t=t,
        pos=j,
        last=last,
        avg=avg,
        n=n,
        deadline=deadline,
        target=target,
        end=end,
        history=history,
        captures=state.captures + captured.astype(jnp.int32),
        t_cap=jnp.where(captured, t, state.t_cap),
        v_cap=jnp.where(captured, j, state.v_cap),
        belief=belief,
    )
    info = {
        "captured": captured,
        "attack_succeeded": failed,
        "attacker": state.attacker,
        "captures": new_state.captures,
        "length": n,
        # the belief's chance that this arrival captures (game.belief.capture_odds)
        "capture_odds": odds,
        "idle_area": idle_area,
        # each real vertex's idleness when the transition began (0 for padding) and the
        # time it took: what overdue_area reads
        "idle_start": idle_start,
        "elapsed": elapsed,
    }
    return new_state, reward.astype(t.dtype), terminated, truncated, info


def overdue_area(
    idle_start: jax.Array, elapsed: jax.Array, limit: float, mask: jax.Array
) -> jax.Array:
    """The integral over a transition of how far each real vertex's idleness is above
    ``limit``, summed over the vertices (``info["idle_start"]`` ``(..., K)`` and
    ``info["elapsed"]`` ``(...)`` of :func:`arrive`; ``mask`` the real vertices). Each
    idleness grows at rate 1 from its start for ``elapsed``, the vertex visited at the end
    too, so its excess is ``(max(0, a + e - L)^2 - max(0, a - L)^2) / 2``."""
    start, end = _beyond(idle_start, elapsed, limit)
    return jnp.sum(jnp.where(mask, 0.5 * (end**2 - start**2), 0.0), axis=-1)


def overdue_time(
    idle_start: jax.Array, elapsed: jax.Array, limit: float, mask: jax.Array
) -> jax.Array:
    """The time each real vertex spends with its idleness above ``limit`` during a
    transition, summed over the vertices (the arguments of :func:`overdue_area`):
    ``max(0, a + e - L) - max(0, a - L)``. It grows with the time overdue, not with its
    square, so a vertex left long past the limit costs at most ``e`` a transition."""
    start, end = _beyond(idle_start, elapsed, limit)
    return jnp.sum(jnp.where(mask, end - start, 0.0), axis=-1)


def _beyond(idle_start: jax.Array, elapsed: jax.Array, limit: float) -> tuple[jax.Array, ...]:
    """How far each idleness is above ``limit`` (0 if below) at a transition's start and end."""
    end = jnp.maximum(idle_start + elapsed[..., None] - limit, 0.0)
    return jnp.maximum(idle_start - limit, 0.0), end
