"""`patrolrl reproduce robustness`: the recommended DR patroller on new generated instances,
beside MI-P, normalized by specialists on a sample of them
(:mod:`patrolrl.experiments.robustness`)."""

from __future__ import annotations

from pathlib import Path

import typer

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
    parse_seeds,
    report,
    text_progress,
    watch,
)
from patrolrl.errors import PatrolError


def robustness(
    out: Path = typer.Option(..., "--out", help="Directory for the tables, runs and cells."),
    instance_seeds: str = typer.Option(
        "100-119",
        "--instance-seeds",
        help="Seeds of the generated instances, a comma list of seeds or ranges.",
    ),
    vertices: int = typer.Option(10, "--vertices", help="Vertices of each instance."),
    sample: int = typer.Option(
        4, "--sample", help="How many instances (the first seeds) get a specialist per model."
    ),
    dr_mode: str | None = typer.Option(
        None, "--dr-mode", help="The DR patroller's --dr-mode (default: train's)."
    ),
    dr_temperature: float | None = typer.Option(
        None,
        "--dr-temperature",
        help="The DR patroller's --dr-temperature: how hard adaptive or regret weights tilt "
        "(default: train's).",
    ),
    reward_signal: str | None = typer.Option(
        None,
        "--reward-signal",
        help="The DR patroller's reward signal (sampled or expected; default: train's).",
    ),
    dr_steps: int | None = typer.Option(
        None, "--dr-steps", help="Env steps of each DR run (default: train --attacker dr's)."
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        help="JSON file of the DR patroller's settings over train --attacker dr's, e.g. "
        '{"policy": "gru"} (a run\'s config.json works; its steps and seed are this '
        "command's --dr-steps and --seed; --dr-mode, --dr-temperature and --reward-signal "
        "go over it).",
    ),
    attackers: str | None = typer.Option(
        None,
        "--attackers",
        help="The columns, a comma list of the six (default: all six); the DR patroller "
        "still trains against all six.",
    ),
    steps: int | None = SPECIALIST_STEPS_OPTION,
    episodes: int | None = EPISODES_OPTION,
    seed: int = SEED_OPTION,
    quick: bool = QUICK_OPTION,
    progress: bool = PROGRESS_OPTION,
    progress_every: float = PROGRESS_EVERY_OPTION,
    watchdog: float | None = WATCHDOG_OPTION,
) -> None:
    """The recommended DR patroller (train --attacker dr) on generated instances no default
    was chosen on, against the six models, beside MI-P; each column normalized by a
    specialist on a sample of the instances. Writes robustness.csv, mip.csv,
    specialists.csv, robustness_normalized.csv, robustness.md and summary.json; running it
    again resumes."""
    check_given_positive(
        (dr_steps, "--dr-steps"), (steps, "--specialist-steps"), (episodes, "--episodes")
    )
    if vertices < 2:
        raise PatrolError(f"--vertices: must be >= 2, got {vertices}")
    if sample < 0:
        raise PatrolError(f"--sample: must be >= 0, got {sample}")
    from patrolrl.choices import DR_MODES, REWARD_SIGNALS, check_choice, split_attackers
    from patrolrl.training.config_files import load_config_file

    # --dr-steps, --seed and its instances are the command's own
    settings = load_config_file(config, ("total_steps", "seed", "instances"))
    if dr_mode is not None:
        settings["dr_mode"] = check_choice(dr_mode, DR_MODES, "--dr-mode")
    if dr_temperature is not None:
        settings["adaptive_temperature"] = dr_temperature
    if reward_signal is not None:
        settings["reward_signal"] = check_choice(reward_signal, REWARD_SIGNALS, "--reward-signal")
    seeds = parse_seeds(instance_seeds)
    lines = text_progress(progress, progress_every)
    watch(watchdog)  # a restart reruns the same command, which resumes
    from patrolrl.experiments.robustness import reproduce_robustness
    from patrolrl.experiments.tables import MODELS

    columns = split_attackers(attackers) if attackers else list(MODELS)

    try:
        with lines:
            record = reproduce_robustness(
                out,
                seeds,
                vertices,
                sample=sample,
                settings=settings,
                quick=quick,
                seed=seed,
                dr_steps=dr_steps,
                specialist_steps=steps,
                episodes=episodes,
                columns=columns,
                show_progress=progress,
                command=command_line(),
            )
    except KeyboardInterrupt:
        raise interrupted() from None
    report(out / "robustness.md", record)
