"""Instances: generation, the JSON format, patrolling_sim maps, networkx conversion.

:func:`load_instance` is the one entry point that turns what a user names (a path to a JSON
instance or a ``.graph`` map, the name of a bundled example map, or an :class:`Instance`) into
an :class:`Instance`.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from patrolrl.errors import InstanceError
from patrolrl.instances.generator import (
    DEADLINE_MODES,
    REFERENCE_MEAN_DISTANCE,
    AttributeOptions,
    DeadlineMode,
    check_deadline_mode,
    draw_attributes,
    generate_instance,
    map_deadlines,
)
from patrolrl.instances.graphfile import load_graph_map
from patrolrl.instances.instance import (
    Instance,
    instance_from_dict,
    load_instance_json,
    make_instance,
)
from patrolrl.instances.nx import from_networkx, to_networkx

__all__ = [
    "DEADLINE_MODES",
    "REFERENCE_MEAN_DISTANCE",
    "AttributeOptions",
    "DeadlineMode",
    "check_deadline_mode",
    "map_deadlines",
    "Instance",
    "draw_attributes",
    "example_maps",
    "from_networkx",
    "generate_instance",
    "instance_from_dict",
    "load_graph_map",
    "load_instance",
    "load_instance_json",
    "make_instance",
    "map_path",
    "to_networkx",
]


def example_maps() -> list[str]:
    """Names of the patrolling_sim maps bundled with the package (BSD licence, see maps/)."""
    folder = resources.files("patrolrl.instances") / "maps"
    return sorted(p.name[: -len(".graph")] for p in folder.iterdir() if p.name.endswith(".graph"))


def map_path(name: str) -> Path:
    """Path of a bundled example map."""
    if name not in example_maps():
        raise InstanceError(name, f"no such example map (available: {', '.join(example_maps())})")
    return Path(str(resources.files("patrolrl.instances") / "maps" / f"{name}.graph"))


def load_instance(
    spec: Instance | str | os.PathLike[str],
    seed: int = 0,
    options: AttributeOptions = AttributeOptions(),
    deadlines: DeadlineMode = "scaled",
) -> Instance:
    """Resolve an instance argument.

    ``spec`` may be an :class:`Instance`; a ``.json`` instance file; a ``.graph`` map (its
    attributes drawn from ``seed``); or the name of a bundled example map such as ``"grid"``.
    ``deadlines`` applies to maps only (``scaled`` by default, or ``absolute``, SPEC
    section 1): a JSON instance keeps exactly the deadlines it holds.
    """
    check_deadline_mode(deadlines, "deadlines")
    if isinstance(spec, Instance):
        return spec
    text = os.fspath(spec)
    path = Path(text)
    if path.suffix == ".graph":
        return load_graph_map(path, seed=seed, options=options, deadlines=deadlines)
    if path.suffix == ".json" or path.exists():
        return load_instance_json(path)
    if text in example_maps():
        return load_graph_map(
            map_path(text),
            seed=seed,
            options=options,
            name=f"{text}-seed{seed}",
            deadlines=deadlines,
        )
    raise InstanceError(
        text, f"no such file, and not an example map (available: {', '.join(example_maps())})"
    )
