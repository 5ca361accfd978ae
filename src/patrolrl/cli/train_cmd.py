"""`patrolrl train`: train a PPO patroller into a run directory (resumable)."""

from __future__ import annotations

from pathlib import Path

import typer

from patrolrl import choices
from patrolrl.cli.attackers_files import ATTACKERS_FILE_OPTION, load_attackers_files
from patrolrl.cli.common import (
    ATTACKER_MODELS,
    DEADLINES_HELP,
    INSTANCE_HELP,
    INSTANCE_SEED_HELP,
    PROGRESS_EVERY_HELP,
    VERTICES_HELP,
    WATCHDOG_HELP,
    check_attackers,
    check_instance_args,
    check_positive,
    command_line,
    parse_seeds,
    resolve_instance,
    stderr,
    text_progress,
    watch,
)
from patrolrl.cli.train_resume import interruptible, quiet, resume_run
from patrolrl.errors import PatrolError
from patrolrl.training.config_files import (  # no JAX
    PRESETS,
    load_config_file,
    reference_from_table,
    resolve_config,
)

# The values of the options that name a mode (TrainConfig.validate and ObsConfig check them
# again, with JAX imported): checked here so that a misspelling answers at once.
CHOICES: dict[str, tuple[str, ...]] = {
    "--dr-mode": choices.DR_MODES,
    "--policy": choices.POLICIES,
    "--distill-when": choices.DISTILL_WHEN,
    "--oracle-model": choices.ORACLE_MODES,
}


def train(
    instance: str | None = typer.Option(None, "--instance", help=INSTANCE_HELP),
    vertices: int | None = typer.Option(None, "--vertices", help=VERTICES_HELP),
    instance_seed: int = typer.Option(0, "--instance-seed", help=INSTANCE_SEED_HELP),
    deadlines: str = typer.Option("scaled", "--deadlines", help=DEADLINES_HELP),
    attacker: str | None = typer.Option(
        None, "--attacker", help=f"{', '.join(ATTACKER_MODELS)}, or dr (all six)."
    ),
    attackers: str | None = typer.Option(
        None,
        "--attackers",
        help="Domain randomization over a list, e.g. MIA,PA: models, members of the scoring "
        "family (score:...), family (a member drawn per game) and priority (an intruder with "
        "a favourite vertex and a fallback, drawn per game).",
    ),
    attackers_file: list[Path] = ATTACKERS_FILE_OPTION,
    weights: str | None = typer.Option(
        None, "--weights", help="Weights of the models, e.g. 2,1 (same order)."
    ),
    dr_mode: str | None = typer.Option(
        None,
        "--dr-mode",
        help="uniform (per game, the paper's), balanced (equal steps per model), "
        "adaptive (balanced, tilted towards the model of lowest return: the default), "
        "regret (towards the lowest return / reference) or catch (towards the model whose "
        "first attack is caught least often).",
    ),
    dr_reference: Path | None = typer.Option(
        None,
        "--dr-reference",
        help="regret: a table1.csv whose specialist diagonal is the per-model reference "
        "(default: the best return seen against each model).",
    ),
    dr_temperature: float | None = typer.Option(
        None,
        "--dr-temperature",
        help="adaptive/regret/catch: how hard the weights tilt (default 1).",
    ),
    dr_floor: float | None = typer.Option(
        None,
        "--dr-floor",
        help="adaptive/regret (and --priority-temperature): share of the base (uniform) weights "
        "kept (default 0.05).",
    ),
    priority_temperature: float | None = typer.Option(
        None,
        "--priority-temperature",
        help="With 'priority' among the attackers: > 0 draws its favourite vertices towards "
        "those whose first attack is caught least, exp(-T x rate) (default 0: uniform).",
    ),
    per_model_advantages: bool | None = typer.Option(
        None,
        "--per-model-advantages/--global-advantages",
        help="Normalize advantages within each model's samples.",
    ),
    steps: int | None = typer.Option(
        None,
        "--steps",
        help="Total environment steps, rounded up to a whole number of updates "
        "(num_envs x num_steps each). Default 24M: what the recommended DR patroller needs on "
        "a 10-vertex instance (about 14 minutes on 2 cores; docs/dr.md compares it with 8M on "
        "new instances).",
    ),
    seed: int | None = typer.Option(None, "--seed", help="Training seed."),
    out: Path | None = typer.Option(None, "--out", help="Run directory to create."),
    resume: Path | None = typer.Option(
        None, "--resume", help="Continue the interrupted run in this directory."
    ),
    config: Path | None = typer.Option(
        None, "--config", help="JSON file of settings (a run's config.json works)."
    ),
    preset: str = typer.Option(
        "default", "--preset", help=f"Settings preset: {', '.join(PRESETS)}."
    ),
    no_history: bool = typer.Option(
        False, "--no-history", help="Ablation: drop the visit history from the state."
    ),
    no_idleness: bool = typer.Option(
        False, "--no-idleness", help="Ablation: drop the idleness from the state."
    ),
    last_capture: bool | None = typer.Option(
        None,
        "--last-capture/--no-last-capture",
        help="The last-capture block in the state (SPEC 4); on by default (--preset paper: off).",
    ),
    mean_idleness: bool | None = typer.Option(
        None, "--mean-idleness/--no-mean-idleness", help="The mean-idleness block (SPEC 4)."
    ),
    patrollers: str | None = typer.Option(
        None,
        "--patrollers",
        help="N > 1 trains a team (SPEC 7): one shared policy acts for each patroller in "
        "turn (docs/teams.md); several sizes (2,4 or 2-4) train it across them.",
    ),
    belief: bool | None = typer.Option(
        None,
        "--belief/--no-belief",
        help="The belief block: a Bayes filter's posterior over the known attacker models "
        "(model-aware: it assumes the attacker is one of them); on by default (--preset "
        "paper: off).",
    ),
    belief_mode: str | None = typer.Option(
        None,
        "--belief-mode",
        help="models (the default: the belief weighs the known models, and the policy sees "
        "its posterior over them) or particles (it also weighs a catch-all, a fixed target per "
        "vertex and --particles members of the scoring family, and the policy sees only the "
        "threat, time left and predicted target per vertex: a block that assumes no model).",
    ),
    particles: int | None = typer.Option(
        None, "--particles", help="--belief-mode particles: the family members it weighs (64)."
    ),
    pair_hypotheses: bool | None = typer.Option(
        None,
        "--pair-hypotheses/--no-pair-hypotheses",
        help="--belief-mode particles: also weigh every intruder of fixed priorities (a "
        "favourite vertex and a fallback, K (K - 1) hypotheses; off by default). Train with "
        "'priority' among the attackers to meet them.",
    ),
    idleness_cost: float | None = typer.Option(
        None,
        "--idleness-cost",
        help="The learner also pays this times the integral of the mean idleness over each "
        "transition, in units of m^2 (m: the mean distance), to keep every vertex visited "
        "(default 0; returns and evaluation count the captures).",
    ),
    idleness_limit: float | None = typer.Option(
        None,
        "--idleness-limit",
        help="Visit every vertex at least this often (the instance's time): the learner also "
        "pays overdue_cost (1; a --config setting) times the integral of each vertex's "
        "idleness beyond it, in units of m^2 (default 0: off).",
    ),
    reward_signal: str | None = typer.Option(
        None,
        "--reward-signal",
        help="What the learner is paid: sampled (the captures that happen) or expected (5 "
        "times the belief's chance that each arrival captures: the same expectation with less "
        "noise; needs --belief). Returns and evaluation always count the captures.",
    ),
    targets: bool | None = typer.Option(
        None,
        "--targets/--no-targets",
        help="--policy gnn: per vertex, the odds that each known model would attack it now "
        "(model-aware, like --belief).",
    ),
    policy: str | None = typer.Option(
        None,
        "--policy",
        help="mlp (the paper's actor and critic MLPs, the default), gru (an embedding, a GRU "
        "that remembers the game so far, then the heads) or gnn (a graph network that plays "
        "any graph of any size).",
    ),
    memory_size: int | None = typer.Option(
        None, "--memory-size", help="--policy gru: the GRU's units (default 64)."
    ),
    gnn_degree: int | None = typer.Option(
        None,
        "--gnn-degree",
        help="--policy gnn: pass messages over each vertex's edges, at most this many, instead "
        "of the K x K weights (for maps of a hundred vertices and more; default 0, the weights).",
    ),
    instances: str | None = typer.Option(
        None,
        "--instances",
        help="Train across a set of instances, each game drawing one: e.g. 10-20:0-99 (sizes "
        "10 to 20, seeds 0 to 99), maps (the bundled maps), files or map names, joined by "
        "commas. Several sizes need --policy gnn.",
    ),
    init: str | None = typer.Option(
        None,
        "--init",
        help="Start from a run's policy (a run directory, or pretrained: the shipped graph "
        "network), to fine-tune it; its network and observation settings are adopted "
        "unless a flag or --config says otherwise.",
    ),
    oracle_model: str | None = typer.Option(
        None,
        "--oracle-model",
        help="Ablation bound only: the actor sees the attacker's model, always or "
        "after-first-capture (default none). Evaluation and replays refuse such a run.",
    ),
    critic_state: bool | None = typer.Option(
        None,
        "--critic-state/--no-critic-state",
        help="The critic also sees the game's hidden state (the attacker's model, an attack "
        "under way, its time left), in training only (CTDE); the policy plays without it.",
    ),
    teachers: list[Path] | None = typer.Option(
        None,
        "--teachers",
        help="Distill from specialist runs (repeat, or a folder of runs such as a table1 "
        "runs folder): each game's student imitates its model's specialist.",
    ),
    distill_coef: float | None = typer.Option(
        None, "--distill-coef", help="Weight of the distillation loss (default 1)."
    ),
    distill_when: str | None = typer.Option(
        None,
        "--distill-when",
        help="after-first-capture (default), belief (weighted by the posterior of the "
        "game's model) or always.",
    ),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
    progress_every: float = typer.Option(30.0, "--progress-every", help=PROGRESS_EVERY_HELP),
    watchdog: float | None = typer.Option(None, "--watchdog", help=WATCHDOG_HELP),
) -> None:
    """Train a patroller with Clipped PPO; Ctrl-C saves a checkpoint, --resume continues."""
    command = command_line()
    lines = text_progress(progress, progress_every)  # checks --progress-every
    files = load_attackers_files(attackers_file)
    if resume is not None:
        return resume_run(resume, out, files, progress, lines, watchdog)
    if out is None:
        raise PatrolError("--out: give the run directory to create (or --resume DIR)")
    if attacker is not None and attackers is not None:
        raise PatrolError("--attacker and --attackers are exclusive: give one")
    spec = attackers if attackers is not None else attacker
    w = None
    if weights is not None:
        try:
            w = tuple(float(x) for x in weights.split(","))
        except ValueError:
            raise PatrolError(
                f"--weights: expected numbers separated by commas, got {weights!r}"
            ) from None
    if spec is not None:
        check_attackers(spec, "--attacker" if attackers is None else "--attackers", ("dr", "all"))
    for option, value in (
        ("--dr-mode", dr_mode),
        ("--policy", policy),
        ("--distill-when", distill_when),
        ("--oracle-model", oracle_model),
    ):
        if value is not None and value not in CHOICES[option]:
            raise PatrolError(
                f"{option}: unknown value {value!r} (choose from {', '.join(CHOICES[option])})"
            )
    if steps is not None:
        check_positive(steps, "--steps")
    sizes = sorted(set(parse_seeds(patrollers, "--patrollers"))) if patrollers else [None]
    if sizes[0] is not None and sizes[0] < (2 if len(sizes) > 1 else 1):
        raise PatrolError(
            "--patrollers: one team size of at least 1, or several sizes of at least 2 each,"
            f" got {patrollers!r}"
        )
    if memory_size is not None:
        check_positive(memory_size, "--memory-size")
    if preset not in PRESETS:
        raise PatrolError(f"--preset: unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    if instances is not None:
        if instance is not None or vertices is not None:
            raise PatrolError("--instances and --instance/--vertices are exclusive: give one")
        if deadlines != "scaled":
            raise PatrolError("--instances: a set's maps take the scaled deadlines")
    else:
        check_instance_args(instance, vertices, deadlines)
    for path, option in (
        (dr_reference, "--dr-reference"),
        *((t, "--teachers") for t in teachers or ()),
    ):
        if path is not None and not Path(path).exists():
            raise PatrolError(f"{option}: {path}: no such file or directory")
    if init and init.lower() != "pretrained" and not (Path(init) / "config.json").is_file():
        raise PatrolError(f"--init: {init}: not a run directory (no config.json)")
    settings = load_config_file(config)
    watch(watchdog, ["train", "--resume", str(out), *files, *quiet(progress)])

    # The heavy part: JAX, the game and the trainer.
    from patrolrl.game.env import attacker_weights
    from patrolrl.training.run import train_run

    if spec is not None:
        try:
            attacker_weights(spec)
        except PatrolError as exc:
            raise PatrolError(f"--attacker: {exc}") from None
    overrides = {
        "attacker": spec,
        "attacker_weights": w,
        "dr_mode": dr_mode,
        "dr_reference": reference_from_table(dr_reference) if dr_reference else None,
        "adaptive_temperature": dr_temperature,
        "adaptive_floor": dr_floor,
        "priority_temperature": priority_temperature,
        "per_model_advantages": per_model_advantages,
        "total_steps": steps,
        "seed": seed,
        "include_history": False if no_history else None,
        "include_idleness": False if no_idleness else None,
        "last_capture": last_capture,
        "mean_idleness": mean_idleness,
        "belief": belief,
        "belief_mode": belief_mode,
        "particles": particles,
        "pair_hypotheses": pair_hypotheses,
        "reward_signal": reward_signal,
        "idleness_cost": idleness_cost,
        "idleness_limit": idleness_limit,
        "targets": targets,
        "oracle_model": oracle_model,
        "critic_state": critic_state,
        "policy": policy,
        "memory_size": memory_size,
        "gnn_degree": gnn_degree,
        "instances": instances,
        "init": str(Path(init).resolve()) if init and init.lower() != "pretrained" else init,
        "teachers": [str(t.resolve()) for t in teachers] if teachers else None,
        "distill_coef": distill_coef,
        "distill_when": distill_when,
        "patrollers": sizes[-1],
        "team_sizes": tuple(sizes) if len(sizes) > 1 else None,
    }
    if init:
        from patrolrl.training.run import init_settings

        # The source's network and observation, unless the config file or a flag says else.
        settings = {**init_settings(init), **settings}
    cfg = resolve_config(preset, settings, **overrides)
    if cfg.num_updates * cfg.batch_size != cfg.total_steps:  # whole updates: what config.json has
        given = f"--steps {steps}" if steps is not None else f"total_steps {cfg.total_steps}"
        cfg = cfg.replace(total_steps=cfg.num_updates * cfg.batch_size)
        whole = f"a whole number of updates of {cfg.batch_size} steps"
        stderr(f"{given} rounds up to {cfg.total_steps}, {whole}")
    if instances is not None:
        from patrolrl.instances.sets import parse_instance_set

        inst = parse_instance_set(instances)[0]  # the run's instance.json
    else:
        inst = resolve_instance(instance, vertices, instance_seed, deadlines=deadlines)
    with lines:
        result = interruptible(
            lambda: train_run(cfg, inst, out, show_progress=progress, command=command)
        )
    stderr(
        f"{result.run_dir}: {result.env_steps} steps in {result.wall_time:.0f} s; "
        f"last mean return {result.last_metrics.get('mean_return', float('nan')):.2f}"
    )


def register(app: typer.Typer) -> None:
    app.command("train")(train)
