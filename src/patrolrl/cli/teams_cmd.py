"""`patrolrl reproduce teams`: the team baselines on maps and generated instances, for
several team sizes (:mod:`patrolrl.experiments.teams`)."""

from __future__ import annotations

from pathlib import Path

import typer

from patrolrl.cli.common import (
    PROGRESS_EVERY_OPTION,
    PROGRESS_OPTION,
    SEED_OPTION,
    check_positive,
    command_line,
    interrupted,
    parse_runs,
    parse_seeds,
    report,
    text_progress,
)
from patrolrl.errors import PatrolError


def teams(
    out: Path = typer.Option(..., "--out", help="Directory for the tables, figure and cells."),
    instances: str = typer.Option(
        "maps,20|50:0",
        "--instances",
        help="The instance set (as train --instances takes it): maps is every bundled map, "
        "SIZES:SEEDS generates instances.",
    ),
    sizes: str = typer.Option(
        "1,2,4,8", "--patrollers", help="Team sizes N, a comma list of numbers or ranges."
    ),
    strategies: str = typer.Option(
        "mip,hcr,cyclic",
        "--strategies",
        help="Team baselines, a comma list of mip, hcr, cyclic; none for none.",
    ),
    run: list[str] = typer.Option(
        [],
        "--run",
        help="NAME=RUN_DIR: a learned team (or one-patroller run) as one more strategy, played "
        "where it can: a team in teams of 2 or more, an MLP on instances of its size "
        "(repeatable). A NAME given again is one strategy trained at each size: at each N, "
        "its run trained in a team of N plays (a one-patroller run at N = 1).",
    ),
    train_steps: int | None = typer.Option(
        None,
        "--train-steps",
        help="Also train the strategy 'learned' on every instance and N, this many steps each "
        "(DR over the six at the recommended settings; N = 1 trains alone), in OUT/runs; a "
        "rerun keeps finished runs and resumes the others.",
    ),
    train_config: Path | None = typer.Option(
        None,
        "--train-config",
        help="A settings file (as train --config takes it) for the runs of --train-steps.",
    ),
    episodes: int = typer.Option(500, "--episodes", help="Games per cell."),
    horizon: int = typer.Option(
        1000, "--horizon", help="H: a game ends after H arrivals of the whole team."
    ),
    per_patroller: bool = typer.Option(
        False,
        "--per-patroller",
        help="H counts each patroller's arrivals: a team of N plays H x N, so every size plays "
        "about as long (also for --train-steps' runs).",
    ),
    seed: int = SEED_OPTION,
    quick: bool = typer.Option(
        False, "--quick", help="A smoke test: one map, N = 1 and 2, 20 games per cell."
    ),
    progress: bool = PROGRESS_OPTION,
    progress_every: float = PROGRESS_EVERY_OPTION,
) -> None:
    """The team baselines (MI-P team, HCR, Cyclic), and learned teams (--run), for each team
    size N on every instance of a set: the return against the six models and the idleness
    with no attacker. Writes teams.csv, teams.md, teams.png and summary.json; running it
    again resumes."""
    from patrolrl.patrollers import TEAM_BASELINES

    check_positive(episodes, "--episodes")
    check_positive(horizon, "--horizon")
    names = [
        s.strip().lower() for s in strategies.split(",") if s.strip().lower() not in ("", "none")
    ]
    for name in names:
        if name not in TEAM_BASELINES:
            raise PatrolError(
                f"--strategies: {name!r} is not a team strategy ({', '.join(TEAM_BASELINES)})"
            )
    runs = parse_runs(run, repeat=True)
    if not names and not runs and train_steps is None:
        raise PatrolError(
            "--strategies: give at least one of " + ", ".join(TEAM_BASELINES) + ", or --run "
            "or --train-steps"
        )
    team_sizes = parse_seeds(sizes, "--patrollers")
    if any(n < 1 for n in team_sizes):
        raise PatrolError(f"--patrollers: team sizes must be >= 1, got {sizes!r}")
    if quick:
        instances, team_sizes, episodes = "grid", [1, 2], 20
    base = None
    if train_steps is not None:
        check_positive(train_steps, "--train-steps")
        from patrolrl.training.config import TrainConfig
        from patrolrl.training.config_files import load_config_file

        try:
            settings = load_config_file(train_config) if train_config else None
        except PatrolError as exc:  # the file's own option, named as this command names it
            raise PatrolError(str(exc).replace("--config:", "--train-config:", 1)) from None
        base = None if settings is None else TrainConfig.from_dict(settings, "--train-config")
    elif train_config is not None:
        raise PatrolError("--train-config: give --train-steps too (it sets the trained runs)")
    from patrolrl.experiments.teams import reproduce_teams

    try:
        with text_progress(progress, progress_every):
            record = reproduce_teams(
                out,
                instances,
                team_sizes,
                names,
                episodes=episodes,
                seed=seed,
                show_progress=progress,
                command=command_line(),
                runs=runs,
                train_steps=train_steps,
                train_config=base,
                horizon=horizon,
                per_patroller=per_patroller,
            )
    except KeyboardInterrupt:
        raise interrupted() from None
    report(out / "teams.md", record)
