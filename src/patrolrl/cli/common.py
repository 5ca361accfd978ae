"""Options and helpers shared by the CLI commands: resolving the instance, printing."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import typer

from patrolrl.errors import PatrolError
from patrolrl.instances import Instance, check_deadline_mode, generate_instance, load_instance

INSTANCE_HELP = (
    "Instance: a .json file, a .graph map, or a bundled map name (see `patrolrl instance maps`)."
)
VERTICES_HELP = "Generate an instance with this many vertices instead of --instance."
INSTANCE_SEED_HELP = "Seed of the generated instance (or of a .graph map's attributes)."
DEADLINES_HELP = (
    "Deadlines of a map: scaled (D = {100, 150, 200, 300} * m / 27.3, the default) or "
    "absolute (D as it is). JSON instances keep the deadlines they hold."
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
    mode = check_deadline_mode(deadlines)
    if instance is not None and vertices is not None:
        raise PatrolError("--instance and --vertices are exclusive: give one")
    if instance is not None:
        return load_instance(instance, seed=instance_seed, deadlines=mode)
    return generate_instance(vertices if vertices is not None else 10, instance_seed, topology)  # type: ignore[arg-type]


def check_positive(value: int, option: str) -> int:
    if value < 1:
        raise PatrolError(f"{option}: must be >= 1, got {value}")
    return value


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
