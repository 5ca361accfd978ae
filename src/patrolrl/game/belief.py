"""The patroller's Bayes filter over the attacker models, for the ``belief`` observation block.

The filter reads only what the patroller knows: its own moves and their times (so the
idleness and the mean idleness of every vertex), whether a capture just happened, and the
instance's static arrays. It is *model-aware*: it assumes the attacker is one of the
known models (``EnvParams.known``, a set fixed with the observation's layout, not the
registry), with a uniform prior over them, and knows each model's odds of attacking each
vertex (:meth:`~patrolrl.game.attackers.AttackerSet.target_distributions`).

For each model X and each deadline d of the set D it tracks what the attacker would be doing
now if it were X and had drawn d at its last (re)spawn: waiting (a probability mass), or
attacking vertex v with end e (masses in ``SLOTS`` slots per vertex). At each transition, after
the move and the idleness update, in the game's own order (SPEC section 2):

1. **Resolve.** A slot at the patroller's vertex with ``t <= e`` predicts a capture; a slot
   with ``t > e`` predicts that the game ended. The game went on, so the second kind is ruled
   out. If a capture happened, only the capture predictions remain: their mass (over
   deadlines, each ``1/|D|``) is the likelihood of this spawn epoch under X, which multiplies
   X's evidence, and every hypothesis starts waiting again (the attacker re-spawns at ``t``).
   If no capture happened, the capture predictions are ruled out too.
2. **Start.** Waiting mass whose deadline has passed (``t >= spawn + d``) moves to attacks by
   X's target distribution: the one vertex a deterministic model picks, or PA's preference
   away from the patroller's vertex (the rest of PA's mass waits and draws again).

The posterior over models is the prior times the evidence of past epochs times the mass of
the current epoch's surviving hypotheses. It is exact while at most ``SLOTS`` attacks on one
vertex from one (model, deadline) hypothesis are under way at once. Only a model whose waits
re-draw (PA) can start a second one; beyond ``SLOTS``, a new attack's mass merges into the last
slot and keeps that slot's end.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from patrolrl.game.attackers import AttackerView

SLOTS = 4
_TINY = 1e-30


@struct.dataclass
class BeliefState:
    """The filter's state: evidence of past epochs and the current epoch's hypotheses."""

    log_evidence: jax.Array  # (A,) log-likelihood of the completed spawn epochs
    spawn: jax.Array  # () time of the last (re)spawn: 0, or the last capture
    wait: jax.Array  # (A, D) mass of "waiting"
    mass: jax.Array  # (A, D, K, SLOTS) mass of "attacking v, ending at end"
    end: jax.Array  # (A, D, K, SLOTS)


def _deadline_mask(deadlines: jax.Array, num_deadlines: jax.Array) -> jax.Array:
    return jnp.arange(deadlines.shape[-1]) < num_deadlines


def init_belief(params) -> BeliefState:
    """The filter at reset: every (model, deadline) hypothesis waits since time 0."""
    a, k = len(params.known), params.num_vertices
    fdt = params.dist.dtype
    dmask = _deadline_mask(params.deadlines, params.num_deadlines).astype(fdt)
    shape = (a, params.deadlines.shape[-1], k, SLOTS)
    return BeliefState(
        log_evidence=jnp.zeros(a, fdt),
        spawn=jnp.zeros((), fdt),
        wait=jnp.broadcast_to(dmask, (a, dmask.shape[0])),
        mass=jnp.zeros(shape, fdt),
        end=jnp.full(shape, jnp.inf, fdt),
    )


def update_belief(
    b: BeliefState, t: jax.Array, view: AttackerView, captured: jax.Array, params
) -> BeliefState:
    """One transition of the filter; ``view`` is the attacker's view after the move."""
    fdt = b.mass.dtype
    k = b.mass.shape[2]
    dmask = _deadline_mask(params.deadlines, params.num_deadlines)
    nd = params.num_deadlines.astype(fdt)

    # 1. Resolve the hypothetical attacks under way.
    live = b.mass > 0
    at_pos = (jnp.arange(k) == view.pos)[None, None, :, None]
    cap = live & at_pos & (t <= b.end)
    gone = cap | (live & (t > b.end))
    likelihood = jnp.sum(jnp.where(cap, b.mass, 0.0), axis=(1, 2, 3)) / nd
    log_evidence = jnp.where(
        captured, b.log_evidence + jnp.log(jnp.maximum(likelihood, _TINY)), b.log_evidence
    )
    mass = jnp.where(captured | gone, 0.0, b.mass)
    end = jnp.where(captured | gone, jnp.inf, b.end)
    wait = jnp.where(captured, jnp.broadcast_to(dmask.astype(fdt), b.wait.shape), b.wait)
    spawn = jnp.where(captured, t, b.spawn)

    # 2. Start attacks where the deadline has passed.
    eligible = (t >= spawn + params.deadlines) & dmask  # (D,)
    probs = params.known.target_distributions(view)  # (A, K)
    moving = jnp.where(eligible[None, :], wait, 0.0)  # (A, D)
    wait = wait - moving * jnp.sum(probs, axis=-1)[:, None]
    new = moving[:, :, None] * probs[:, None, :]  # (A, D, K)
    free = mass == 0
    slot = jnp.where(jnp.any(free, -1), jnp.argmax(free, -1), SLOTS - 1)
    put = (jax.nn.one_hot(slot, SLOTS, dtype=bool)) & (new > 0)[..., None]
    new_end = (t + params.attack_times)[None, None, :, None]
    end = jnp.where(put & free, new_end, end)
    mass = mass + jnp.where(put, new[..., None], 0.0)
    return BeliefState(log_evidence, spawn, wait, mass, end)


def belief_posterior(b: BeliefState, params) -> tuple[jax.Array, jax.Array]:
    """``(posterior over the A models, P(an attack is under way at each vertex))``."""
    nd = params.num_deadlines.astype(b.mass.dtype)
    attacking = jnp.sum(b.mass, axis=(1, 3)) / nd  # (A, K)
    epoch = jnp.sum(b.wait, axis=-1) / nd + jnp.sum(attacking, axis=-1)  # (A,)
    logp = b.log_evidence + jnp.log(jnp.maximum(epoch, _TINY))
    posterior = jax.nn.softmax(logp)
    threat = posterior @ (attacking / jnp.maximum(epoch, _TINY)[:, None])
    return posterior, jnp.where(params.vertex_mask, threat, 0.0)
