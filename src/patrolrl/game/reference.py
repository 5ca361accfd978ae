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
INF = math.inf


@dataclass
class RefState:
    t: float
    pos: int
    last: list[float]
    avg: list[float]
    n: int
    deadline: float
    attacker: str | tuple[float, ...] | RefPriority  # a name, a family member, an intruder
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
    models: tuple[str | tuple[float, ...], ...] = MODELS,
) -> RefState:
    """A game's start; ``models`` (names, or members ``theta`` of the scoring family) are
    what ``attacker_weights`` weighs."""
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
        attacker=models[inverse_cdf(u_attacker, attacker_weights)],
        history=[pos] * (history_length or k),
    )


def _first_max(scores: dict[int, float]) -> int | None:
    best = None
    for i in sorted(scores):
        if best is None or scores[i] > scores[best]:
            best = i
    return best


def ref_prior(u: list[float]) -> tuple[float, ...]:
    """A member of the scoring family from the default prior, on the engine's nine uniforms:
    ``u[0]`` picks one of the 15 non-empty sets of features (each feature on with probability
    1/2, drawn again if none is), ``u[1..4]`` their weights ``U(0.5, 2)``, ``u[5]`` the subset
    (1/4), ``u[6]`` whether ``beta`` is finite (1/2) and ``u[7]`` its log-uniform value on
    ``[0.5, 20]``, ``u[8]`` ``occupied = wait`` (1/4)."""
    on = 1 + min(math.floor(u[0] * 15), 14)
    weights = [0.5 + 1.5 * u[1 + i] if (on >> i) & 1 else 0.0 for i in range(4)]
    beta = INF if u[6] < 0.5 else math.exp(math.log(0.5) + u[7] * math.log(20 / 0.5))
    return (*weights, float(u[5] < 0.25), beta, float(u[8] < 0.25))


@dataclass(frozen=True)
class RefPriority:
    """An intruder of fixed priorities: ``first``, or ``second`` while ``first`` is occupied
    (``-1``: none, it waits)."""

    first: int
    second: int


def ref_priority(u: list[float], k: int) -> RefPriority:
    """The intruder of fixed priorities on the member's uniforms: ``u[0]`` picks ``first``
    among the ``k`` vertices, ``u[1]`` ``second`` among the others, and with ``u[2] < 1/4``
    there is no ``second``."""
    first = uniform_index(u[0], k)
    other = uniform_index(u[1], k - 1) if k > 1 else 0
    second = other + 1 if other >= first else other
    return RefPriority(first, -1 if u[2] < 0.25 or k < 2 else second)


def ref_member_pick(
    theta: tuple[float, ...],
    s: RefState,
    inst: Instance,
    idle: list[float],
    u_target: float,
    occupied: set[int] | None = None,
) -> int | None:
    """SPEC section 3's scoring family, read literally: member ``theta``'s target, or None
    if it waits. ``occupied`` is every patroller's vertex (default ``{s.pos}``)."""
    w_idle, w_avg, w_value, w_pref, subset, beta, wait = theta
    occupied = {s.pos} if occupied is None else occupied
    k = inst.num_vertices
    candidates = []
    for i in range(k):
        if subset and i not in {int(x) for x in inst.subset}:
            continue
        if i in occupied and not wait:
            continue
        if float(inst.preference[i]) == 0 and w_pref < 0:
            continue
        candidates.append(i)
    if not candidates:
        return None
    features = [(idle, w_idle), (s.avg, w_avg), (inst.values, w_value), (inst.preference, w_pref)]
    score = {}
    for i in candidates:
        score[i] = 1.0
        for f, w in features:
            score[i] *= 1.0 if w == 0 else float(f[i]) ** w
    if beta == INF:
        target = _first_max(score)
    else:
        odds = [score[i] ** beta if i in score else 0.0 for i in range(k)]
        if sum(odds) == 0:
            odds = [1.0 if i in score else 0.0 for i in range(k)]
        target = inverse_cdf(u_target, odds)
    return None if target in occupied else target


def ref_pick(
    s: RefState,
    inst: Instance,
    idle: list[float],
    u_target: float,
    occupied: set[int] | None = None,
) -> int | None:
    """The attacker's target, or None if it waits; it never picks an ``occupied`` vertex
    (every patroller's, SPEC section 7; default ``{s.pos}``)."""
    occupied = {s.pos} if occupied is None else occupied
    if isinstance(s.attacker, tuple):
        return ref_member_pick(s.attacker, s, inst, idle, u_target, occupied)
    if isinstance(s.attacker, RefPriority):
        for v in (s.attacker.first, s.attacker.second):
            if v >= 0 and v not in occupied:
                return v
        return None
    k = inst.num_vertices
    others = [i for i in range(k) if i not in occupied]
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
        return None if best in occupied else best
    if s.attacker == "PA":
        draw = inverse_cdf(u_target, [float(p) for p in inst.preference])
        return None if draw in occupied else draw
    raise ValueError(s.attacker)


def ref_extra_blocks(s: RefState, k: int, capture_cap: int = 50) -> list[float]:
    """The optional observation blocks of SPEC section 4, in order: last capture, then mean
    idleness."""
    one_hot = [1.0 if i == s.v_cap else 0.0 for i in range(k)]
    return [s.t - s.t_cap, float(min(s.captures, capture_cap))] + one_hot + list(s.avg)


def ref_move_time(
    pos: int, action: int, inst: Instance, u_neighbour: float, u_stay: float, stay_scale: float
) -> float:
    """Step 1's duration: ``d[pos][action]``, or a stay out along a random edge and back."""
    if action != pos:
        return float(inst.dist[pos][action])
    neighbours = [u for u in range(inst.num_vertices) if inst.weights[pos][u] > 0]
    u = neighbours[uniform_index(u_neighbour, len(neighbours))]
    return stay_scale * u_stay * float(inst.weights[pos][u])


def ref_arrive(
    s: RefState,
    inst: Instance,
    action: int,
    t: float,
    u_deadline: float,
    u_target: float,
    capture_reward: float,
    failure_penalty: float,
    horizon: int,
    occupied: set[int] | None = None,
) -> tuple[float, bool, bool]:
    """A patroller reaches ``action`` at ``t``: the rest of step 1 and steps 2-5, in place."""
    k = inst.num_vertices
    deadlines = [float(x) for x in inst.deadlines]
    s.t = t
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
        target = ref_pick(s, inst, idle, u_target, occupied)
        if target is not None:
            s.target, s.end = target, s.t + float(inst.attack_times[target])
    # 5. Truncation.
    truncated = s.n >= horizon and not terminated
    s.done = terminated or truncated
    return reward, terminated, truncated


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
    # 1. Move.
    dt = ref_move_time(s.pos, action, inst, u_neighbour, u_stay, stay_scale)
    return ref_arrive(
        s, inst, action, s.t + dt, u_deadline, u_target, capture_reward, failure_penalty, horizon
    )
