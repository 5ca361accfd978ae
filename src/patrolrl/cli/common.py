"""Options and helpers shared by the CLI commands: resolving the instance, printing.

This module and the commands' modules import no JAX (nor the trainer, nor scipy) at their
top: ``--help`` and the checks of cheap arguments (:func:`check_instance_args`,
:func:`check_attackers`, :func:`check_patroller`) answer at once, and a command imports the
heavy parts in its body, after them.
"""

from __future__ import annotations

import json
import os
import sys
from importlib.util import find_spec
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from patrolrl.cli.attackers_files import file_models
from patrolrl.errors import InstanceError, PatrolError

if TYPE_CHECKING:
    from patrolrl.instances import Instance

INSTANCE_HELP = (
    "Instance: a .json file, a .graph map, or a bundled map name (see `patrolrl instance maps`)."
)
VERTICES_HELP = "Generate an instance with this many vertices instead of --instance."
INSTANCE_SEED_HELP = "Seed of the generated instance (or of a .graph map's attributes)."
DEADLINES_HELP = (
    "Deadlines of a map: scaled (D = {100, 150, 200, 300} * m / 27.3, the default) or "
    "absolute (D as it is). JSON instances keep the deadlines they hold."
)


# The built-in attacker models (patrolrl.game.attackers registers them, in this order), for
# checking names without importing JAX; tests/test_cli_fast.py keeps the two the same.
ATTACKER_MODELS: tuple[str, ...] = ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")

# Attacker names that the game's own parser reads (the scoring family, patrolrl.game.family).
PASSED_ON: tuple[str, ...] = ("family", "priority", "none")

# The hand-written attackers of the unseen suite (patrolrl.adversaries.zoo registers them on
# demand), for checking names without importing JAX; tests/test_cli_fast.py keeps them the same.
ZOO_RULES: tuple[str, ...] = (
    "Z-SECOND",
    "Z-UNREACH",
    "Z-FAR",
    "Z-HESITANT",
    "Z-MIND",
    "Z-NOISY",
    "Z-LEAST",
    "Z-PATIENT",
)

# What ``--patroller`` names besides a directory: the baselines of patrolrl.patrollers
# (BASELINES) and the shipped graph network (patrolrl.patrollers.pretrained.PRETRAINED);
# tests/test_cli_fast.py keeps them the same.
PATROLLER_NAMES: tuple[str, ...] = ("mip", "random", "hcr", "cyclic", "pretrained")
PATROLLER_HELP = (
    "mip (the Maximum Idleness Patroller; with --patrollers N the MI-P team), random, hcr "
    "and cyclic (the team baselines: heuristic conscientious reactive, and a tour cut into "
    "N arcs), pretrained (the shipped graph network, which plays any instance), a training "
    "run directory or a mixture directory."
)
PATROLLERS_HELP = (
    "N, the size of the team (mip, hcr and cyclic play any; a learned policy plays as it "
    "was trained, alone or in a team of 2 or more; default: the run's, else 1)."
)


def team_label(name: str, patrollers: int) -> str:
    """A patroller's name in tables and replays: ``Cyclic x4`` for a team, else the name."""
    return name if patrollers == 1 else f"{name} x{patrollers}"


DEADLINE_MODES: tuple[str, ...] = ("scaled", "absolute")  # patrolrl.instances' modes


def bundled_maps() -> list[str]:
    """The names of the maps bundled with :mod:`patrolrl.instances`, found without importing
    it (it imports scipy)."""
    spec = find_spec("patrolrl.instances")
    folders = list(spec.submodule_search_locations or []) if spec is not None else []
    names: set[str] = set()
    for folder in folders:
        maps = Path(folder) / "maps"
        if maps.is_dir():
            names.update(p.stem for p in maps.iterdir() if p.suffix == ".graph")
    return sorted(names)


def check_instance_args(
    instance: str | None, vertices: int | None, deadlines: str = "scaled"
) -> None:
    """The checks of :func:`resolve_instance` that need no instance code: the deadline mode,
    ``--instance`` against ``--vertices``, and that ``--instance`` names a file or a map;
    the same one-line errors."""
    if deadlines not in DEADLINE_MODES:
        raise PatrolError(f"--deadlines: unknown mode {deadlines!r} (scaled or absolute)")
    if instance is not None and vertices is not None:
        raise PatrolError("--instance and --vertices are exclusive: give one")
    if instance is None:
        return
    path = Path(instance)
    if path.suffix in (".graph", ".json") or path.exists():
        if not path.exists():
            raise InstanceError(f"--instance: {instance}", "no such file")
        if path.is_dir():
            raise InstanceError(f"--instance: {instance}", "is a directory, not an instance file")
        return
    maps = bundled_maps()
    if maps and instance not in maps:
        raise InstanceError(
            f"--instance: {instance}",
            f"no such file, and not an example map (available: {', '.join(maps)})",
        )


def check_attackers(text: str, option: str = "--attacker", groups: tuple[str, ...] = ()) -> None:
    """Every name in ``text`` (names joined by commas, or parts by ``+``) is a built-in model,
    one of ``groups`` such as ``dr``, or a name the game reads itself (``family``, a scoring
    member ``score:...``, checked again with JAX); a one-line error naming ``option`` if not."""
    names = [p.strip() for part in text.split("+") for p in part.split(",") if p.strip()]
    if not names:
        raise PatrolError(f"{option}: give a model name" + (f" or {groups[0]}" if groups else ""))
    for n in names:
        if n.lower() in (*groups, *PASSED_ON) or n.upper() in ZOO_RULES or ":" in n or "=" in n:
            continue
        known = ATTACKER_MODELS + file_models()
        if n.upper() not in known:
            choices = ", ".join(known + groups)
            raise PatrolError(f"{option}: unknown model {n.upper()!r} (choose from {choices})")


def check_patroller(text: str) -> None:
    """``--patroller`` is a name of :data:`PATROLLER_NAMES` or a directory."""
    if text.lower() in PATROLLER_NAMES or os.path.isdir(text):
        return
    raise PatrolError(
        f"--patroller: {text!r} is not a patroller: give {', '.join(PATROLLER_NAMES[:-1])} "
        f"or {PATROLLER_NAMES[-1]}, a training run directory or a mixture directory"
    )


def resolve_instance(
    instance: str | None,
    vertices: int | None,
    instance_seed: int,
    topology: str = "delaunay",
    deadlines: str = "scaled",
) -> Instance:
    """The instance named by ``--instance`` or by ``--vertices/--instance-seed``.

    ``deadlines`` (``--deadlines``) applies to maps: ``scaled`` or ``absolute``.
    """
    from patrolrl.instances import check_deadline_mode, generate_instance, load_instance

    mode = check_deadline_mode(deadlines)
    if instance is not None and vertices is not None:
        raise PatrolError("--instance and --vertices are exclusive: give one")
    if instance is not None:
        return load_instance(instance, seed=instance_seed, deadlines=mode)
    return generate_instance(vertices if vertices is not None else 10, instance_seed, topology)  # type: ignore[arg-type]


def resolve_game(
    patroller: str,
    greedy: bool,
    instance: str | None,
    vertices: int | None,
    instance_seed: int,
    deadlines: str,
    attacker: Any,
    **game_options: Any,
):
    """``(patroller spec, instance, game params)`` for ``--patroller`` and the instance options.

    A learned patroller plays on its training instance unless told otherwise, and must fit
    the instance's observation length.
    """
    from patrolrl.patrollers import (
        bind,
        get_patroller,
        size_mismatch,
        team_mismatch,
        trained_team,
    )
    from patrolrl.training.factories import game_params

    check_patroller(patroller)
    spec = get_patroller(patroller, greedy=greedy)
    refuse_oracle(spec.obs, f"--patroller: {patroller}")
    given = game_options.get("patrollers")
    trained = trained_team(spec)
    team = int(given if given is not None else (trained or 1))
    if team < 1:
        raise PatrolError(f"--patrollers: a team of at least 1, got {team}")
    if (why := team_mismatch(spec, team)) is not None:
        raise PatrolError(f"--patrollers: {patroller} {why}")
    game_options = {**game_options, "patrollers": team}
    if spec.instance is not None and instance is None and vertices is None:
        inst = spec.instance
    else:
        inst = resolve_instance(instance, vertices, instance_seed, deadlines=deadlines)
    params = game_params(inst, obs=spec.obs, attacker=attacker, **game_options)
    spec = bind(spec, params)
    if (why := size_mismatch(spec, params)) is not None:
        raise PatrolError(f"--patroller: {patroller} {why}")
    return spec, inst, params


def refuse_oracle(obs: Any, where: str) -> None:
    """An oracle observation (``--oracle-model``) is an ablation's bound: refuse to play it."""
    if obs is not None and getattr(obs, "oracle_model", "none") != "none":
        raise PatrolError(
            f"{where} sees the attacker's model (--oracle-model {obs.oracle_model}): "
            "an upper bound for training and ablations only"
        )


# The arguments of the command being run, kept here (not in ``main``, which also runs as
# ``__main__``, a second copy of that module) for the watchdog's restarts.
_ARGV: list[str] = []


def interrupted() -> typer.Exit:
    """Say that an interrupted experiment keeps its finished work; the exit to raise."""
    stderr("interrupted: finished trainings are kept; rerun the same command to continue")
    return typer.Exit(130)


def command_line() -> str:
    """The command being run, as a user would type it again (``patrolrl ...``)."""
    import shlex

    return "patrolrl " + " ".join(shlex.quote(a) for a in current_argv())


def set_argv(argv: list[str]) -> None:
    _ARGV[:] = list(argv)


def current_argv() -> list[str]:
    """The arguments of the command being run."""
    return list(_ARGV)


WATCHDOG_HELP = (
    "Restart the work from its last checkpoint when no progress comes for this many seconds "
    "(default 900, or PATROLRL_WATCHDOG); 0 turns the watchdog off. Until the first update "
    "the start (imports, compiles) may take PATROLRL_WATCHDOG_STARTUP s (default 600) if longer."
)


def watch(timeout: float | None, restart: list[str] | None = None) -> None:
    """Start the watchdog for the current command (``--watchdog``; off at 0).

    ``restart`` is the command to resume with (default: the same command); the global
    options before the command's name (``--no-cache``) are kept.
    """
    from patrolrl.watchdog import default_timeout, start

    limit = default_timeout() if timeout is None else timeout
    if limit < 0:
        raise PatrolError(f"--watchdog: must be >= 0 seconds, got {limit:g}")
    if limit == 0:
        return
    argv = current_argv()
    again = argv
    if restart:
        prefix = argv[: argv.index(restart[0])] if restart[0] in argv else []
        again = prefix + restart
    start(limit, again)


def watch_resuming(timeout: float | None) -> None:
    """:func:`watch` for a command whose restart is itself with ``--resume``."""
    argv = current_argv()
    watch(timeout, argv + ([] if "--resume" in argv else ["--resume"]))


PROGRESS_EVERY_HELP = (
    "Where the progress bar does not show (stderr not a terminal: nohup, CI, a batch job), "
    "print a progress line every this many seconds instead."
)


def text_progress(enabled: bool, every: float):
    """A context in which training and evaluation print plain progress lines every ``every``
    seconds on stderr, when ``enabled`` (``--progress``) and stderr is not a terminal (where
    the rich bar shows instead); else a context that does nothing."""
    from contextlib import nullcontext

    if every <= 0:
        raise PatrolError(f"--progress-every: must be > 0 seconds, got {every:g}")
    if not enabled or sys.stderr.isatty():
        return nullcontext(None)
    from patrolrl.training.logger import text_progress_lines

    return text_progress_lines(every)


def check_positive(value: int, option: str) -> int:
    if value < 1:
        raise PatrolError(f"{option}: must be >= 1, got {value}")
    return value


def check_given_positive(*options: tuple[int | None, str]) -> None:
    """:func:`check_positive` on each ``(value, option)`` that was given (not None)."""
    for value, option in options:
        if value is not None:
            check_positive(value, option)


def print_json(data: Any) -> None:
    typer.echo(json.dumps(data, indent=1))


def output_path(path: Path, option: str) -> Path:
    """Check that ``path``'s folder can be created; return it."""
    parent = path.expanduser().resolve().parent
    if parent.exists() and not parent.is_dir():
        raise PatrolError(f"{option}: {parent} is not a directory")
    return path


def stderr(msg: str) -> None:
    print(msg, file=sys.stderr)


def parse_seeds(text: str, option: str = "--instance-seeds") -> list[int]:
    """Distinct integer seeds from a comma list whose items may be ranges (``100-119``, both
    ends included), else a one-line error naming ``option``."""
    seeds: list[int] = []
    try:
        for item in (s.strip() for s in text.split(",")):
            if not item:
                continue
            first, sep, last = item.partition("-")
            if sep and first.strip():
                seeds.extend(range(int(first), int(last) + 1))
            else:
                seeds.append(int(item))
    except ValueError:
        raise PatrolError(
            f"{option}: expected integers or ranges (100-119) separated by commas, got {text!r}"
        ) from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise PatrolError(f"{option}: give distinct seeds, e.g. 0,1,2 or 100-119")
    return seeds


# The options every experiment command of `patrolrl reproduce` takes alike.
SPECIALIST_STEPS_OPTION = typer.Option(
    None, "--specialist-steps", help="Env steps of each specialist (default 4M)."
)
EPISODES_OPTION = typer.Option(None, "--episodes", help="Games per cell (default 5000).")
SEED_OPTION = typer.Option(0, "--seed", help="Seed of training and evaluation.")
QUICK_OPTION = typer.Option(False, "--quick", help="A tiny budget: a smoke test.")
PROGRESS_OPTION = typer.Option(True, "--progress/--no-progress", help="Show progress bars.")
PROGRESS_EVERY_OPTION = typer.Option(30.0, "--progress-every", help=PROGRESS_EVERY_HELP)
WATCHDOG_OPTION = typer.Option(None, "--watchdog", help=WATCHDOG_HELP)


def report(table: Path, record: dict[str, Any]) -> None:
    """An experiment's end: its table on stdout, where it wrote and how long it took."""
    typer.echo(table.read_text())
    stderr(f"wrote {table.parent} in {record['wall_seconds']:.0f} s")


def parse_runs(items: list[str], repeat: bool = False) -> dict[str, Path] | dict[str, list[Path]]:
    """``--run NAME=RUN_DIR`` options (repeatable) as ``{name: run directory}``; with
    ``repeat``, a name may come again, as ``{name: [run directories]}``."""
    runs: dict[str, list[Path]] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise PatrolError(f"--run: expected NAME=RUN_DIR, got {item!r}")
        if not (Path(path) / "config.json").exists():
            raise PatrolError(f"--run: {path} is not a run directory (no config.json)")
        if name.strip() in runs and not repeat:
            raise PatrolError(f"--run: {name.strip()!r} is given twice; name each run once")
        runs.setdefault(name.strip(), []).append(Path(path))
    return runs if repeat else {name: paths[0] for name, paths in runs.items()}
