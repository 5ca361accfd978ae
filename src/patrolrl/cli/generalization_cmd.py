"""`patrolrl reproduce generalization`: rows of patrollers against the six and the unseen
suite, each column normalized by a specialist on its attacker
(:mod:`patrolrl.experiments.generalization`)."""

from __future__ import annotations

from pathlib import Path

import typer

from patrolrl.cli.attackers_files import ATTACKERS_FILE_OPTION, load_attackers_files
from patrolrl.cli.common import (
    EPISODES_OPTION,
    PROGRESS_EVERY_OPTION,
    PROGRESS_OPTION,
    QUICK_OPTION,
    SEED_OPTION,
    SPECIALIST_STEPS_OPTION,
    WATCHDOG_OPTION,
    check_given_positive,
    command_line,
    interrupted,
    parse_runs,
    report,
    text_progress,
    watch,
)

ROW_NAMES = (
    "paper-DR, DR-PPO, DR-particles, DR-family-particles, DR-priority-pairs, DR-worst-priority, "
    "DR-worst-priority-pairs, GRU-belief, GRU-family"
)


def generalization(
    out: Path = typer.Option(..., "--out", help="Directory for the tables, runs and cells."),
    vertices: int = typer.Option(10, "--vertices", help="Vertices of the generated instance."),
    instance_seed: int = typer.Option(0, "--instance-seed", help="Seed of the instance."),
    rows: str = typer.Option(
        "DR-PPO,DR-family-particles",
        "--rows",
        help=f"The DR variants to train, a comma list of {ROW_NAMES}; 'none' for none.",
    ),
    run: list[str] = typer.Option(
        [], "--run", help="NAME=RUN_DIR: a row from a run trained elsewhere (repeatable)."
    ),
    attackers: str | None = typer.Option(
        None,
        "--attackers",
        help="A comma list of the columns (default: the six and the unseen suite).",
    ),
    attackers_file: list[Path] = ATTACKERS_FILE_OPTION,
    dr_steps: int | None = typer.Option(
        None, "--dr-steps", help="Env steps of each row's run (default 24M)."
    ),
    leave_one_out: str = typer.Option(
        "",
        "--leave-one-out",
        help="Models of the six to hold out ('all' for the six): for each, DR-PPO's settings "
        "trained without it (--dr-steps), played against it and normalized by its specialist.",
    ),
    leave_one_out_rows: str = typer.Option(
        "DR-PPO",
        "--leave-one-out-rows",
        help=f"The DR variants whose settings --leave-one-out trains, a comma list of {ROW_NAMES}.",
    ),
    steps: int | None = SPECIALIST_STEPS_OPTION,
    episodes: int | None = EPISODES_OPTION,
    seed: int = SEED_OPTION,
    quick: bool = QUICK_OPTION,
    progress: bool = PROGRESS_OPTION,
    progress_every: float = PROGRESS_EVERY_OPTION,
    watchdog: float | None = WATCHDOG_OPTION,
) -> None:
    """Generalization: DR variants, runs of your own and MI-P against the six models and the
    suite of unseen attackers, each column normalized by a specialist trained on its attacker
    (with the last-capture block and a belief that knows its rule). Writes
    generalization.csv, generalization_normalized.csv, generalization.md and summary.json;
    running it again resumes."""
    check_given_positive(
        (dr_steps, "--dr-steps"), (steps, "--specialist-steps"), (episodes, "--episodes")
    )
    load_attackers_files(attackers_file)  # before the runs that name their models are read
    names = [] if rows.strip().lower() == "none" else [r.strip() for r in rows.split(",") if r]
    runs = parse_runs(run)
    lines = text_progress(progress, progress_every)
    watch(watchdog)  # a restart reruns the same command, which resumes
    from patrolrl.choices import split_attackers
    from patrolrl.experiments.generalization import reproduce_generalization
    from patrolrl.experiments.tables import MODELS

    columns = split_attackers(attackers) if attackers else None
    held_out = (
        list(MODELS) if leave_one_out.strip().lower() == "all" else split_attackers(leave_one_out)
    )
    try:
        with lines:
            record = reproduce_generalization(
                out,
                vertices,
                instance_seed,
                rows=names,
                runs=runs,
                columns=columns,
                quick=quick,
                seed=seed,
                steps=steps,
                dr_steps=dr_steps,
                episodes=episodes,
                leave_one_out=held_out,
                leave_one_out_rows=[r.strip() for r in leave_one_out_rows.split(",") if r.strip()],
                show_progress=progress,
                command=command_line(),
            )
    except KeyboardInterrupt:
        raise interrupted() from None
    report(out / "generalization.md", record)
