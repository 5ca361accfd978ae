"""A slow, plain-Python reference of the team game (SPEC section 7), for checking the JAX one.

It reads like the SPEC, on Python lists, and takes the same uniform draws as the JAX game
(:mod:`patrolrl.game.team`): a reset's ``u_pos`` and ``u_others`` (the other patrollers'
start vertices), and per transition the four draws of
:func:`~patrolrl.game.reference.ref_step`. The one-patroller reference
(:mod:`patrolrl.game.reference`) plays steps 2-5 of each arrival.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from patrolrl.game.reference import (
    MODELS,
    RefState,
    ref_arrive,
    ref_move_time,
    ref_reset,
    uniform_index,
)
from patrolrl.instances import Instance


@dataclass
class RefTeam:
    """The team's state: the shared game (``game``; its ``pos`` is the last arrival's
    vertex) and, per patroller, the vertex it last reached, where it is heading and when it
    gets there."""

    game: RefState
    pos: list[int]
    dest: list[int]
    arrive: list[float]
    decider: int = 0
    chosen: int = 0  # how many patrollers have chosen at t = 0
    done: bool = field(default=False)


def ref_start_vertices(k: int, u_pos: float, u_others: list[float]) -> list[int]:
    """Start vertices drawn uniformly without replacement (with replacement if ``N > K``):
    patroller 0 at ``floor(u * K)``, each next one the ``floor(u * r)``-th of the ``r``
    vertices still free, in index order."""
    n = 1 + len(u_others)
    starts = [uniform_index(u_pos, k)]
    for u in u_others:
        if n > k:
            starts.append(uniform_index(u, k))
            continue
        free = [v for v in range(k) if v not in starts]
        starts.append(free[uniform_index(u, len(free))])
    return starts


def ref_team_reset(
    inst: Instance,
    attacker_weights: list[float],
    u_pos: float,
    u_others: list[float],
    u_deadline: float,
    u_attacker: float,
    models: tuple[str | tuple[float, ...], ...] = MODELS,
) -> RefTeam:
    """Reset: the start vertices, then every patroller chooses at ``t = 0`` in index order."""
    game = ref_reset(inst, attacker_weights, u_pos, u_deadline, u_attacker, models=models)
    starts = ref_start_vertices(inst.num_vertices, u_pos, list(u_others))
    game.pos = starts[0]
    return RefTeam(game=game, pos=starts, dest=list(starts), arrive=[0.0] * len(starts))


def ref_team_step(
    s: RefTeam,
    inst: Instance,
    action: int,
    draws: tuple[float, float, float, float],
    capture_reward: float = 5.0,
    failure_penalty: float = 0.0,
    horizon: int = 1000,
    stay_scale: float = 2.0,
) -> tuple[float, bool, bool]:
    """One decision, in place; ``(reward, terminated, truncated)``."""
    u_neighbour, u_stay, u_deadline, u_target = draws
    n = len(s.pos)
    k = s.decider
    # 1. The decider departs at t.
    dt = ref_move_time(s.pos[k], action, inst, u_neighbour, u_stay, stay_scale)
    s.dest[k] = action
    s.arrive[k] = s.game.t + dt
    # 2. While some patroller has not chosen at t = 0, the lowest such index decides next.
    if s.chosen < n:
        s.chosen += 1
        if s.chosen < n:
            s.decider = s.chosen
            return 0.0, False, False
    # 3. Time moves to the next arrival (ties go to the lowest index).
    nxt = min(range(n), key=lambda i: (s.arrive[i], i))
    s.pos[nxt] = s.dest[nxt]
    reward, terminated, truncated = ref_arrive(
        s.game,
        inst,
        s.pos[nxt],
        s.arrive[nxt],
        u_deadline,
        u_target,
        capture_reward,
        failure_penalty,
        horizon,
        occupied=set(s.pos),
    )
    s.decider = nxt
    s.done = s.game.done
    return reward, terminated, truncated
