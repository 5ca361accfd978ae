"""The patroller interface shared by baselines and learned policies.

A patroller is a jittable function ``act(key, obs, state, params) -> action``. Baselines read
the game state (MI-P needs the idleness even when an ablated observation drops it); learned
policies read only ``obs``. Batched play vmaps ``act`` over games.

For batched play that compiles once, a patroller is also an :data:`Apply`,
``apply(policy, key, obs, state, params)``, with its parameters ``policy`` as data: every
learned policy of one network shape shares one ``apply`` (and so one compiled program).
:func:`as_apply` gives that form for either kind.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import jax

from patrolrl.game.types import EnvParams, EnvState, ObsConfig
from patrolrl.instances import Instance


class Patroller(Protocol):
    def __call__(
        self, key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams
    ) -> jax.Array: ...


Apply = Callable[[Any, jax.Array, jax.Array, EnvState, EnvParams], jax.Array]


@functools.cache
def stateless_apply(act: Patroller) -> Apply:
    """``act`` as an :data:`Apply` that ignores its policy data (one per ``act``)."""

    def apply(policy: Any, key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams):
        return act(key, obs, state, params)

    return apply


def as_apply(patroller: Any, params: EnvParams | None = None) -> tuple[Apply, Any]:
    """``(apply, policy data)`` of a patroller function or a ``PatrollerSpec``; a spec whose
    data come from the game (``plan``) is bound to ``params`` first (:func:`bind`)."""
    if getattr(patroller, "plan", None) is not None:
        if params is None:
            from patrolrl.errors import PatrolError

            raise PatrolError(f"{patroller.name} plans on the game: give its params")
        patroller = bind(patroller, params)
    apply = getattr(patroller, "apply", None)
    if apply is not None:
        return apply, patroller.policy
    act = getattr(patroller, "act", patroller)
    return stateless_apply(act), None


@dataclass(frozen=True)
class PatrollerSpec:
    """A resolved patroller: its display name, its ``act`` function, and, for a learned one,
    the observation layout it was trained on (None: any layout), its training instance, and
    the shared ``apply`` with its parameters as data (``policy``), so that batched play of
    all policies of one shape compiles once. ``plan``, where set, makes ``policy`` from the
    game's params on the host (the Cyclic team's tour): :func:`bind` does it. ``patrollers``
    is the team size a learned policy was trained in (1: alone; a team's policy plays any
    team of 2 or more), None for a baseline, which plays either."""

    name: str
    act: Patroller
    obs: ObsConfig | None = None
    observation_size: int | None = None
    instance: Instance | None = None
    apply: Apply | None = None
    policy: Any = None
    plan: Callable[[EnvParams], Any] | None = None
    patrollers: int | None = None


def bind(spec: PatrollerSpec, params: EnvParams) -> PatrollerSpec:
    """``spec`` with its ``plan`` made on ``params``: its ``act`` and ``policy`` then play
    that game (a spec without a plan comes back as it is)."""
    if spec.plan is None or spec.apply is None:
        return spec
    policy = spec.plan(params)
    act = functools.partial(spec.apply, policy)
    return dataclasses.replace(spec, act=act, policy=policy, plan=None)


def trained_team(spec: PatrollerSpec) -> int | None:
    """The team size ``spec`` was trained in: 1 for a learned policy that records none, None
    for a baseline."""
    return spec.patrollers if spec.patrollers is not None else (1 if spec.obs else None)


def team_mismatch(spec: PatrollerSpec, patrollers: int) -> str | None:
    """Why ``spec`` cannot play in a team of ``patrollers`` (None where it can): a policy
    trained alone plays alone, a team's policy any team of 2 or more, a baseline either."""
    trained = trained_team(spec)
    if trained is None or (trained > 1) == (patrollers > 1):
        return None
    if trained > 1:
        return f"was trained in a team of {trained}: play it with 2 or more, not {patrollers}"
    return f"was trained alone; teams of {patrollers} play mip, hcr or cyclic"


def size_mismatch(spec: PatrollerSpec, params: EnvParams) -> str | None:
    """Why ``spec`` (bound to ``params``) cannot read that game's observations (None where it
    can): an MLP reads observations of the length it was trained on."""
    if spec.observation_size is None or spec.observation_size == params.observation_size:
        return None
    return (
        f"was trained on observations of length {spec.observation_size}; this "
        f"{int(params.vertex_mask.sum())}-vertex instance gives {params.observation_size}"
    )
