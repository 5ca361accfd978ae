"""A mixed strategy over learned patrollers: each game draws one member and plays it throughout.

A mixture directory holds ``mixture.json``: ``{"members": [run directories, relative to it],
"weights": [...]}`` (what ``patrolrl robust`` writes as its final patroller). It loads
wherever a run directory does (``evaluate``, ``replay``, ``exploit``): the members must share
one network shape and observation layout, so that they stack and compile once. Each game's
member is drawn with the game's coin (``EnvState.coin``), once per game, which is what a
mixed strategy is (drawing per step would be a different, behavioural strategy).
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.fileio import atomic_write_text
from patrolrl.game.indices import categorical_from_uniform
from patrolrl.game.types import EnvParams, EnvState
from patrolrl.patrollers.base import Apply

MIXTURE = "mixture.json"


@functools.cache
def mixture_apply(member_apply: Apply) -> Apply:
    """The :data:`Apply` of a mixture of ``member_apply`` policies; its data is
    ``{"trees": stacked member data, "weights": (P,)}``."""

    def apply(policy: Any, key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams):
        member = categorical_from_uniform(state.coin, policy["weights"])
        tree = jax.tree.map(lambda x: x[member], policy["trees"])
        return member_apply(tree, key, obs, state, params)

    return apply


def write_mixture(path: str | os.PathLike[str], members: list[Path], weights: Any) -> Path:
    """Write a mixture directory at ``path`` over the run directories ``members``."""
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    w = np.asarray(weights, np.float64)
    if len(members) != w.size or w.min() < 0 or w.sum() <= 0:
        raise PatrolError("mixture: one non-negative weight per member, not all 0")
    doc = {
        "members": [os.path.relpath(Path(m).resolve(), out.resolve()) for m in members],
        "weights": (w / w.sum()).tolist(),
    }
    atomic_write_text(out / MIXTURE, json.dumps(doc, indent=1) + "\n")
    return out


def load_mixture(path: str | os.PathLike[str], greedy: bool = False):
    """The :class:`~patrolrl.patrollers.PatrollerSpec` of the mixture directory ``path``."""
    from patrolrl.patrollers.base import PatrollerSpec
    from patrolrl.patrollers.learned import load_patroller, memory_size

    path = Path(path)
    try:
        doc = json.loads((path / MIXTURE).read_text())
        members, weights = doc["members"], np.asarray(doc["weights"], np.float32)
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise PatrolError(f"{path / MIXTURE}: not a mixture ({type(exc).__name__})") from None
    if not members or len(members) != weights.size:
        raise PatrolError(f"{path / MIXTURE}: give one weight per member")
    specs = [load_patroller(path / m, greedy=greedy) for m in members]
    first = specs[0]
    if memory_size(first.apply):
        raise PatrolError(f"{path}: a mixture of recurrent (GRU) policies is not supported yet")
    for s in specs[1:]:
        if s.apply is not first.apply or s.obs != first.obs:
            raise PatrolError(f"{path}: members {first.name} and {s.name} differ in shape")
    trees = jax.tree.map(lambda *xs: jnp.stack(xs), *[s.policy for s in specs])
    policy = {"trees": trees, "weights": jnp.asarray(weights)}
    apply = mixture_apply(first.apply)

    def act(key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams) -> jax.Array:
        return apply(policy, key, obs, state, params)

    return PatrollerSpec(
        path.name, act, first.obs, first.observation_size, first.instance, apply, policy
    )
