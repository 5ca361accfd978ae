"""`patrolrl evaluate`: a patroller against attacker models, many games at once."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import typer

from patrolrl.choices import split_attackers
from patrolrl.cli.attackers_files import ATTACKERS_FILE_OPTION, load_attackers_files
from patrolrl.cli.common import (
    ATTACKER_MODELS,
    DEADLINES_HELP,
    INSTANCE_HELP,
    INSTANCE_SEED_HELP,
    PASSED_ON,
    PATROLLER_HELP,
    PATROLLERS_HELP,
    PROGRESS_EVERY_HELP,
    VERTICES_HELP,
    ZOO_RULES,
    check_attackers,
    check_instance_args,
    check_patroller,
    check_positive,
    print_json,
    resolve_game,
    stderr,
    team_label,
    text_progress,
)
from patrolrl.errors import PatrolError

AUTO = "auto"
EPISODES_HELP = (
    "Games per attacker: a number, or auto (the default): batches of --batch games, a round "
    "over the attackers at a time, until every cell's standard error is at most "
    "--tolerance x max(|mean return|, --capture-reward), or it has --max-episodes games, "
    "or --time-budget seconds have passed (then the cells keep the games played; the table "
    "gives each cell's count). A number plays exactly that many, all at once."
)


def parse_attackers(text: str, registered: list[str] | None = None) -> list[str]:
    """``all`` (the six, or every model of ``registered``) or a comma-separated list of
    model names, members of the scoring family (``score:...``, ``family``), ``priority``,
    ``zoo`` (the unseen suite, :mod:`patrolrl.adversaries.zoo`) and the suite's attackers
    by name (which registers them)."""
    if text.strip().lower() == "all":
        return list(registered or ATTACKER_MODELS)
    if registered is None:
        check_attackers(text, "--attacker", groups=("all", "zoo"))
    names = split_attackers(text)
    if any(n.lower() == "zoo" or n.upper() in ZOO_RULES for n in names):
        from patrolrl.adversaries.zoo import zoo

        suite = zoo()
        names = [m for n in names for m in (suite if n.lower() == "zoo" else [n])]
    for n in names:
        if registered is not None and ":" not in n and n.lower() not in PASSED_ON:
            if n.upper() not in registered and n.upper() not in ZOO_RULES:
                choices = ", ".join([*registered, "all", "family", "priority", "zoo", "score:..."])
                raise PatrolError(
                    f"--attacker: unknown model {n.upper()!r} (choose from {choices})"
                )
    return [n if ":" in n else n.upper() for n in names]


def parse_episodes(text: str) -> int | None:
    """``--episodes``: a number of games (>= 1), or None for ``auto``."""
    if text.strip().lower() == AUTO:
        return None
    try:
        value = int(text)
    except ValueError:
        raise PatrolError(f"--episodes: expected a number of games or auto, got {text!r}") from None
    return check_positive(value, "--episodes")


def evaluate(
    instance: str | None = typer.Option(None, "--instance", help=INSTANCE_HELP),
    vertices: int | None = typer.Option(None, "--vertices", help=VERTICES_HELP),
    instance_seed: int = typer.Option(0, "--instance-seed", help=INSTANCE_SEED_HELP),
    deadlines: str = typer.Option("scaled", "--deadlines", help=DEADLINES_HELP),
    patroller: str = typer.Option("mip", "--patroller", help=PATROLLER_HELP),
    patrollers: int | None = typer.Option(None, "--patrollers", help=PATROLLERS_HELP),
    attacker: str = typer.Option(
        "all",
        "--attacker",
        help=f"{', '.join(ATTACKER_MODELS)}, a member of the scoring family "
        "(score:idle=W,avg=W,value=W,pref=W,subset=yes|no,beta=B|inf,occupied=avoid|wait), "
        "family (a member drawn per game), priority (an intruder with a favourite vertex "
        "and a fallback, drawn per game), a model of --attackers-file, a comma list, all, "
        "zoo (the suite of attackers no patroller trains against; or one of it by name, "
        "e.g. Z-LEAST), or none (no attacker: "
        "the idleness metrics alone, over --horizon transitions).",
    ),
    attackers_file: list[Path] = ATTACKERS_FILE_OPTION,
    episodes: str = typer.Option(AUTO, "--episodes", help=EPISODES_HELP),
    tolerance: float = typer.Option(
        0.05, "--tolerance", help="--episodes auto: the target standard error, relative."
    ),
    max_episodes: int = typer.Option(
        5000, "--max-episodes", help="--episodes auto: the most games per attacker."
    ),
    time_budget: float = typer.Option(
        60.0,
        "--time-budget",
        help="--episodes auto: seconds after which no new batch starts (compiling included; "
        "every attacker plays one batch); 0: no limit.",
    ),
    batch: int = typer.Option(64, "--batch", help="--episodes auto: games per batch."),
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
    progress_every: float = typer.Option(30.0, "--progress-every", help=PROGRESS_EVERY_HELP),
) -> None:
    """Mean return (with standard error) of a patroller or a team against each attacker model.

    Each cell also gives the idleness metrics: the time average of the mean idleness over
    vertices, and the worst idleness at any arrival, each averaged over the games."""
    games = parse_episodes(episodes)
    if games is None:
        if not tolerance >= 0:
            raise PatrolError(f"--tolerance: must be >= 0, got {tolerance:g}")
        check_positive(max_episodes, "--max-episodes")
        if batch < 2:
            raise PatrolError(f"--batch: must be >= 2 games, got {batch}")
        if not time_budget >= 0:
            raise PatrolError(f"--time-budget: must be >= 0 seconds, got {time_budget:g}")
    check_positive(horizon, "--horizon")
    if attackers_file:
        from patrolrl.game.attackers import attacker_names

        load_attackers_files(attackers_file)
        names = parse_attackers(attacker, attacker_names())
    else:
        names = parse_attackers(attacker)
    check_patroller(patroller)
    check_instance_args(instance, vertices, deadlines)
    with text_progress(progress, progress_every):
        _evaluate(
            patroller,
            greedy,
            instance,
            vertices,
            instance_seed,
            deadlines,
            names,
            games,
            seed,
            as_json,
            progress,
            {
                "tolerance": tolerance,
                "max_episodes": max_episodes,
                "time_budget": time_budget or None,
                "batch": batch,
                "scale": abs(capture_reward),
            },
            capture_reward=capture_reward,
            failure_penalty=failure_penalty,
            horizon=horizon,
            patrollers=patrollers,
        )


def _evaluate(
    patroller: str,
    greedy: bool,
    instance: str | None,
    vertices: int | None,
    instance_seed: int,
    deadlines: str,
    names: list[str],
    games: int | None,
    seed: int,
    as_json: bool,
    progress: bool,
    stopping: dict[str, Any],
    **game_options: Any,
) -> None:
    from rich.console import Console
    from rich.table import Table

    from patrolrl.experiments.evaluate import Stopping, evaluate_until
    from patrolrl.experiments.evaluate import evaluate as run_evaluation

    spec, inst, params = resolve_game(
        patroller, greedy, instance, vertices, instance_seed, deadlines, names, **game_options
    )
    label = team_label(spec.name, params.patrollers)
    start = time.perf_counter()
    timed_out = False
    if games is None:
        rule = Stopping(**stopping)
        cells, timed_out = evaluate_until(
            spec, params, names, rule, seed, name=label, show_progress=progress
        )
        title = (
            f"{label} on {inst.name}, seed {seed}: games until the standard error is within "
            f"{100 * rule.tolerance:g}%"
        )
    else:
        cells = run_evaluation(spec, params, names, games, seed, name=label, show_progress=progress)
        title = f"{label} on {inst.name}, {games} games per attacker, seed {seed}"
    wall = time.perf_counter() - start
    if timed_out:
        stderr(
            f"stopped at the time budget ({stopping['time_budget']:g} s) before every cell's "
            "standard error was within the tolerance: --time-budget or --episodes N plays more"
        )
    if as_json:
        print_json([c.as_dict() for c in cells])
    else:
        table = Table(title=title)
        columns = [
            "attacker",
            "mean return",
            "± s.e.",
            "captures",
            "length",
            "mean idle",
            "worst idle",
        ]
        for col in columns + (["games"] if games is None else []):
            table.add_column(col, justify="right")
        for c in cells:
            row = [
                c.attacker,
                f"{c.mean_return:.2f}",
                f"{c.stderr:.2f}",
                f"{c.mean_captures:.2f}",
                f"{c.mean_length:.1f}",
                f"{c.mean_idleness:.1f}",
                f"{c.worst_idleness:.1f}",
            ]
            table.add_row(*row, *([str(c.episodes)] if games is None else []))
        Console().print(table)
    stderr(f"{sum(c.episodes for c in cells)} games in {wall:.1f} s")
