"""Sets of instances named by one string, for training across instances and for tests of
generalization (``patrolrl train --instances``, ``patrolrl generalize``).

A set is a comma-separated list of items:

- ``SIZES:SEEDS`` generates instances: every size in SIZES with every seed in SEEDS. Each is
  a number, a range ``a-b`` (both ends included) or alternatives ``a|b|c``. ``10-20:0-9`` is
  110 instances; ``20|50|100|200:100`` is four.
- ``maps`` is every bundled map (attributes drawn from seed 0).
- Anything else is an instance as ``--instance`` takes it (a ``.json`` file, a ``.graph``
  map or a bundled map's name), optionally with ``@SEED`` for a map's attributes:
  ``cumberland@3``.

Generated items use the Delaunay topology; maps use the scaled deadlines unless told.
"""

from __future__ import annotations

import functools
import os
import re

from patrolrl.errors import PatrolError
from patrolrl.instances import (
    DeadlineMode,
    Instance,
    example_maps,
    generate_instance,
    load_instance,
)
from patrolrl.instances.generator import check_deadline_mode

MAX_INSTANCES = 5000


@functools.lru_cache(maxsize=MAX_INSTANCES)
def _generated(k: int, seed: int) -> Instance:
    # A pure function of (K, seed): a command that reads its set more than once (to check
    # it, to save its first instance, to train on it) generates each instance once.
    return generate_instance(k, seed)


def _numbers(text: str, what: str, item: str) -> list[int]:
    out: list[int] = []
    for part in text.split("|"):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part.strip())
        if m is None:
            raise PatrolError(f"instance set: {item!r}: {what} {part!r} is not a number or a-b")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise PatrolError(f"instance set: {item!r}: the range {part!r} is empty")
        if hi - lo + 1 + len(out) > MAX_INSTANCES:
            raise PatrolError(f"instance set: {item!r}: more than {MAX_INSTANCES} {what}s")
        out.extend(range(lo, hi + 1))
    return out


def parse_instance_set(spec: str, deadlines: DeadlineMode = "scaled") -> list[Instance]:
    """The instances named by ``spec`` (module docstring), in order, without repeats; two
    different instances of one name are refused (names key the outputs)."""
    check_deadline_mode(deadlines, "deadlines")
    items = [s.strip() for s in spec.split(",") if s.strip()]
    if not items:
        raise PatrolError("instance set: empty; give e.g. 10-20:0-9 or maps")
    out: list[Instance] = []
    seen: dict[str, Instance] = {}

    def add(inst: Instance) -> None:
        if inst.name in seen:
            if seen[inst.name] != inst:
                raise PatrolError(f"instance set: two different instances are named {inst.name}")
            return
        seen[inst.name] = inst
        out.append(inst)
        if len(out) > MAX_INSTANCES:
            raise PatrolError(f"instance set: more than {MAX_INSTANCES} instances")

    for item in items:
        if ":" in item and not os.path.exists(item):
            sizes_text, _, seeds_text = item.partition(":")
            sizes = _numbers(sizes_text, "size", item)
            seeds = _numbers(seeds_text, "seed", item)
            if len(sizes) * len(seeds) > MAX_INSTANCES:
                raise PatrolError(f"instance set: {item!r} names more than {MAX_INSTANCES}")
            for k in sizes:
                if k < 3:
                    raise PatrolError(f"instance set: {item!r}: sizes must be >= 3, got {k}")
                for s in seeds:
                    add(_generated(k, s))
        elif item == "maps":
            for name in example_maps():
                add(load_instance(name, seed=0, deadlines=deadlines))
        else:
            name, _, seed_text = item.partition("@")
            seed = 0
            if seed_text:
                if not seed_text.isdigit():
                    raise PatrolError(f"instance set: {item!r}: the seed after @ is not a number")
                seed = int(seed_text)
            add(load_instance(name, seed=seed, deadlines=deadlines))
    return out
