"""`patrolrl reproduce table1|ablation|dr-ablation|generalization|robustness|teams`: the
paper's experiments and the project's own, one command each."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from patrolrl.choices import split_attackers
from patrolrl.cli.common import (
    PROGRESS_EVERY_HELP,
    WATCHDOG_HELP,
    check_positive,
    command_line,
    interrupted,
    parse_seeds,
    report,
    stderr,
    text_progress,
    watch,
)
from patrolrl.cli.generalization_cmd import generalization
from patrolrl.cli.robustness_cmd import robustness
from patrolrl.cli.teams_cmd import teams
from patrolrl.errors import PatrolError

app = typer.Typer(help="Reproduce the paper's tables and figures.", no_args_is_help=True)


def _run_steps(base: Any, total: int) -> int:
    """The env steps a run of ``base``'s batch trains for a budget of ``total``."""
    cfg = base.replace(total_steps=total)
    return int(cfg.num_updates * cfg.batch_size)


def _plan(lines: Any, stages: list[Any]) -> None:
    """Give the progress lines (when on) the experiment's stages."""
    if lines is not None:
        lines.plan(stages)


def table1_stages(
    out: Path,
    seeds: list[int],
    quick: bool,
    seed: int,
    steps: int | None,
    dr_steps: int | None,
    episodes: int | None,
    skip: frozenset[str],
    unseen: tuple[str, ...] = (),
) -> list[Any]:
    """The stages of `reproduce table1` (:func:`patrolrl.experiments.table1.reproduce_one`,
    per instance): its trainings, in their order, then the evaluation (the specialists of
    the ``unseen`` columns train there, unless ``skip`` has them)."""
    from patrolrl.experiments.generalization import specialist_dir
    from patrolrl.experiments.stages import base_config, make_budget
    from patrolrl.experiments.table1 import BEYOND_PAPER, DR_VARIANTS
    from patrolrl.experiments.tables import MODELS
    from patrolrl.training.logger import Stage

    budget = make_budget(quick, steps, dr_steps, episodes)
    base = base_config(quick, seed, None)
    plan = []
    for s in seeds:
        where = (out if len(seeds) == 1 else out / f"instance_seed_{s}").resolve() / "runs"
        prefix = "" if len(seeds) == 1 else f"instance seed {s}: "

        def stage(label: str, names: list[str], total: int, prefix=prefix, where=where) -> Any:
            runs = frozenset(where / n for n in names)
            return Stage(f"{prefix}{label}", runs, len(names) * _run_steps(base, total))

        specialists = [f"PPO-{m}" for m in MODELS]
        plan.append(stage("training the specialists", specialists, budget["specialist_steps"]))
        variants = [n for n in DR_VARIANTS if n not in skip]
        if variants:
            plan.append(stage(f"training {', '.join(variants)}", variants, budget["dr_steps"]))
        for name in BEYOND_PAPER:
            if name not in skip:
                plan.append(stage(f"training {name}", [name], budget["beyond_paper_steps"]))
        if "unseen" not in skip:
            dirs = [specialist_dir(where.parent / "unseen", i, c) for i, c in enumerate(unseen)]
            steps_each = _run_steps(base, budget["specialist_steps"])
            label = f"{prefix}training the unseen suite's specialists"
            plan.append(Stage(label, frozenset(dirs), len(dirs) * steps_each))
        label = "evaluation" + ("" if "BR" in skip else ", best responses") + " and figures"
        plan.append(Stage(f"{prefix}{label}", evaluation=True))
    return plan


def dr_ablation_stages(cfg: Any, out: Path) -> list[Any]:
    """The stages of `reproduce dr-ablation` (:func:`patrolrl.experiments.dr_ablation.
    run_instance`, per instance): the specialists and their evaluation, then each variant's
    run and its evaluation."""
    from patrolrl.experiments.dr_ablation import _run_name
    from patrolrl.experiments.tables import MODELS
    from patrolrl.training.logger import Stage

    base = cfg.base()
    plan = []
    for s in cfg.instance_seeds:
        runs = (out / f"instance_seed_{s}").resolve() / "runs"
        where = f"instance seed {s}: "
        specialists = frozenset(runs / f"PPO-{m}" for m in MODELS)
        spec_steps = len(specialists) * _run_steps(base, cfg.specialist_steps)
        plan.append(Stage(f"{where}training the specialists", specialists, spec_steps))
        plan.append(Stage(f"{where}evaluating the specialists", evaluation=True))
        for variant in cfg.variants:
            for seed in cfg.seeds:
                name = _run_name(variant, seed)
                run_steps = _run_steps(base, cfg.steps)
                plan.append(Stage(f"{where}training {name}", frozenset([runs / name]), run_steps))
                plan.append(Stage(f"{where}evaluating {name}", evaluation=True))
    return plan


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
        False,
        "--quick",
        help="A tiny budget: a smoke test of the pipeline. It leaves out the best-response "
        "column (one attacker training per row, most of a quick run's time) unless --br.",
    ),
    br: bool = typer.Option(False, "--br", help="With --quick: keep the best-response column."),
    unseen: str | None = typer.Option(
        None,
        "--unseen",
        help="The attackers of Table II's unseen columns (mean and min of each row's return "
        "over a specialist's on each), a comma list; default zoo, the unseen suite. --quick "
        "leaves them out unless given; --skip unseen leaves them out.",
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
    progress_every: float = typer.Option(30.0, "--progress-every", help=PROGRESS_EVERY_HELP),
    watchdog: float | None = typer.Option(None, "--watchdog", help=WATCHDOG_HELP),
) -> None:
    """Table I and II, Fig. 2 and a heatmap: 6 specialists, the DR variants and MI-P."""
    for value, name in (
        (steps, "--steps"),
        (dr_steps, "--dr-steps"),
        (episodes, "--episodes"),
        (br_steps, "--br-steps"),
    ):
        if value is not None:
            check_positive(value, name)
    seeds = parse_seeds(instance_seeds) if instance_seeds is not None else [instance_seed]
    if address is not None and not use_ray:
        raise PatrolError("--address: only with --ray")
    if specialist_obs not in ("dr", "paper"):
        raise PatrolError(f"--specialist-obs: {specialist_obs!r} is not one of dr, paper")
    lines = text_progress(progress and not use_ray, progress_every)
    from patrolrl.experiments.reproduce import reproduce_table1
    from patrolrl.experiments.table1 import check_skip

    parts = check_skip([p.strip() for p in skip.split(",") if p.strip()] if skip else ())
    if quick and not br and "BR" not in parts:
        parts = parts | {"BR"}
        stderr("--quick leaves out the best-response column (BR); --quick --br keeps it")
    if quick and unseen is None and "unseen" not in parts:
        parts = parts | {"unseen"}
        stderr("--quick leaves out the unseen suite's columns; --quick --unseen zoo keeps them")
    from patrolrl.experiments.unseen import unseen_columns

    try:
        suite = () if "unseen" in parts else tuple(unseen_columns(split_attackers(unseen or "")))
    except PatrolError as e:
        raise PatrolError(f"--unseen: {e}") from None
    map_calls = None
    if use_ray:
        import functools

        from patrolrl.integrations.ray_tasks import map_tasks
        from patrolrl.integrations.ray_tune import require_ray

        require_ray()  # the tasks retry a lost worker; the watchdog watches in-process work
        map_calls = functools.partial(map_tasks, address=address)
    else:
        watch(watchdog)  # a restart reruns the same command, which resumes
    try:
        with lines as reporter:
            _plan(
                reporter,
                table1_stages(out, seeds, quick, seed, steps, dr_steps, episodes, parts, suite),
            )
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
                command=command_line(),
                br_steps=br_steps,
                map_calls=map_calls,
                skip=sorted(parts),
                specialist_obs=specialist_obs,
                unseen=suite,
            )
    except KeyboardInterrupt:
        raise interrupted() from None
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
    progress_every: float = typer.Option(30.0, "--progress-every", help=PROGRESS_EVERY_HELP),
    watchdog: float | None = typer.Option(None, "--watchdog", help=WATCHDOG_HELP),
) -> None:
    """The state ablation (Fig. 3 and 4): full state, no history, no idleness; vs MIA and PA."""
    for value, name in ((steps, "--steps"), (episodes, "--episodes")):
        if value is not None:
            check_positive(value, name)
    lines = text_progress(progress, progress_every)
    watch(watchdog)  # a restart reruns the same command, which resumes
    from patrolrl.experiments.reproduce import ABLATIONS, reproduce_ablation
    from patrolrl.experiments.stages import base_config, make_budget
    from patrolrl.training.logger import Stage

    base = base_config(quick, seed, None)
    per_run = _run_steps(base, make_budget(quick, steps, None, episodes)["specialist_steps"])
    plan = []
    for state in ABLATIONS:
        runs = frozenset((out / "runs" / f"{a}-{state}").resolve() for a in ("MIA", "PA"))
        plan.append(Stage(f"training {state} (MIA, PA)", runs, len(runs) * per_run))
        plan.append(Stage(f"evaluating {state}", evaluation=True))
    try:
        with lines as reporter:
            _plan(reporter, plan)
            run = reproduce_ablation(
                out,
                vertices,
                instance_seed,
                steps=steps,
                episodes=episodes,
                quick=quick,
                seed=seed,
                show_progress=progress,
                command=command_line(),
            )
    except KeyboardInterrupt:
        raise interrupted() from None
    report(out / "ablation.csv", run)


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
    progress_every: float = typer.Option(30.0, "--progress-every", help=PROGRESS_EVERY_HELP),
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
    for value, name in (
        (steps, "--steps"),
        (specialist_steps, "--specialist-steps"),
        (episodes, "--episodes"),
    ):
        check_positive(value, name)
    lines = text_progress(progress, progress_every)
    from patrolrl.experiments.dr_ablation import AblationConfig, run_dr_ablation

    cfg = AblationConfig(
        instance_seeds=tuple(parse_seeds(instance_seeds)),
        seeds=tuple(parse_seeds(seeds, "--seeds")),
        steps=steps,
        specialist_steps=specialist_steps,
        episodes=episodes,
        vertices=vertices,
        variants=tuple(v.strip() for v in variants.split(",")) if variants else None,  # type: ignore[arg-type]
        quick=quick,
    )
    watch(watchdog)  # a restart reruns the same command, which resumes
    try:
        with lines as reporter:
            _plan(reporter, dr_ablation_stages(cfg, out))
            run = run_dr_ablation(cfg, out, show_progress=progress, command=command_line())
    except KeyboardInterrupt:
        raise interrupted() from None
    typer.echo((out / "dr_ablation.md").read_text())
    stderr(f"best variant that does not see the model: {run['best']}")
    stderr(f"wrote {out} in {run['wall_seconds']:.0f} s")


app.command("generalization")(generalization)
app.command("robustness")(robustness)
app.command("teams")(teams)


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="reproduce")
