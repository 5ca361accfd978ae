"""The attacker models (SPEC section 3) and their registry.

An attacker model is a jittable function ``pick(view) -> (target, can_pick)`` that chooses a
vertex to attack from what the attacker sees. A stochastic model also registers its
``distribution(view) -> (K,)``: the probability of starting an attack on each vertex at this
transition (the rest of the mass waits), which the patroller's belief filter reads
(:mod:`patrolrl.game.belief`); a deterministic model's distribution is the one-hot of its pick.
Ties go to the lowest vertex index and the
occupied vertex is never picked. The game dispatches on the model index of each game with
``lax.switch``, so adding a model is one function and one call to :func:`register_attacker`::

    @register_attacker("LVA")
    def least_value(view):
        return argmax_allowed(-view.values, view.allowed)
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import marshal
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from patrolrl.errors import PatrolError
from patrolrl.game.family import (
    FAMILY,
    PREFIX,
    PRIORITY,
    game_member_pick,
    game_priority_pick,
    member_distribution,
    member_name,
    member_pick,
    parse_member,
)
from patrolrl.game.indices import categorical_from_uniform, occupied_by, playing


class AttackerView(NamedTuple):
    """What an attacker may look at when it picks a target (after the patroller's move)."""

    pos: jax.Array  # the occupied vertex, never a valid target
    idle: jax.Array  # (K,) t - last
    avg: jax.Array  # (K,) running mean idleness
    values: jax.Array
    subset_mask: jax.Array
    preference: jax.Array
    vertex_mask: jax.Array
    draw: jax.Array  # a U[0, 1) number for stochastic models
    attack_times: jax.Array | None = None  # (K,) how long an attack on each vertex takes
    dist: jax.Array | None = None  # (K,) shortest-path distances from the occupied vertex
    theta: jax.Array | None = None  # the game's member of the scoring family (game.family)
    occupied: jax.Array | None = None  # (K,) a team's occupied vertices (None: just ``pos``)

    @property
    def occupied_mask(self) -> jax.Array:
        """``(K,)`` True on the occupied vertices: every patroller's vertex in a team game
        (SPEC section 7), else ``pos``."""
        if self.occupied is not None:
            return self.occupied
        return jnp.arange(self.vertex_mask.shape[-1]) == self.pos

    @property
    def allowed(self) -> jax.Array:
        """Real vertices that no patroller occupies."""
        return self.vertex_mask & ~self.occupied_mask


AttackerFn = Callable[[AttackerView], tuple[jax.Array, jax.Array]]
DistributionFn = Callable[[AttackerView], jax.Array]

# The six models of SPEC section 3, registered below in this order.
SPEC_MODELS = ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")

_REGISTRY: dict[str, AttackerFn] = {}
_DESCRIPTIONS: dict[str, str] = {}
_DISTRIBUTIONS: dict[str, DistributionFn] = {}
_HELD_OUT: set[str] = set()


def register_attacker(
    name: str,
    description: str = "",
    distribution: DistributionFn | None = None,
    held_out: bool = False,
) -> Callable[[AttackerFn], AttackerFn]:
    """Decorator that adds an attacker model under ``name`` (its index is its order).

    ``distribution`` is required for a stochastic model (one that reads ``view.draw``), so
    that the belief filter knows its odds; a deterministic model needs none. A ``held_out``
    model plays where it is named but is not among :func:`attacker_names`, the default
    models of a new game or run (``dr`` never draws it): the suite of unseen attackers
    (:mod:`patrolrl.adversaries.zoo`) registers so.
    """

    name = name.strip().upper()

    def deco(fn: AttackerFn) -> AttackerFn:
        if name in _REGISTRY:
            raise ValueError(f"attacker {name!r} is already registered")
        doc = (fn.__doc__ or "").strip().splitlines()
        _DESCRIPTIONS[name] = description or (doc[0] if doc else name)
        _REGISTRY[name] = fn
        if distribution is not None:
            _DISTRIBUTIONS[name] = distribution
        if held_out:
            _HELD_OUT.add(name)
        return fn

    return deco


def unregister_attacker(name: str) -> None:
    """Remove model ``name`` from the registry (to register an edited version under the
    same name). Games and runs made before keep the model they hold."""
    key = name.strip().upper()
    if key in SPEC_MODELS:
        raise PatrolError(f"attacker {key} is one of the six models of the game; it stays")
    if key not in _REGISTRY:
        raise PatrolError(f"attacker {name!r} is not registered")
    for table in (_REGISTRY, _DESCRIPTIONS, _DISTRIBUTIONS):
        table.pop(key, None)
    _HELD_OUT.discard(key)


def registration(name: str) -> tuple[AttackerFn, str, DistributionFn | None, bool]:
    """What registered model ``name`` was registered with: ``(fn, description, distribution,
    held_out)``, the arguments that register it again as it is."""
    return _REGISTRY[name], _DESCRIPTIONS[name], _DISTRIBUTIONS.get(name), name in _HELD_OUT


def attacker_names() -> list[str]:
    """Registered model names, in index order, but the held-out ones: the default set of a
    new game or run."""
    return [n for n in _REGISTRY if n not in _HELD_OUT]


def registered_names() -> list[str]:
    """Every registered model name, held-out ones included."""
    return list(_REGISTRY)


def attacker_fns() -> list[AttackerFn]:
    return list(_REGISTRY.values())


def attacker_index(name: str) -> int:
    """The index of registered model ``name`` (case-insensitive)."""
    return attacker_set().index(name)


def code_digest(fns: Sequence[Callable[..., Any] | None]) -> str:
    """A hash of the code behind ``fns``: each function's name and the whole source file it
    is defined in (so a helper it calls in that file counts too), or its compiled code where
    it has no file. Two processes whose functions differ in any line get different digests."""
    h = hashlib.sha256()
    for fn in fns:
        if fn is None:
            h.update(b"-")
            continue
        fn = inspect.unwrap(fn)
        h.update(f"{getattr(fn, '__module__', '')}.{getattr(fn, '__qualname__', fn)}".encode())
        try:
            h.update(Path(inspect.getsourcefile(fn) or "").read_bytes())
        except (OSError, TypeError):
            code = getattr(fn, "__code__", None)
            h.update(marshal.dumps(code) if code is not None else repr(fn).encode())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class AttackerSet:
    """A set of attacker models, in index order: the models a game draws from, or the
    hypotheses a belief filter weighs. Static data of the game (``EnvParams.models``), so
    a game plays the models it was made with, whatever is registered later.

    Two sets are equal when they hold the same functions; the ``repr`` names the models and
    a digest of their code (:func:`code_digest`), which is what a cached program's key reads.
    """

    names: tuple[str, ...]
    fns: tuple[AttackerFn, ...]
    distributions: tuple[DistributionFn | None, ...]

    def __len__(self) -> int:
        return len(self.names)

    @functools.cached_property
    def digest(self) -> str:
        return code_digest([*self.fns, *self.distributions])

    def __repr__(self) -> str:
        return f"AttackerSet({','.join(self.names)}; code {self.digest})"

    @property
    def draws_members(self) -> bool:
        """Whether a game may face the family under its prior (``FAMILY``) or an intruder of
        fixed priorities (``PRIORITY``), whose member is drawn at reset."""
        return FAMILY in self.names or PRIORITY in self.names

    @property
    def draws_priorities(self) -> bool:
        """Whether a game may face an intruder of fixed priorities (``PRIORITY``): its pair
        follows the family's member in the game's ``theta``."""
        return PRIORITY in self.names

    def index(self, name: str) -> int:
        """The index of model ``name`` (case-insensitive) in this set."""
        key = canonical_name(name)
        if key not in self.names:
            raise PatrolError(f"unknown attacker {name!r} (choose from {', '.join(self.names)})")
        return self.names.index(key)

    def pick(self, model: jax.Array, view: AttackerView) -> tuple[jax.Array, jax.Array]:
        """Dispatch to the model with index ``model``."""
        branches = [lambda v, f=f: tuple(jnp.asarray(x) for x in f(v)) for f in self.fns]
        target, ok = jax.lax.switch(model, branches, view)
        return target.astype(jnp.int32), ok.astype(bool)

    def target_distributions(self, view: AttackerView) -> jax.Array:
        """``(A, K)``: each model's probability of attacking each vertex now. A model with no
        ``distribution`` is asked with the draw 0, so the odds never read the game's draw."""
        rows = []
        k = view.vertex_mask.shape[-1]
        for fn, dist in zip(self.fns, self.distributions, strict=True):
            if dist is not None:
                rows.append(dist(view).astype(view.idle.dtype))
            else:
                target, ok = fn(view._replace(draw=jnp.zeros_like(view.draw)))
                rows.append(jax.nn.one_hot(target, k, dtype=view.idle.dtype) * ok)
        return jnp.stack(rows)


def canonical_name(name: str) -> str:
    """A model's name as sets hold it: upper case, or a family member's canonical name
    (:func:`patrolrl.game.member_name`), or ``FAMILY``."""
    text = str(name).strip()
    if text.lower() == FAMILY.lower():
        return FAMILY
    if text.lower() == PRIORITY.lower():
        return PRIORITY
    if text.lower().startswith(PREFIX):
        return member_name(parse_member(text))
    return text.upper()


@functools.cache
def _member(theta: tuple[float, ...]) -> tuple[AttackerFn, DistributionFn]:
    """One member's pick and distribution (cached: the same functions for the same member)."""

    def pick(view: AttackerView) -> tuple[jax.Array, jax.Array]:
        return member_pick(jnp.asarray(theta), view)

    def distribution(view: AttackerView) -> jax.Array:
        return member_distribution(jnp.asarray(theta), view)

    return pick, distribution


# The attackers drawn per game: their picks read the game's theta.
_DRAWN: dict[str, AttackerFn] = {FAMILY: game_member_pick, PRIORITY: game_priority_pick}


def _entry(key: str) -> tuple[AttackerFn, DistributionFn | None]:
    if key in _DRAWN:
        return _DRAWN[key], None
    if key.startswith(PREFIX):
        return _member(parse_member(key))
    if key not in _REGISTRY:
        choices = ", ".join([*_REGISTRY, "family", "priority", "score:..."])
        raise PatrolError(f"unknown attacker {key!r} (choose from {choices})")
    return _REGISTRY[key], _DISTRIBUTIONS.get(key)


def attacker_set(names: Sequence[str] | AttackerSet | None = None) -> AttackerSet:
    """The models ``names`` (all the registered ones, in index order, by default): registered
    names, members of the scoring family (``score:...``), ``family`` (a member drawn per
    game from the family's prior) and ``priority`` (an intruder of fixed priorities drawn
    per game, :data:`~patrolrl.game.family.PRIORITY`)."""
    if isinstance(names, AttackerSet):
        return names
    if names is None:
        names = attacker_names()
    keys = tuple(canonical_name(n) for n in names)
    if len(set(keys)) != len(keys) or not keys:
        raise PatrolError(f"attacker models must be distinct and at least one: {list(keys)}")
    entries = [_entry(k) for k in keys]
    return AttackerSet(keys, tuple(e[0] for e in entries), tuple(e[1] for e in entries))


def describe(name: str) -> str:
    return _DESCRIPTIONS[name]


def argmax_allowed(scores: jax.Array, allowed: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The lowest-index maximum of ``scores`` over ``allowed`` vertices, and whether any is."""
    masked = jnp.where(allowed, scores, -jnp.inf)
    return jnp.argmax(masked).astype(jnp.int32), jnp.any(allowed)


@register_attacker("MIA", "Max Idleness: the vertex idle longest")
def max_idleness(view: AttackerView):
    return argmax_allowed(view.idle, view.allowed)


@register_attacker("AIA", "Average Idleness: the vertex with the largest mean idleness")
def average_idleness(view: AttackerView):
    return argmax_allowed(view.avg, view.allowed)


@register_attacker("MISA", "Idle Subset: the idlest vertex of a fixed subset")
def idle_subset(view: AttackerView):
    return argmax_allowed(view.idle, view.allowed & view.subset_mask)


@register_attacker("SIA", "Scaled Idleness: the largest idleness times value")
def scaled_idleness(view: AttackerView):
    return argmax_allowed(view.idle * view.values, view.allowed)


@register_attacker("MVA", "Max Value: the most valuable vertex; waits while it is occupied")
def max_value(view: AttackerView):
    best, _ = argmax_allowed(view.values, view.vertex_mask)
    return best, ~view.occupied_mask[best]


def _preference_distribution(view: AttackerView) -> jax.Array:
    # A draw of the occupied vertex waits (and draws again at the next transition).
    return jnp.where(view.allowed, view.preference, 0.0)


@register_attacker(
    "PA",
    "Preference: a vertex drawn from a fixed distribution; waits if occupied",
    distribution=_preference_distribution,
)
def preference(view: AttackerView):
    target = categorical_from_uniform(view.draw, jnp.where(view.vertex_mask, view.preference, 0.0))
    return target, ~view.occupied_mask[target]


@register_attacker("NONE", "No attacker: never attacks (to measure idleness alone)", held_out=True)
def no_attacker(view: AttackerView):
    return jnp.zeros((), jnp.int32), jnp.zeros((), bool)


def view_of_state(state: Any, params: Any) -> AttackerView:
    """What an attacker asked in game state ``state`` sees (with no random draw)."""
    positions = getattr(state, "positions", None)  # a team's: every patroller's vertex
    occupied = None
    if positions is not None:
        occupied = occupied_by(positions, params.vertex_mask.shape[-1], playing(params))
    return AttackerView(
        pos=state.pos,
        idle=state.t - state.last,
        avg=state.avg,
        values=params.values,
        subset_mask=params.subset_mask,
        preference=params.preference,
        vertex_mask=params.vertex_mask,
        draw=jnp.zeros((), state.t.dtype),
        attack_times=params.attack_times,
        dist=params.dist[state.pos],
        theta=getattr(state, "theta", None),
        occupied=occupied,
    )
