"""The game seen from the attacker's side: a fixed patroller played between decision points.

A learned attacker (SPEC section 3) is asked only when an attack would start: no attack under
way and ``t >= deadline``. :class:`AttackerGame` steps the patroller's transitions in a
``while_loop`` until the next such point (or the game's end), so an attacker's step is one
decision and no sample is spent where it is not asked. Its reward is the patroller's negated
reward over those transitions: ``-r`` per capture (and the failure penalty, when the game
has one, for an attack that succeeds).

The patroller is one :data:`~patrolrl.patrollers.base.Apply` with its parameters stacked along
a leading axis, one member per row, and a mixture over the members (PSRO's meta-strategy):
each game draws its member at reset and keeps it to the end.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from patrolrl.game.attackers import view_of_state
from patrolrl.game.env import attack_pending, reset, start_attack, step
from patrolrl.game.indices import categorical_from_uniform
from patrolrl.game.learned_attackers import attacker_observation, attacker_observation_size
from patrolrl.game.types import EnvParams, EnvState
from patrolrl.patrollers.base import Apply


@struct.dataclass
class AttackerCarry:
    """One game between the attacker's decisions."""

    state: EnvState  # the game, at a decision point unless it is over
    obs: jax.Array  # the patroller's observation
    member: jax.Array  # the patroller of the mixture that plays this game
    done: jax.Array
    failed: jax.Array  # the game ended in an attack that succeeded (not a truncation)
    captures: jax.Array  # captures so far in this game


def attacker_view(state: EnvState, params: EnvParams) -> tuple[jax.Array, jax.Array]:
    """``(observation, allowed targets)`` of the attacker asked in ``state``."""
    view = view_of_state(state, params)
    obs = attacker_observation(state.t - state.deadline, view, params.attack_times)
    return obs, view.allowed


@struct.dataclass
class Ended:
    """The game that ended during an attacker's step, if one did."""

    done: jax.Array
    failed: jax.Array  # ended by an attack that succeeded (not by truncation)
    captures: jax.Array
    final_obs: jax.Array  # the attacker's observation of the final state


@struct.dataclass
class AttackerGame:
    """One instance's game against a fixed patroller mixture, from the attacker's side.

    ``params`` is the game (its attacker setting is ignored: every game faces the learned
    attacker); ``apply`` and ``policies`` the patroller, ``policies`` stacked ``(P, ...)`` (or
    None for a baseline); ``weights`` ``(P,)`` the mixture. It is a pytree whose only static
    part is ``apply``, so one compiled trainer serves every patroller of one network shape.
    The methods are pure and vmap over games. Build it with :meth:`create`.
    """

    params: EnvParams
    policies: Any
    weights: jax.Array
    apply: Apply = struct.field(pytree_node=False)

    @staticmethod
    def create(
        params: EnvParams, apply: Apply, policies: Any = None, weights: Any = None
    ) -> AttackerGame:
        return AttackerGame(
            params=params.replace(attacker_policy=None, attacker_policy_params=None),
            policies=policies,
            weights=jnp.ones(1) if weights is None else jnp.asarray(weights, jnp.float32),
            apply=apply,
        )

    @property
    def slot(self) -> int:
        """The learned slot the games face (without a policy: this driver decides)."""
        return self.params.num_models

    @property
    def num_vertices(self) -> int:
        return self.params.num_vertices

    @property
    def observation_size(self) -> int:
        return attacker_observation_size(self.num_vertices)

    def _fresh(self, key: jax.Array) -> AttackerCarry:
        """A new game at reset (before any transition), facing the learned slot."""
        k_reset, k_member = jax.random.split(key)
        obs, state = reset(k_reset, self.params)
        state = state.replace(attacker=jnp.asarray(self.slot, jnp.int32))
        member = categorical_from_uniform(jax.random.uniform(k_member), self.weights)
        no = jnp.zeros((), bool)
        return AttackerCarry(state, obs, member, no, no, jnp.zeros((), jnp.int32))

    def _advance(
        self, key: jax.Array, carry: AttackerCarry, restart: bool
    ) -> tuple[AttackerCarry, jax.Array, Ended]:
        """Play the patroller until the attacker is asked: ``(carry, the patroller's reward
        meanwhile, the game that ended meanwhile)``.

        Without ``restart`` it stops at a game's end too; with it, a game that ends is
        replaced by a fresh one, played to its first decision.
        """
        params = self.params
        no = jnp.zeros((), bool)
        zero_obs = jnp.zeros(self.observation_size, jnp.float32)
        ended0 = Ended(no, no, jnp.zeros((), jnp.int32), zero_obs)

        def waiting(c):
            carry = c[1]
            if restart:
                return carry.done | ~attack_pending(carry.state)
            return ~carry.done & ~attack_pending(carry.state)

        def one(c):
            key, carry, total, ended = c
            key, k_act, k_step, k_fresh = jax.random.split(key, 4)
            policy = jax.tree.map(lambda x: x[carry.member], self.policies)
            action = self.apply(policy, k_act, carry.obs, carry.state, params)
            obs, state, reward, term, trunc, info = step(k_step, carry.state, action, params)
            played = carry.replace(
                state=state,
                obs=obs,
                done=term | trunc,
                failed=term,
                captures=carry.captures + info["captured"].astype(jnp.int32),
            )
            first_end = played.done & ~ended.done
            final_obs, _ = attacker_view(state, params)
            ended = jax.tree.map(
                lambda new, old: jnp.where(first_end, new, old),
                Ended(played.done, term, played.captures, final_obs),
                ended,
            )
            total = total + jnp.where(carry.done | (ended.done & ~first_end), 0.0, reward)
            if restart:
                played = jax.tree.map(
                    lambda f, p: jnp.where(carry.done, f, p), self._fresh(k_fresh), played
                )
            return key, played, total, ended

        _, carry, total, ended = jax.lax.while_loop(
            waiting, one, (key, carry, jnp.zeros(()), ended0)
        )
        return carry, total, ended

    def reset(self, key: jax.Array) -> tuple[jax.Array, jax.Array, AttackerCarry]:
        """A new game, played to the attacker's first decision: ``(obs, allowed, carry)``."""
        k_fresh, k_play = jax.random.split(key)
        carry, _, _ = self._advance(k_play, self._fresh(k_fresh), restart=False)
        a_obs, allowed = attacker_view(carry.state, self.params)
        return a_obs, allowed, carry

    def _attack(
        self, key: jax.Array, carry: AttackerCarry, target: jax.Array, restart: bool
    ) -> tuple[jax.Array, jax.Array, AttackerCarry, jax.Array, Ended]:
        state = start_attack(carry.state, target, self.params)
        carry, patroller_reward, ended = self._advance(key, carry.replace(state=state), restart)
        a_obs, allowed = attacker_view(carry.state, self.params)
        return a_obs, allowed, carry, -patroller_reward, ended

    def step(
        self, key: jax.Array, carry: AttackerCarry, target: jax.Array
    ) -> tuple[jax.Array, jax.Array, AttackerCarry, jax.Array, Ended]:
        """Attack ``target`` and play on to the next decision:
        ``(obs, allowed, carry, reward, ended)``.

        ``ended`` describes the game if it ended meanwhile: ``ended.done``,
        ``ended.failed`` (an attack succeeded: the game's termination, not a truncation at
        H transitions), its captures and the attacker's final observation. The game then
        stays over (see :meth:`step_autoreset`).
        """
        return self._attack(key, carry, target, restart=False)

    def step_autoreset(
        self, key: jax.Array, carry: AttackerCarry, target: jax.Array
    ) -> tuple[jax.Array, jax.Array, AttackerCarry, jax.Array, Ended]:
        """:meth:`step`, with a game that ends replaced by a fresh one at its first decision
        (in the same loop, so a batch waits for no separate reset)."""
        return self._attack(key, carry, target, restart=True)
