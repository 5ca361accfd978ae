"""A slow, plain-Python reference of the game (SPEC sections 2-3), for checking the JAX engine.

It reads like the SPEC, one numbered step after another, on Python floats and lists, with no
vectorization and no padding. It takes the same uniform draws as the JAX game
(:class:`~patrolrl.game.types.StepDraws`, :class:`~patrolrl.game.types.ResetDraws`) and maps
them to choices by the same documented rules (``floor(u * count)``; inverse CDF), so the two
can be compared transition by transition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from patrolrl.instances import Instance

MODELS = ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")


@dataclass
class RefState:
    t: float
    pos: int
    last: list[float]
    avg: list[float]
    n: int
    deadline: float
    attacker: str
    history: list[int]
    target: int = -1
    end: float | None = None
    captures: int = 0
    t_cap: float = 0.0
    v_cap: int = -1
    done: bool = field(default=False)


def uniform_index(u: float, count: int) -> int:
    return min(math.floor(u * count), count - 1)


def inverse_cdf(u: float, probs: list[float]) -> int:
    total = sum(probs)
    acc = 0.0
    for i, p in enumerate(probs):
        acc += p
        if acc > u * total:
            return i
    return max(i for i, p in enumerate(probs) if p > 0)


def ref_reset(
    inst: Instance,
    attacker_weights: list[float],
    u_pos: float,
    u_deadline: float,
    u_attacker: float,
    history_length: int | None = None,
) -> RefState:
    k = inst.num_vertices
    pos = uniform_index(u_pos, k)
    deadlines = [float(x) for x in inst.deadlines]
    return RefState(
        t=0.0,
        pos=pos,
        last=[0.0] * k,
        avg=[0.0] * k,
        n=0,
        deadline=0.0 + deadlines[uniform_index(u_deadline, len(deadlines))],
        attacker=MODELS[inverse_cdf(u_attacker, attacker_weights)],
        history=[pos] * (history_length or k),
    )


def _first_max(scores: dict[int, float]) -> int | None:
    best = None
    for i in sorted(scores):
        if best is None or scores[i] > scores[best]:
            best = i
    return best


def ref_pick(s: RefState, inst: Instance, idle: list[float], u_target: float) -> int | None:
    """The attacker's target, or None if it waits."""
    k = inst.num_vertices
    others = [i for i in range(k) if i != s.pos]
    if s.attacker == "MIA":
        return _first_max({i: idle[i] for i in others})
    if s.attacker == "AIA":
        return _first_max({i: s.avg[i] for i in others})
    if s.attacker == "MISA":
        subset = {int(i) for i in inst.subset}
        return _first_max({i: idle[i] for i in others if i in subset})
    if s.attacker == "SIA":
        return _first_max({i: idle[i] * float(inst.values[i]) for i in others})
    if s.attacker == "MVA":
        best = _first_max({i: float(inst.values[i]) for i in range(k)})
        return None if best == s.pos else best
    if s.attacker == "PA":
        draw = inverse_cdf(u_target, [float(p) for p in inst.preference])
        return None if draw == s.pos else draw
    raise ValueError(s.attacker)


def ref_extra_blocks(s: RefState, k: int, capture_cap: int = 50) -> list[float]:
    """The optional observation blocks of SPEC section 4, in order: last capture, then mean
    idleness."""
    one_hot = [1.0 if i == s.v_cap else 0.0 for i in range(k)]
    return [s.t - s.t_cap, float(min(s.captures, capture_cap))] + one_hot + list(s.avg)


def ref_step(
    s: RefState,
    inst: Instance,
    action: int,
    draws: tuple[float, float, float, float],
    capture_reward: float = 5.0,
    failure_penalty: float = 0.0,
    horizon: int = 1000,
    stay_scale: float = 2.0,
) -> tuple[float, bool, bool]:
    """Apply one transition to ``s`` in place; return ``(reward, terminated, truncated)``."""
    u_neighbour, u_stay, u_deadline, u_target = draws
    k = inst.num_vertices
    deadlines = [float(x) for x in inst.deadlines]
    # 1. Move.
    if action != s.pos:
        dt = float(inst.dist[s.pos][action])
    else:
        neighbours = [u for u in range(k) if inst.weights[s.pos][u] > 0]
        u = neighbours[uniform_index(u_neighbour, len(neighbours))]
        dt = stay_scale * u_stay * float(inst.weights[s.pos][u])
    s.t += dt
    s.pos = action
    s.last[action] = s.t
    s.n += 1
    s.history = s.history[1:] + [action]
    # 2. Idleness statistics.
    idle = [s.t - s.last[i] for i in range(k)]
    for i in range(k):
        s.avg[i] += (idle[i] - s.avg[i]) / (s.n + 1)
    # 3. Resolve the attack under way.
    reward = 0.0
    terminated = False
    if s.target >= 0:
        if s.pos == s.target and s.t <= s.end:
            reward = capture_reward
            s.captures += 1
            s.t_cap, s.v_cap = s.t, s.pos
            s.target, s.end = -1, None
            s.deadline = s.t + deadlines[uniform_index(u_deadline, len(deadlines))]
        elif s.t > s.end:
            reward = -failure_penalty
            terminated = True
    # 4. Start an attack.
    if not terminated and s.target < 0 and s.t >= s.deadline:
        target = ref_pick(s, inst, idle, u_target)
        if target is not None:
            s.target, s.end = target, s.t + float(inst.attack_times[target])
    # 5. Truncation.
    truncated = s.n >= horizon and not terminated
    s.done = terminated or truncated
    return reward, terminated, truncated
