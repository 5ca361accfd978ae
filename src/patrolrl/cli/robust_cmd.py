"""`patrolrl robust`: a patroller that is hard to exploit, by PSRO over patrollers and attackers."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from patrolrl.cli.common import (
    DEADLINES_HELP,
    INSTANCE_HELP,
    INSTANCE_SEED_HELP,
    VERTICES_HELP,
    check_positive,
    command_line,
    print_json,
    resolve_instance,
    stderr,
    watch_resuming,
)
from patrolrl.errors import PatrolError


def robust(
    out: Path = typer.Option(..., "--out", help="Directory of the run (robust.csv, final/)."),
    rounds: int = typer.Option(3, "--rounds", help="PSRO rounds (each adds a patroller)."),
    steps_per_round: int = typer.Option(
        4_000_000, "--steps-per-round", help="Env steps of each best-response patroller."
    ),
    attacker_steps: int = typer.Option(
        200_000, "--attacker-steps", help="Decisions of each best-response attacker."
    ),
    episodes: int = typer.Option(1000, "--episodes", help="Games per payoff cell."),
    sees: str = typer.Option(
        "all", "--attacker-sees", help="What learned attackers read: all or static."
    ),
    instance: str | None = typer.Option(None, "--instance", help=INSTANCE_HELP),
    vertices: int | None = typer.Option(None, "--vertices", help=VERTICES_HELP),
    instance_seed: int = typer.Option(0, "--instance-seed", help=INSTANCE_SEED_HELP),
    deadlines: str = typer.Option("scaled", "--deadlines", help=DEADLINES_HELP),
    seed: int = typer.Option(0, "--seed", help="Seed of the trainings and the games."),
    quick: bool = typer.Option(False, "--quick", help="A smoke-test network batch."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out."),
    as_json: bool = typer.Option(False, "--json", help="Print the rounds as JSON."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
    watchdog: float | None = typer.Option(None, "--watchdog", help="See `patrolrl train`."),
) -> None:
    """PSRO (double oracle): train a patroller that is hard to exploit.

    Alternates best-response patrollers and attackers, and solves the zero-sum meta-game
    between them by linear programming. Writes robust.csv (per round: the meta-game's
    value and the meta-strategy's return against a fresh best response), robust.png,
    payoffs.json, and final/ (the final meta-strategy, usable wherever a run directory is).
    """
    from patrolrl.adversaries.learned import sight_mask
    from patrolrl.adversaries.train import AttackerConfig
    from patrolrl.experiments.robust import Robust, RobustConfig, patroller_config

    for value, option in (
        (rounds, "--rounds"),
        (steps_per_round, "--steps-per-round"),
        (attacker_steps, "--attacker-steps"),
        (episodes, "--episodes"),
    ):
        check_positive(value, option)
    sight_mask(1, sees)
    if out.exists() and not out.is_dir():
        raise PatrolError(f"--out: {out} is not a directory")
    state = out / "robust.json"
    if state.exists() and not resume:
        raise PatrolError(f"--out: {out} already holds a robust run; use --resume")
    config = RobustConfig(rounds, steps_per_round, attacker_steps, episodes, sees, seed)
    if state.exists():
        saved = (
            json.loads((out / "run.json").read_text()).get("config", {})
            if (out / "run.json").exists()
            else {}
        )
        if saved and saved != config.__dict__:
            raise PatrolError(f"--resume: {out} was started with other settings: {saved}")
    inst = resolve_instance(instance, vertices, instance_seed, deadlines=deadlines)
    acfg = AttackerConfig(total_steps=attacker_steps, sees=sees)
    if quick:
        acfg = AttackerConfig(total_steps=attacker_steps, sees=sees, num_envs=32, num_steps=8)
    watch_resuming(watchdog)
    result = Robust(
        inst,
        out,
        config,
        patroller_config(steps_per_round, quick),
        acfg.validate(),
        show_progress=progress,
        command=command_line(),
    ).run()
    if as_json:
        print_json(result)
        return
    table = Table(title=f"PSRO on {inst.name}")
    for col in ("round", "patrollers", "meta value", "vs best response"):
        table.add_column(col, justify="right")
    for r in result["rounds"]:
        table.add_row(
            str(r["round"]),
            str(r["patrollers"]),
            f"{r['meta_value']:.2f}",
            f"{r['vs_best_response']:.2f}",
        )
    Console().print(table)
    stderr(f"robust.csv and the final patroller ({result['final']}) in {out}")


def register(app: typer.Typer) -> None:
    app.command("robust")(robust)
