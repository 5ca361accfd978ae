"""`patrolrl reproduce table1|ablation`: the paper's experiments, one command each."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer

from patrolrl.cli.common import WATCHDOG_HELP, check_positive, stderr, watch
from patrolrl.errors import PatrolError

app = typer.Typer(help="Reproduce the paper's tables and figures.", no_args_is_help=True)


def _seeds(text: str, option: str = "--instance-seeds") -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise PatrolError(
            f"{option}: expected integers separated by commas, got {text!r}"
        ) from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise PatrolError(f"{option}: give distinct seeds, e.g. 0,1,2")
    return seeds


def _command() -> str:
    return "patrolrl " + " ".join(shlex.quote(a) for a in sys.argv[1:])


@app.command("table1")
def table1(
    out: Path = typer.Option(..., "--out", help="Directory for the tables, figures and runs."),
    vertices: int = typer.Option(10, "--vertices", help="Vertices of the generated instance."),
    instance_seed: int = typer.Option(0, "--instance-seed", help="Seed of the instance."),
    instance_seeds: str | None = typer.Option(
        None, "--instance-seeds", help="Several instances, e.g. 0,1,2: mean ± sd of every cell."
    ),
    steps: int | None = typer.Option(
        None, "--steps", help="Env steps per specialist (default 4M)."
    ),
    dr_steps: int | None = typer.Option(
        None, "--dr-steps", help="Env steps per DR run (default 16M)."
    ),
    episodes: int | None = typer.Option(None, "--episodes", help="Games per cell (default 5000)."),
    br_steps: int | None = typer.Option(
        None,
        "--br-steps",
        help="Decisions of each row's best-response attacker, the BR column (default 400k).",
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of training and evaluation."),
    quick: bool = typer.Option(
        False, "--quick", help="A tiny budget: a smoke test of the pipeline."
    ),
    use_ray: bool = typer.Option(
        False, "--ray", help="Run each instance as a Ray task (pip install -e '.[ray]')."
    ),
    address: str | None = typer.Option(
        None, "--address", help="With --ray: an existing Ray cluster (default: a local Ray)."
    ),
    skip: str | None = typer.Option(
        None,
        "--skip",
        help="Parts to leave out, comma-separated: BR (the best-response column) and any row "
        "but the specialists, MI-P and DR-PPO, e.g. BR,DR-PPO-distilled.",
    ),
    specialist_obs: str = typer.Option(
        "dr",
        "--specialist-obs",
        help="The specialists' observation: dr (DR-PPO's, with its last-capture and belief "
        "blocks, so rows compare on one footing) or paper (the paper's state).",
    ),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
    watchdog: float | None = typer.Option(None, "--watchdog", help=WATCHDOG_HELP),
) -> None:
    """Table I and II, Fig. 2 and a heatmap: 6 specialists, the DR variants and MI-P."""
    from patrolrl.experiments.reproduce import reproduce_table1

    for value, name in (
        (steps, "--steps"),
        (dr_steps, "--dr-steps"),
        (episodes, "--episodes"),
        (br_steps, "--br-steps"),
    ):
        if value is not None:
            check_positive(value, name)
    seeds = _seeds(instance_seeds) if instance_seeds is not None else [instance_seed]
    if address is not None and not use_ray:
        raise PatrolError("--address: only with --ray")
    if use_ray:
        from patrolrl.integrations.ray_tune import require_ray

        require_ray()  # the tasks retry a lost worker; the watchdog watches in-process work
    else:
        watch(watchdog)  # a restart reruns the same command, which resumes
    try:
        res = reproduce_table1(
            out,
            vertices,
            seeds,
            steps,
            dr_steps,
            episodes,
            quick,
            seed,
            show_progress=progress,
            command=_command(),
            br_steps=br_steps,
            use_ray=use_ray,
            ray_address=address,
            skip=[p.strip() for p in skip.split(",") if p.strip()] if skip else (),
            specialist_obs=specialist_obs,
        )
    except KeyboardInterrupt:
        stderr("interrupted: finished trainings are kept; rerun the same command to continue")
        raise typer.Exit(130) from None
    first = out if len(seeds) == 1 else out / f"instance_seed_{seeds[0]}"
    typer.echo((first / "table1.md").read_text())
    typer.echo((first / "table2.md").read_text())
    stderr(f"wrote {out} in {res['wall_seconds']:.0f} s")


@app.command("ablation")
def ablation(
    out: Path = typer.Option(..., "--out", help="Directory for the CSV, figures and runs."),
    vertices: int = typer.Option(10, "--vertices", help="Vertices of the generated instance."),
    instance_seed: int = typer.Option(0, "--instance-seed", help="Seed of the instance."),
    steps: int | None = typer.Option(None, "--steps", help="Env steps per run (default 3M)."),
    episodes: int | None = typer.Option(
        None, "--episodes", help="Games per evaluation (default 5000)."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of training and evaluation."),
    quick: bool = typer.Option(False, "--quick", help="A tiny budget: a smoke test."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
    watchdog: float | None = typer.Option(None, "--watchdog", help=WATCHDOG_HELP),
) -> None:
    """The state ablation (Fig. 3 and 4): full state, no history, no idleness; vs MIA and PA."""
    from patrolrl.experiments.reproduce import reproduce_ablation

    for value, name in ((steps, "--steps"), (episodes, "--episodes")):
        if value is not None:
            check_positive(value, name)
    watch(watchdog)  # a restart reruns the same command, which resumes
    try:
        run = reproduce_ablation(
            out,
            vertices,
            instance_seed,
            steps=steps,
            episodes=episodes,
            quick=quick,
            seed=seed,
            show_progress=progress,
            command=_command(),
        )
    except KeyboardInterrupt:
        stderr("interrupted: finished trainings are kept; rerun the same command to continue")
        raise typer.Exit(130) from None
    typer.echo((out / "ablation.csv").read_text())
    stderr(f"wrote {out} in {run['wall_seconds']:.0f} s")


@app.command("dr-ablation")
def dr_ablation(
    out: Path = typer.Option(..., "--out", help="Directory for the tables, curves and runs."),
    instance_seeds: str = typer.Option("0", "--instance-seeds", help="Instances, e.g. 0,1,2."),
    seeds: str = typer.Option("0", "--seeds", help="Training seeds per variant, e.g. 0,1."),
    steps: int = typer.Option(8_000_000, "--steps", help="Env steps of each variant's run."),
    specialist_steps: int = typer.Option(
        4_000_000, "--specialist-steps", help="Env steps of each specialist (the reference)."
    ),
    episodes: int = typer.Option(1000, "--episodes", help="Games per cell."),
    variants: str | None = typer.Option(
        None, "--variants", help="A comma list of variants (default: all; see --help)."
    ),
    vertices: int = typer.Option(10, "--vertices", help="Vertices of the generated instances."),
    quick: bool = typer.Option(False, "--quick", help="A smoke-test network batch."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
    watchdog: float | None = typer.Option(None, "--watchdog", help=WATCHDOG_HELP),
) -> None:
    """The DR ablation: every DR variant at one budget, scored by its worst normalized return.

    Variants: paper, balanced, balanced+last-capture, belief (the default), belief+regret,
    gru+last-capture, gru+belief, distilled+last-capture, distilled+belief, and three bounds
    that see the model (bound: oracle; bound: oracle+distilled; bound: delayed
    oracle+distilled). Writes dr_ablation.csv,
    dr_ablation.md (mean, worst and min normalized, mean ± sd over runs, best first) and
    per-model learning curves; running it again resumes.
    """
    from patrolrl.experiments.dr_ablation import AblationConfig, run_dr_ablation

    for value, name in (
        (steps, "--steps"),
        (specialist_steps, "--specialist-steps"),
        (episodes, "--episodes"),
    ):
        check_positive(value, name)
    cfg = AblationConfig(
        instance_seeds=tuple(_seeds(instance_seeds)),
        seeds=tuple(_seeds(seeds, "--seeds")),
        steps=steps,
        specialist_steps=specialist_steps,
        episodes=episodes,
        vertices=vertices,
        variants=tuple(v.strip() for v in variants.split(",")) if variants else None,  # type: ignore[arg-type]
        quick=quick,
    )
    watch(watchdog)  # a restart reruns the same command, which resumes
    try:
        run = run_dr_ablation(cfg, out, show_progress=progress, command=_command())
    except KeyboardInterrupt:
        stderr("interrupted: finished trainings are kept; rerun the same command to continue")
        raise typer.Exit(130) from None
    typer.echo((out / "dr_ablation.md").read_text())
    stderr(f"best variant that does not see the model: {run['best']}")
    stderr(f"wrote {out} in {run['wall_seconds']:.0f} s")


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="reproduce")
