"""The batched evaluator: mean return of a patroller against attacker models (SPEC section 6).

One (patroller, attacker) cell is the mean return over ``episodes`` games on one instance,
with its standard error. All games of a cell run at once in one jitted program; cells reuse
the same compiled program, since the attacker model and the policy's parameters are data:
every (patroller, attacker) cell of one instance shape compiles once per kind of patroller
(MI-P, Random, the MLP policies of one network shape).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import jax
import numpy as np

from patrolrl.adversaries.learned import LearnedAttacker, learned_slot, with_learned_attackers
from patrolrl.experiments.rollout import make_episode_runner
from patrolrl.game.types import EnvParams
from patrolrl.patrollers.base import Patroller, as_apply
from patrolrl.progress import progress_bar
from patrolrl.watchdog import heartbeat


@dataclass(frozen=True)
class CellResult:
    """One (patroller, attacker) cell."""

    patroller: str
    attacker: str
    episodes: int
    mean_return: float
    stderr: float
    mean_captures: float
    mean_length: float
    first_catch_rate: float  # share of games whose first attack was caught
    captures_given_first: float  # mean captures over the games that caught the first attack

    def as_dict(self) -> dict[str, float | int | str]:
        return asdict(self)


def evaluate(
    patroller: Patroller | Any,
    params: EnvParams,
    attackers: Sequence[str | LearnedAttacker],
    episodes: int = 5000,
    seed: int = 0,
    name: str = "patroller",
    chunk: int = 64,
    show_progress: bool = True,
) -> list[CellResult]:
    """Play ``episodes`` games against each attacker model and summarize each cell.

    ``patroller`` is an ``act`` function or a ``PatrollerSpec`` (whose shared ``apply`` and
    ``policy`` data let policies of one shape share a compiled program).

    An attacker is a model name or a trained attacker
    (:class:`~patrolrl.adversaries.learned.LearnedAttacker`), which plays in the game's first
    learned slot. The games of attacker ``a`` use the key ``fold_in(key(seed), a)`` (``a`` the
    model index, or the learned slot), so a cell's figure does not depend on which other
    attackers are evaluated beside it.
    """
    if episodes < 1:
        raise ValueError("episodes must be >= 1")
    apply, policy = as_apply(patroller)
    init, advance = make_episode_runner(apply, episodes, chunk)
    horizon = int(params.horizon)
    results = []
    with progress_bar(show_progress) as bar:
        for attacker in attackers:
            if isinstance(attacker, LearnedAttacker):
                name_a, idx = attacker.name, learned_slot(params, 0)
                cell_params = with_learned_attackers(params, [attacker])
            else:
                name_a, idx = attacker.upper(), params.models.index(attacker)
                cell_params = params
            task = bar.add_task(f"{name} vs {name_a}", total=episodes)
            carry = init(jax.random.fold_in(jax.random.key(seed), idx), idx, cell_params)
            for _ in range(0, horizon + chunk, chunk):
                carry = advance(carry, cell_params, policy)
                heartbeat()
                done = int(carry.done.sum())
                bar.update(task, completed=done)
                if done == episodes:
                    break
            returns = np.asarray(carry.returns, dtype=np.float64)
            captures = np.asarray(carry.captures)
            first = captures > 0
            results.append(
                CellResult(
                    patroller=name,
                    attacker=name_a,
                    episodes=episodes,
                    mean_return=float(returns.mean()),
                    stderr=float(returns.std(ddof=1) / np.sqrt(episodes)) if episodes > 1 else 0.0,
                    mean_captures=float(np.mean(captures)),
                    mean_length=float(np.mean(np.asarray(carry.lengths))),
                    first_catch_rate=float(np.mean(first)),
                    captures_given_first=float(captures[first].mean()) if first.any() else 0.0,
                )
            )
    return results
