"""The batched evaluator: mean return of a patroller against attacker models (SPEC section 6).

One (patroller, attacker) cell is the mean return over ``episodes`` games on one instance,
with its standard error. All games of a cell run at once in one jitted program; cells reuse
the same compiled program, since the attacker model and the policy's parameters are data:
every (patroller, attacker) cell of one instance shape compiles once per kind of patroller
(MI-P, Random, the MLP policies of one network shape).

:func:`evaluate` plays a fixed number of games per cell, all at once. :func:`evaluate_until`
plays them in batches, round after round over the cells, until every cell's standard error
is within a tolerance, a cap of games or a time budget: the command line's default
(``patrolrl evaluate --episodes auto``), since a game of a graph network on a large map costs
a hundred times one of MI-P on ten vertices.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import jax
import numpy as np

from patrolrl.adversaries.learned import LearnedAttacker, learned_slot, with_learned_attackers
from patrolrl.experiments.rollout import make_episode_runner
from patrolrl.game.types import EnvParams
from patrolrl.patrollers.base import Patroller, as_apply
from patrolrl.progress import progress_bar
from patrolrl.training.logger import active_progress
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
    # The idleness metrics (SPEC section 7), averaged over the games: each game's time
    # average of the mean idleness over vertices, and its largest idleness at any arrival.
    # NaN in cells saved before they were measured.
    mean_idleness: float = float("nan")
    worst_idleness: float = float("nan")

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
    apply, policy = as_apply(patroller, params)
    play = _batch_player(apply, policy, episodes, chunk, int(params.horizon))
    results = []
    started = time.monotonic()
    with progress_bar(show_progress) as bar:
        for attacker in attackers:
            name_a, idx, cell_params = _cell(params, attacker)
            task = bar.add_task(f"{name} vs {name_a}", total=episodes)
            label = f"evaluating {name} vs {name_a}"

            def shown(done: int, task=task, label=label) -> None:
                bar.update(task, completed=done)
                _report(label, done, episodes, started)

            games = play(_cell_key(seed, idx), idx, cell_params, shown)
            results.append(_summary(name, name_a, *games))
    return results


@dataclass(frozen=True)
class Stopping:
    """When :func:`evaluate_until` stops playing a cell: once its standard error is at most
    ``tolerance x max(|mean return|, scale)`` (``scale``: the return of one capture, so that
    a cell near 0 stops too), or once it has ``max_episodes`` games; and all cells at the
    first batch that would end past ``time_budget`` seconds (None: no budget) after the start.
    Every cell plays at least one ``batch``."""

    tolerance: float = 0.05
    scale: float = 5.0
    max_episodes: int = 5000
    time_budget: float | None = 60.0
    batch: int = 64

    def settled(self, cell: CellResult) -> bool:
        bound = self.tolerance * max(abs(cell.mean_return), self.scale)
        return cell.stderr <= bound or cell.episodes >= self.max_episodes


def evaluate_until(
    patroller: Patroller | Any,
    params: EnvParams,
    attackers: Sequence[str | LearnedAttacker],
    stopping: Stopping = Stopping(),
    seed: int = 0,
    name: str = "patroller",
    chunk: int = 64,
    show_progress: bool = True,
) -> tuple[list[CellResult], bool]:
    """Play games in batches of ``stopping.batch`` per cell, a round over the unsettled cells
    at a time, until every cell is settled (:class:`Stopping`); returns the cells and whether
    the time budget stopped the play (some cell then has a larger standard error).

    Batch ``j`` of attacker ``a`` uses the key ``fold_in(k, j)`` of its cell's key ``k =
    fold_in(key(seed), a)`` (``k`` itself for the first batch, so that a cell's first batch
    is :func:`evaluate`'s ``batch`` games), so the games of a cell are the same whichever
    cells are played beside it and whenever the play stops.
    """
    if stopping.batch < 2 or stopping.max_episodes < 1:
        raise ValueError("a batch must be >= 2 games and the cap >= 1")
    apply, policy = as_apply(patroller, params)
    batch = min(stopping.batch, stopping.max_episodes)
    play = _batch_player(apply, policy, batch, chunk, int(params.horizon))
    started = time.monotonic()
    cells = [_cell(params, a) for a in attackers]
    games: list[list[tuple[np.ndarray, ...]]] = [[] for _ in cells]
    results: list[CellResult | None] = [None] * len(cells)
    timed_out = False
    last_batch = 0.0  # the wall time of the latest batch: the next one's estimate
    with progress_bar(show_progress) as bar:
        tasks = [bar.add_task(f"{name} vs {n}", total=stopping.max_episodes) for n, _, _ in cells]
        while not timed_out:
            todo = [i for i, r in enumerate(results) if r is None or not stopping.settled(r)]
            if not todo:
                break
            for i in todo:
                played = sum(len(g[0]) for g in games[i])
                if results[i] is not None and stopping.time_budget is not None:
                    if time.monotonic() - started + last_batch > stopping.time_budget:
                        timed_out = True
                        break
                name_a, idx, cell_params = cells[i]
                key = _cell_key(seed, idx)
                if games[i]:
                    key = jax.random.fold_in(key, len(games[i]))
                label = f"evaluating {name} vs {name_a} ({played} games played)"
                t0 = time.monotonic()

                def shown(done: int, i=i, played=played, label=label, t0=t0) -> None:
                    bar.update(tasks[i], completed=played + done)
                    _report(label, done, batch, t0)

                got = play(key, idx, cell_params, shown)
                last_batch = time.monotonic() - t0
                keep = min(batch, stopping.max_episodes - played)
                games[i].append(tuple(g[:keep] for g in got))
                joined = [np.concatenate(parts) for parts in zip(*games[i], strict=True)]
                results[i] = cell = _summary(name, name_a, *joined)
                if stopping.settled(cell):
                    bar.update(tasks[i], total=cell.episodes, completed=cell.episodes)
        for task, cell in zip(tasks, results, strict=True):
            if cell is not None:  # the bars end at the games each cell played
                bar.update(task, total=cell.episodes, completed=cell.episodes)
    return [r for r in results if r is not None], timed_out


def _cell(params: EnvParams, attacker: str | LearnedAttacker) -> tuple[str, int, EnvParams]:
    """``(name, index, params)`` of a cell's attacker."""
    if isinstance(attacker, LearnedAttacker):
        return attacker.name, learned_slot(params, 0), with_learned_attackers(params, [attacker])
    idx = params.models.index(attacker)
    return params.models.names[idx], idx, params


def _cell_key(seed: int, idx: int) -> jax.Array:
    return jax.random.fold_in(jax.random.key(seed), idx)


def _report(label: str, done: int, total: int, started: float) -> None:
    reporter = active_progress()
    if reporter is not None:
        reporter.task(label, done, total, "games", started)


def _batch_player(
    apply: Any, policy: Any, episodes: int, chunk: int, horizon: int
) -> Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``play(key, attacker index, params, shown) -> (returns, captures, lengths, mean
    idleness, worst idleness)`` of ``episodes`` games to their end; ``shown(finished
    games)`` after every chunk."""
    init, advance = make_episode_runner(apply, episodes, chunk)

    def play(key: jax.Array, idx: int, cell_params: EnvParams, shown: Callable[[int], None]):
        carry = init(key, idx, cell_params)
        for _ in range(0, horizon + cell_params.patrollers + chunk, chunk):
            carry = advance(carry, cell_params, policy)
            heartbeat()
            done = int(carry.done.sum())
            shown(done)
            if done == episodes:
                break
        duration = np.maximum(np.asarray(carry.duration, dtype=np.float64), 1e-12)
        return (
            np.asarray(carry.returns, dtype=np.float64),
            np.asarray(carry.captures),
            np.asarray(carry.lengths),
            np.asarray(carry.idle_area, dtype=np.float64) / duration,
            np.asarray(carry.worst_idle, dtype=np.float64),
        )

    return play


def _summary(
    name: str,
    name_a: str,
    returns: np.ndarray,
    captures: np.ndarray,
    lengths: np.ndarray,
    mean_idleness: np.ndarray,
    worst_idleness: np.ndarray,
) -> CellResult:
    episodes = len(returns)
    first = captures > 0
    return CellResult(
        patroller=name,
        attacker=name_a,
        episodes=episodes,
        mean_return=float(returns.mean()),
        stderr=float(returns.std(ddof=1) / np.sqrt(episodes)) if episodes > 1 else 0.0,
        mean_captures=float(np.mean(captures)),
        mean_length=float(np.mean(lengths)),
        first_catch_rate=float(np.mean(first)),
        captures_given_first=float(captures[first].mean()) if first.any() else 0.0,
        mean_idleness=float(np.mean(mean_idleness)),
        worst_idleness=float(np.mean(worst_idleness)),
    )
