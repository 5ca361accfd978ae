"""The game's hidden state as numbers, for a critic that trains with it (beyond the SPEC).

Centralized training with decentralized execution (CTDE, as MAPPO's critic): with
``ObsConfig.critic_state`` the observation ends with this block, which the critic reads and
the actor never does (the networks cut it off before the actor's layers), so the policy
plays from the patroller's own view while its value, in training, also knows what no
patroller can see. Its length, ``A + 5`` for a game of ``A`` attacker models, does not
depend on the number of vertices, so the graph network's critic reads it on any graph:

- the one-hot of the game's attacker model;
- whether an attack is under way; the time left before it succeeds; the deciding
  patroller's distance to its target; the team's least distance to it (over the patrollers
  that play; the decider's with one patroller);
- with no attack under way, the time until the attacker's next chance (its deadline).

Times and distances are in units of ``m`` (:func:`~patrolrl.game.graph_obs.mean_distance`);
each entry is 0 where it does not apply.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from patrolrl.game.graph_obs import mean_distance
from patrolrl.game.indices import playing
from patrolrl.game.types import HIDDEN_STATE_EXTRA, EnvParams, EnvState


def hidden_state(state: EnvState, params: EnvParams) -> jax.Array:
    """``(A + 5,)`` float32 (``ObsConfig.critic_size``): the block of the module docstring."""
    scale = mean_distance(params)
    under = state.target >= 0
    target = jnp.maximum(state.target, 0)
    left = jnp.where(under, state.end - state.t, 0.0) / scale
    own = jnp.where(under, params.dist[state.pos, target], 0.0) / scale
    positions = getattr(state, "positions", None)
    team = own
    if positions is not None:
        reach = jnp.where(playing(params), params.dist[positions, target], jnp.inf)
        team = jnp.where(under, jnp.min(reach), 0.0) / scale
    wait = jnp.where(under, 0.0, jnp.maximum(state.deadline - state.t, 0.0)) / scale
    model = jax.nn.one_hot(state.attacker, params.num_models, dtype=jnp.float32)
    extra = jnp.stack([under.astype(jnp.float32), left, own, team, wait]).astype(jnp.float32)
    assert extra.shape == (HIDDEN_STATE_EXTRA,)  # ObsConfig.critic_size counts them
    return jnp.concatenate([model, extra])
