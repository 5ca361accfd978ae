"""Trained attackers: loading one from its directory and handing it to the game.

A trained attacker's directory (written by :func:`patrolrl.adversaries.train.train_attacker`)
holds ``attacker.json`` (its config, the patroller it was trained against, the instance) and
``attacker.msgpack`` (the network and its observation statistics). The game plays it through
its attacker interface: :func:`with_learned_attackers` puts the shared ``logits`` function
and the stacked parameters of one or more attackers into the game's params, in the learned
slots ``A, A + 1, ...`` after the ``A`` registered models.
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.game.learned_attackers import AttackerPolicy, attacker_observation_size
from patrolrl.game.types import EnvParams

ATTACKER = "attacker.msgpack"
META = "attacker.json"


SIGHTS = ("all", "static")


def sight_mask(num_vertices: int, sees: str) -> np.ndarray:
    """Which entries of the attacker's observation it reads.

    ``all`` (SPEC section 3, the default): everything a watching intruder sees. ``static``
    (beyond the SPEC): only its own waiting time and the instance's static arrays, not the
    patroller's vertex, the idleness or the mean idleness (an intruder who cannot watch).
    """
    if sees not in SIGHTS:
        raise PatrolError(f"--attacker-sees: {sees!r} is not one of {', '.join(SIGHTS)}")
    mask = np.ones(attacker_observation_size(num_vertices), np.float32)
    if sees == "static":
        mask[1 : 1 + 3 * num_vertices] = 0.0
    return mask


def attacker_logits(
    num_vertices: int,
    hidden: tuple[int, ...],
    activation: str,
    obs_clip: float,
    greedy: bool,
    sees: str = "all",
) -> AttackerPolicy:
    """The :data:`~patrolrl.game.attackers.AttackerPolicy` shared by every attacker network
    of one shape (cached, so that games with different attackers compile once); ``greedy``
    puts all the mass on the most likely target; ``sees`` is :func:`sight_mask`'s."""
    return _attacker_logits(
        int(num_vertices), tuple(hidden), activation, float(obs_clip), bool(greedy), sees
    )


@functools.cache
def _attacker_logits(
    num_vertices: int,
    hidden: tuple[int, ...],
    activation: str,
    obs_clip: float,
    greedy: bool,
    sees: str,
) -> AttackerPolicy:
    from patrolrl.training.factories import network_logits
    from patrolrl.training.normalization import ObsNormalizer

    net_logits = network_logits(
        attacker_network(num_vertices, hidden, activation), ObsNormalizer("flat", clip=obs_clip)
    )
    mask = jnp.asarray(sight_mask(num_vertices, sees))

    def logits(policy: Any, obs: jax.Array, allowed: jax.Array) -> jax.Array:
        out = net_logits(policy["params"], policy["obs_stats"], obs * mask, allowed)
        if greedy:
            best = jnp.max(jnp.where(allowed, out, -jnp.inf))
            return jnp.where(allowed & (out >= best), 0.0, -1e9)
        return out

    return logits


def attacker_network(num_vertices: int, hidden: tuple[int, ...], activation: str) -> Any:
    """The attacker's actor-critic: an MLP over its observation, with a logit per vertex."""
    from patrolrl.training.networks import ActorCritic

    return ActorCritic(num_vertices, tuple(hidden), activation)


@dataclass(frozen=True)
class LearnedAttacker:
    """A trained attacker: its name, the game-facing ``policy`` and its data ``tree``."""

    name: str
    policy: AttackerPolicy
    tree: Any
    num_vertices: int
    meta: dict[str, Any]


def template_tree(num_vertices: int, hidden: tuple[int, ...], activation: str) -> Any:
    """The shapes of a saved attacker (for reading it back)."""
    from patrolrl.training.normalization import RunningStats

    size = attacker_observation_size(num_vertices)
    net = attacker_network(num_vertices, hidden, activation)
    params = jax.eval_shape(
        lambda: net.init(jax.random.key(0), jnp.zeros(size), jnp.ones(num_vertices, bool))
    )
    params = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), params)
    return {"params": params, "obs_stats": RunningStats.create((size,))}


def load_attacker(path: str | os.PathLike[str], greedy: bool = False) -> LearnedAttacker:
    """The trained attacker in directory ``path``."""
    from patrolrl.training.checkpoint import load_tree

    path = Path(path)
    try:
        meta = json.loads((path / META).read_text())
    except FileNotFoundError:
        raise PatrolError(f"{path}: not a trained attacker (no {META})") from None
    except json.JSONDecodeError as exc:
        raise PatrolError(f"{path / META}: not valid JSON ({exc.msg})") from None
    cfg = meta["config"]
    k = int(meta["num_vertices"])
    hidden = tuple(cfg["hidden"])
    if not (path / ATTACKER).exists():
        raise PatrolError(f"{path}: its training has not finished (no {ATTACKER})")
    tree = load_tree(path / ATTACKER, template_tree(k, hidden, cfg["activation"]))
    policy = attacker_logits(
        k, hidden, cfg["activation"], float(cfg["obs_clip"]), greedy, cfg.get("sees", "all")
    )
    name = path.name + (" (greedy)" if greedy else "")
    return LearnedAttacker(name, policy, tree, k, meta)


def learned_slot(params: EnvParams, index: int) -> int:
    """The model index of the ``index``-th learned attacker in the game ``params``."""
    return params.num_models + index


def with_learned_attackers(
    params: EnvParams, attackers: list[LearnedAttacker], weights: Any = None
) -> EnvParams:
    """``params`` with ``attackers`` in the learned slots (they must share one network
    shape). ``weights`` (``A + L`` numbers) sets the draw at reset over the game's
    models and the learned attackers; by default the models keep their weights and the
    learned slots get none (evaluation sets each game's slot itself)."""
    if not attackers:
        return params
    first = attackers[0]
    for att in attackers[1:]:
        if att.policy is not first.policy:
            raise PatrolError(f"attackers {first.name} and {att.name} differ in network shape")
    if first.num_vertices != params.num_vertices:
        raise PatrolError(
            f"attacker {first.name} was trained on {first.num_vertices} vertices, "
            f"this game has {params.num_vertices}"
        )
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *[a.tree for a in attackers])
    if weights is None:
        w = np.concatenate([np.asarray(params.attacker_weights), np.zeros(len(attackers))])
    else:
        w = np.asarray(weights, np.float64)
        if w.shape != (params.num_models + len(attackers),) or w.min() < 0 or w.sum() <= 0:
            raise PatrolError("learned attackers: weights must cover the models and attackers")
        w = w / w.sum()
    return params.replace(
        attacker_policy=first.policy,
        attacker_policy_params=stacked,
        attacker_weights=jnp.asarray(w, params.attacker_weights.dtype),
    )
