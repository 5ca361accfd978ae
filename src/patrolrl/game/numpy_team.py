"""The team game (SPEC section 7) in plain numpy, for single-env users of a team.

:class:`NumpyTeam` plays exactly the JAX team game of :mod:`patrolrl.game.team` from the
same :class:`~patrolrl.game.types.EnvParams` and the same uniform draws: a reset's three
draws and the ``N - 1`` of the other patrollers' start vertices, and per decision the four
of :meth:`~patrolrl.game.numpy_engine.NumpyGame.step`. The decider's move takes the
``neighbour`` and ``stay`` draws; once every patroller has chosen at ``t = 0``, time moves
to the next arrival (ties to the lowest index), which plays SPEC section 2's steps 2-5 with
the ``deadline`` and ``target`` draws and every patroller's vertex occupied. Its
observation is the decider's view of :func:`~patrolrl.game.team.team_observation`, then the
layout's optional blocks. The Gymnasium env steps it for a team by default.
"""

from __future__ import annotations

import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.game.numpy_engine import NumpyGame, _index
from patrolrl.game.types import EnvParams


def start_vertices(u_pos: float, others: list[float], vertex_mask: np.ndarray, n: int) -> list:
    """The ``n`` start vertices of SPEC section 7 (as :func:`patrolrl.game.team.start_vertices`):
    patroller 0 at ``floor(u * r)`` of the ``r`` real vertices, each next one at the
    ``floor(u * r')``-th of the ``r'`` still free, in index order; with replacement
    (``floor(u * r)`` each) when ``n > r``."""
    num_real = int(vertex_mask.sum())
    free = vertex_mask.copy()
    chosen = [_index(u_pos, num_real)]
    free[chosen[0]] = False
    for i in range(n - 1):
        if n > num_real:
            vertex = _index(others[i], num_real)
        else:
            nth = _index(others[i], max(num_real - 1 - i, 1))
            vertex = int(np.argmax(np.cumsum(free) > nth))
        free[vertex] = False
        chosen.append(vertex)
    return chosen


class NumpyTeam(NumpyGame):
    """A team game on numpy arrays: :class:`NumpyGame`'s shared state (``pos`` is the
    decider's vertex) and, per patroller, ``positions`` (the vertex it last reached),
    ``dest``, ``depart`` and ``arrive``; ``decider`` chooses next, and ``chosen`` counts the
    patrollers that have chosen at ``t = 0`` (``N`` once all have)."""

    def __init__(self, params: EnvParams) -> None:
        super().__init__(params)
        self.patrollers = int(params.patrollers)
        self._fast_obs = False  # the team's own layout

    def reset(self, u_pos: float, u_deadline: float, u_attacker: float, *u_others: float):
        """Start a game from its three draws and the other patrollers' ``N - 1`` (each 0.5
        if not given, as the JAX reset without them); the decider's observation."""
        self.start(u_pos, u_deadline, u_attacker)
        others = list(u_others) or [0.5] * (self.patrollers - 1)
        if len(others) != self.patrollers - 1:
            raise PatrolError(f"a team of {self.patrollers} takes {self.patrollers - 1} draws")
        self.positions = np.array(start_vertices(u_pos, others, self.vertex_mask, self.patrollers))
        self.dest = self.positions.copy()
        self.depart = np.zeros(self.patrollers)
        self.arrive_at = np.zeros(self.patrollers)
        self.decider = self.chosen = 0
        return self.observation()

    def place(self, start: int) -> np.ndarray:
        raise PatrolError("a team's start vertices are drawn; place() moves one patroller")

    def step(
        self, action: int, u_neighbour: float, u_stay: float, u_deadline: float, u_target: float
    ) -> tuple[float, bool, bool, bool, bool]:
        """The decider's choice: ``(reward, terminated, truncated, captured, failed)``."""
        j, k, n = int(action), self.decider, self.patrollers
        # 1. The decider departs now.
        self.arrive_at[k] = self.t + self.move_time(int(self.positions[k]), j, u_neighbour, u_stay)
        self.dest[k], self.depart[k] = j, self.t
        self.chosen = min(self.chosen + 1, n)
        # 2. While some patroller has not chosen at t = 0, the lowest such index decides next.
        if self.chosen < n:
            self.decider = self.chosen
            self.pos = int(self.positions[self.chosen])
            return 0.0, False, False, False, False
        # 3. Otherwise time moves to the next arrival (ties to the lowest index).
        nxt = int(np.argmin(self.arrive_at))
        origin, to = int(self.positions[nxt]), int(self.dest[nxt])
        self.positions[nxt] = to
        occupied = np.zeros(self.k, bool)
        occupied[self.positions] = True
        self._occupied = occupied
        out = self.arrive(
            origin,
            float(self.depart[nxt]),
            to,
            float(self.arrive_at[nxt]),
            u_deadline,
            u_target,
            self.vertex_mask & ~occupied,
        )
        self.decider = nxt
        return out

    def observation(self) -> np.ndarray:
        """The decider's view: ``[t]``, then per vertex (zero on padding) the idleness, the
        decider's vertex, the teammates at it, those heading to it and the time until the
        first of them arrives (0 if none); then the layout's optional blocks. float32."""
        others = (np.arange(self.patrollers) != self.decider).astype(np.float64)
        at = np.bincount(self.positions, others, self.k)
        heading = np.bincount(self.dest, others, self.k)
        soonest = np.zeros(self.k)  # 0 where no teammate heads
        for i in np.argsort(-self.arrive_at, kind="stable"):  # the soonest is written last
            if i != self.decider:
                soonest[self.dest[i]] = self.arrive_at[i] - self.t
        here = np.zeros(self.k)
        here[self.pos] = 1.0
        blocks = [self.t - self.last, here, at, heading, soonest]
        per_vertex = [np.where(self.vertex_mask, b, 0.0) for b in blocks]
        parts = [(self.t,), *per_vertex, *self.optional_blocks()]
        return np.concatenate(parts).astype(np.float32)
