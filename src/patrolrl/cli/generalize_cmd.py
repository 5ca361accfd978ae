"""`patrolrl generalize`: train one graph network across instances, test it zero-shot."""

from __future__ import annotations

from pathlib import Path

import typer

from patrolrl.cli.common import check_positive, print_json, stderr, watch

SET_HELP = (
    "A set of instances: SIZES:SEEDS (e.g. 10:100-109, 20|50:7), maps (the bundled maps), "
    "files or map names, joined by commas."
)


def generalize(
    train: str = typer.Option(..., "--train", help=f"Training set. {SET_HELP}"),
    test: str = typer.Option(..., "--test", help=f"Test set. {SET_HELP}"),
    out: Path = typer.Option(..., "--out", help="Output directory (resumes what is there)."),
    steps: int = typer.Option(
        8_000_000, "--steps", help="Env steps of the graph network, and of each per-instance MLP."
    ),
    episodes: int = typer.Option(1000, "--episodes", help="Games per (patroller, attacker) cell."),
    mlp_max_vertices: int = typer.Option(
        50,
        "--mlp-max-vertices",
        help="Train the per-instance MLP on test instances of at most this many vertices.",
    ),
    mlp_instances: str | None = typer.Option(
        None,
        "--mlp-instances",
        help="Train the per-instance MLP only on these test instances (a set, as --test).",
    ),
    targets: bool = typer.Option(
        True,
        "--targets/--no-targets",
        help="The graph network's targets block (see train; on by default here).",
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        help="JSON file of the graph network's settings over the DR defaults, e.g. "
        '{"gnn_width": 64} (a run\'s config.json works; its policy, instances, steps, '
        "seed and targets are this command's).",
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the trainings and the games."),
    quick: bool = typer.Option(False, "--quick", help="A smoke-test network batch."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
    watchdog: float | None = typer.Option(None, "--watchdog", help="See `patrolrl train`."),
) -> None:
    """Train one GNN patroller on --train and evaluate it zero-shot on every --test instance.

    Beside it on each test instance: MI-P, and an MLP trained on that instance alone with the
    same budget. Writes generalize.csv, generalize.md and generalize.png (return against graph
    size); running the same command again resumes or skips what is done.
    """
    from patrolrl.experiments.generalize import GeneralizeConfig, run_generalize
    from patrolrl.instances.sets import parse_instance_set
    from patrolrl.training.config_files import load_config_file

    check_positive(steps, "--steps")
    check_positive(episodes, "--episodes")
    parse_instance_set(train)  # bad sets fail here, before any work
    parse_instance_set(test)
    if mlp_instances:
        parse_instance_set(mlp_instances)
    own = ("policy", "instances", "total_steps", "seed", "init", "targets")  # its options
    settings = load_config_file(config, own)
    watch(watchdog)  # the same command again resumes
    cfg = GeneralizeConfig(
        train=train,
        test=test,
        steps=steps,
        episodes=episodes,
        seed=seed,
        mlp_max_vertices=mlp_max_vertices,
        mlp_instances=mlp_instances or "",
        targets=targets,
        quick=quick,
        gnn_settings=settings,
    )
    cfg.network_config("gnn", train)  # bad settings fail here, before any work
    summary = run_generalize(cfg, out, show_progress=progress)
    if as_json:
        print_json(summary)
    else:
        stderr((out / "generalize.md").read_text())


def register(app: typer.Typer) -> None:
    app.command("generalize")(generalize)
