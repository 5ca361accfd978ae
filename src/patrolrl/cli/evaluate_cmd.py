"""`patrolrl evaluate`: a patroller against attacker models, many games at once."""

from __future__ import annotations

import time

import typer
from rich.console import Console
from rich.table import Table

from patrolrl.cli.common import (
    DEADLINES_HELP,
    INSTANCE_HELP,
    INSTANCE_SEED_HELP,
    VERTICES_HELP,
    check_positive,
    print_json,
    resolve_game,
    stderr,
)
from patrolrl.errors import PatrolError
from patrolrl.experiments.evaluate import evaluate as run_evaluation
from patrolrl.game.attackers import attacker_index, attacker_names


def parse_attackers(text: str) -> list[str]:
    """``all`` or a comma-separated list of model names."""
    if text.lower() == "all":
        return attacker_names()
    names = [p.strip().upper() for p in text.split(",") if p.strip()]
    if not names:
        raise PatrolError("--attacker: give a model name or 'all'")
    for n in names:
        try:
            attacker_index(n)
        except PatrolError:
            choices = ", ".join(attacker_names())
            raise PatrolError(
                f"--attacker: unknown model {n!r} (choose from {choices} or all)"
            ) from None
    return names


def evaluate(
    instance: str | None = typer.Option(None, "--instance", help=INSTANCE_HELP),
    vertices: int | None = typer.Option(None, "--vertices", help=VERTICES_HELP),
    instance_seed: int = typer.Option(0, "--instance-seed", help=INSTANCE_SEED_HELP),
    deadlines: str = typer.Option("scaled", "--deadlines", help=DEADLINES_HELP),
    patroller: str = typer.Option(
        "mip", "--patroller", help="mip, random, or a training run directory."
    ),
    attacker: str = typer.Option(
        "all", "--attacker", help="MIA, AIA, MISA, SIA, MVA, PA, a comma list, or all."
    ),
    episodes: int = typer.Option(5000, "--episodes", help="Games per attacker."),
    seed: int = typer.Option(0, "--seed", help="Seed of the games."),
    greedy: bool = typer.Option(
        False, "--greedy", help="Learned patrollers: play the most likely action."
    ),
    horizon: int = typer.Option(1000, "--horizon", help="H, transitions before truncation."),
    capture_reward: float = typer.Option(5.0, "--capture-reward", help="Reward per capture."),
    failure_penalty: float = typer.Option(
        0.0, "--failure-penalty", help="Cost of a successful attack."
    ),
    as_json: bool = typer.Option(
        False, "--json", help="Print one JSON list, one object per attacker."
    ),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
) -> None:
    """Mean return (with standard error) of a patroller against each attacker model."""
    check_positive(episodes, "--episodes")
    check_positive(horizon, "--horizon")
    names = parse_attackers(attacker)
    spec, inst, params = resolve_game(
        patroller,
        greedy,
        instance,
        vertices,
        instance_seed,
        deadlines,
        names[0],
        capture_reward=capture_reward,
        failure_penalty=failure_penalty,
        horizon=horizon,
    )
    label = spec.name
    start = time.perf_counter()
    cells = run_evaluation(spec, params, names, episodes, seed, name=label, show_progress=progress)
    wall = time.perf_counter() - start
    if as_json:
        print_json([c.as_dict() for c in cells])
        return
    table = Table(title=f"{label} on {inst.name}, {episodes} games per attacker, seed {seed}")
    for col in ("attacker", "mean return", "± s.e.", "captures", "length"):
        table.add_column(col, justify="right")
    for c in cells:
        table.add_row(
            c.attacker,
            f"{c.mean_return:.2f}",
            f"{c.stderr:.2f}",
            f"{c.mean_captures:.2f}",
            f"{c.mean_length:.1f}",
        )
    Console().print(table)
    stderr(f"{len(cells) * episodes} games in {wall:.1f} s")
