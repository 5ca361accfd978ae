"""The patroller interface shared by baselines and learned policies.

A patroller is a jittable function ``act(key, obs, state, params) -> action``. Baselines read
the game state (MI-P needs the idleness even when an ablated observation drops it); learned
policies read only ``obs``. Batched play vmaps ``act`` over games.
"""

from __future__ import annotations

from typing import Protocol

import jax

from patrolrl.game.types import EnvParams, EnvState


class Patroller(Protocol):
    def __call__(
        self, key: jax.Array, obs: jax.Array, state: EnvState, params: EnvParams
    ) -> jax.Array: ...
