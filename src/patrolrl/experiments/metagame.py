"""The zero-sum meta-game of PSRO, solved exactly by linear programming.

The payoff ``M[i, j]`` is patroller ``i``'s mean return against attacker ``j``; the patroller
maximizes it, the attacker minimizes it. :func:`solve_zero_sum` returns both players' optimal
mixtures and the game's value, each from its own linear program (``scipy.optimize.linprog``
with HiGHS):

- the patroller: ``max v`` subject to ``x @ M[:, j] >= v`` for every ``j``, ``x`` a distribution;
- the attacker: ``min u`` subject to ``M[i] @ y <= u`` for every ``i``, ``y`` a distribution.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog


def _maximin(m: np.ndarray) -> tuple[np.ndarray, float]:
    """The row player's maximin mixture of ``m`` and its value."""
    rows, cols = m.shape
    # variables: x (rows), v; minimize -v
    c = np.zeros(rows + 1)
    c[-1] = -1.0
    a_ub = np.hstack([-m.T, np.ones((cols, 1))])  # v - x @ M[:, j] <= 0
    a_eq = np.hstack([np.ones((1, rows)), np.zeros((1, 1))])
    bounds = [(0, None)] * rows + [(None, None)]
    res = linprog(
        c, A_ub=a_ub, b_ub=np.zeros(cols), A_eq=a_eq, b_eq=[1.0], bounds=bounds, method="highs"
    )
    if not res.success:
        raise RuntimeError(f"meta-game LP failed: {res.message}")
    x = np.clip(res.x[:rows], 0.0, None)
    return x / x.sum(), float(res.x[-1])


def solve_zero_sum(payoff: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(patroller mixture, attacker mixture, value)`` of the zero-sum game ``payoff``."""
    m = np.asarray(payoff, np.float64)
    if m.ndim != 2 or 0 in m.shape or not np.all(np.isfinite(m)):
        raise ValueError(f"payoff must be a finite non-empty matrix, got shape {m.shape}")
    x, value = _maximin(m)
    y, neg = _maximin(-m.T)  # the attacker maximizes minus the payoff
    return x, y, value if np.isclose(value, -neg, atol=1e-6) else 0.5 * (value - neg)
