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

**Softer variants** (off by default): ``ObsConfig.belief_switch`` lets the attacker redraw
its rule from the prior at each capture (:func:`_switched`), and ``belief_hesitation`` adds,
after every other hypothesis, a hesitant copy of each known model that starts at each chance
with odds ``1 - h``; the models block sums a model and its copy (:func:`model_posterior`). A
hesitant copy starts an attack on a vertex at every step, so beyond ``SLOTS`` of them the
merge above makes it inexact.

**Two modes** (``ObsConfig.belief_mode``):

- ``models`` weighs only the known models, and the block is the posterior over them and the
  threat map (length ``A + K``): a model-aware block whose length is the number of models.
- ``particles`` weighs a bank of hypotheses that does not assume the six
  (:func:`hypothesis_names`): the known models, a *catch-all* that attacks a uniformly drawn
  vertex, one *fixed-target* hypothesis per vertex (an intruder after one asset), and
  ``ObsConfig.particles`` members of the scoring family drawn from its prior
  (:func:`draw_particles`), half of them *hesitant* (at each chance they start with
  probability ``1 - h``), and with ``ObsConfig.pair_hypotheses`` every intruder of fixed
  priorities (``game.family.PRIORITY``): one *pair* hypothesis per ordered pair of distinct
  real vertices (``first``, or ``second`` while ``first`` is occupied), the pairs together
  weighing as much as the fixed targets. Its block has a length that does not depend on the bank's
  size (``3K + 2``): the threat map, the expected fraction of each threatened attack's time left,
  the posterior's predicted target if an attack started now, the catch-all's posterior and the
  posterior's normalized entropy. Its attacks under way are held per (hypothesis, vertex) over all
  deadlines (attacks started together on a vertex end together), so it is exact while at most
  ``PARTICLE_SLOTS`` attacks from one hypothesis on one vertex, started at different times, are
  under way at once (a ring: a further one merges into the oldest). An attacker no hypothesis fits
  degrades into the catch-all (whose threat is spread over the idle vertices) instead of into noise.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from flax import struct

from patrolrl.game.attackers import AttackerView
from patrolrl.game.family import PRIOR_DRAWS, THETA_SIZE, prior_theta

SLOTS = 4
# particles: slots per (hypothesis, vertex) over all deadlines. Attacks of one deadline set
# rarely overlap on a vertex; a hesitant hypothesis starts some every step, beyond any count.
PARTICLE_SLOTS = 2
_TINY = 1e-30
_IMPOSSIBLE = -1e9  # the log prior of a hypothesis that cannot hold (a padding vertex's)
# particles: theta (THETA_SIZE) and the hesitation h (the chance not to start at a chance)
PARTICLE_SIZE = THETA_SIZE + 1


@struct.dataclass
class BeliefState:
    """The filter's state: evidence of past epochs and the current epoch's hypotheses."""

    log_evidence: jax.Array  # (A,) log-likelihood of the completed spawn epochs
    spawn: jax.Array  # () time of the last (re)spawn: 0, or the last capture
    wait: jax.Array  # (A, D) mass of "waiting"
    mass: jax.Array  # (A, D, K, SLOTS) mass of "attacking v, ending at end"
    end: jax.Array  # (A, D, K, SLOTS), read only where ``mass`` is positive
    t: jax.Array  # () the time of the last update
    # particles mode (empty otherwise): the next slot of each (hypothesis, vertex), a ring
    # (its attacks end in the order they start), and the block, computed once per update
    head: jax.Array  # (H, 1, K) int32, in [0, PARTICLE_SLOTS)
    summary: jax.Array  # (3K + 2,) the block: threat, time left, target, catch-all, entropy


def _deadline_mask(deadlines: jax.Array, num_deadlines: jax.Array) -> jax.Array:
    return jnp.arange(deadlines.shape[-1]) < num_deadlines


@functools.lru_cache(maxsize=16)
def draw_particles(n: int, seed: int = 0) -> jax.Array:
    """``(n, PARTICLE_SIZE)``: ``n`` members of the scoring family drawn from its prior
    (:func:`~patrolrl.game.family.prior_theta`) with ``seed``, each with a hesitation ``h``:
    0 for the first half, ``U(0, 0.9)`` for the second."""
    u = jax.random.uniform(jax.random.PRNGKey(seed), (n, PRIOR_DRAWS + 1))
    theta = jax.vmap(prior_theta)(u[:, :PRIOR_DRAWS])
    h = jnp.where(jnp.arange(n) >= n // 2, 0.9 * u[:, -1], 0.0)
    return jnp.concatenate([theta, h[:, None]], axis=1)


def hypothesis_names(params) -> list[str]:
    """The names of the filter's hypotheses, in order (module docstring)."""
    names = list(params.known.names)
    if params.obs.belief_mode == "particles":
        names += ["catch-all"] + [f"fixed/{v}" for v in range(params.num_vertices)]
        names += [f"particle/{p}" for p in range(params.particles.shape[0])]
        if params.obs.pair_hypotheses:
            k = params.num_vertices
            names += [f"pair/{x}>{y}" for x in range(k) for y in range(k)]
    if params.obs.belief_hesitation:
        names += [f"{name}~hesitant" for name in params.known.names]
    return names


def _log_prior(params) -> jax.Array:
    """Uniform over the hypotheses that can hold (a padding vertex's fixed target cannot)."""
    fdt = params.dist.dtype
    a = len(params.known)
    copies = [jnp.zeros(a, fdt)] if params.obs.belief_hesitation else []
    if params.obs.belief_mode != "particles":
        return jnp.concatenate([jnp.zeros(a, fdt), *copies])
    fixed = jnp.where(params.vertex_mask, 0.0, _IMPOSSIBLE).astype(fdt)
    parts = [jnp.zeros(a + 1, fdt), fixed, jnp.zeros(params.particles.shape[0], fdt)]
    if params.obs.pair_hypotheses:  # x != y, both real; each 1/(n - 1): as much as a fixed one
        real = params.vertex_mask
        ok = real[:, None] & real[None, :] & ~jnp.eye(real.shape[-1], dtype=bool)
        share = -jnp.log(jnp.maximum(jnp.sum(real) - 1, 1).astype(fdt))
        parts.append(jnp.where(ok, share, _IMPOSSIBLE).reshape(-1).astype(fdt))
    return jnp.concatenate([*parts, *copies])


def hypothesis_distributions(view: AttackerView, params) -> jax.Array:
    """``(H, K)``: each hypothesis's probability of starting an attack on each vertex now
    (the rest of its mass waits)."""
    probs = params.known.target_distributions(view)
    copies = [probs * (1.0 - params.obs.belief_hesitation)] if params.obs.belief_hesitation else []
    if params.obs.belief_mode != "particles":
        return jnp.concatenate([probs, *copies])
    fdt = view.idle.dtype
    allowed = view.allowed.astype(fdt)
    catch_all = allowed / jnp.maximum(jnp.sum(allowed), 1.0)
    fixed = jnp.diag(allowed)
    members = particle_distributions(params.particles, view)
    rows = [probs, catch_all[None], fixed, members.astype(fdt)]
    if params.obs.pair_hypotheses:
        rows.append(pair_distributions(allowed))
    return jnp.concatenate([*rows, *copies])


def pair_distributions(allowed: jax.Array) -> jax.Array:
    """``(K * K, K)``: the pair hypothesis ``(x, y)`` (row ``x K + y``) attacks ``x`` if it is
    ``allowed`` (a float mask), else ``y`` if that is, else waits."""
    k = allowed.shape[-1]
    eye = jnp.eye(k, dtype=allowed.dtype)
    first = eye[:, None, :] * allowed[:, None, None]  # (x, y, K)
    second = eye[None, :, :] * ((1.0 - allowed)[:, None, None] * allowed[None, :, None])
    return (first + second).reshape(k * k, k)


def particle_distributions(particles: jax.Array, view: AttackerView) -> jax.Array:
    """``(P, K)``: :func:`~patrolrl.game.family.member_distribution` of every particle, times
    ``1 - h``, computed for the whole bank at once in log space (one product of the weights
    with the features' logs): a feature of 0 counts as a log of ``-1e4``, so under a
    positive weight (all the prior draws) it scores next to nothing, as it does exactly."""
    fdt = view.idle.dtype
    k = view.vertex_mask.shape[-1]
    feats = jnp.stack([view.idle, view.avg, view.values, view.preference])  # (4, K)
    logf = jnp.where(feats > 0, jnp.log(jnp.where(feats > 0, feats, 1.0)), -1e4)
    w = particles[:, :4].astype(fdt)
    logs = jnp.sum(w[:, :, None] * logf[None], axis=1)  # (P, K)
    occupied = view.occupied_mask
    subset, beta, wait = particles[:, 4:5] > 0, particles[:, 5:6], particles[:, 6:7] > 0
    cand = view.vertex_mask[None] & jnp.where(subset, view.subset_mask[None], True)
    cand = cand & (wait | ~occupied[None])
    masked = jnp.where(cand, logs, -jnp.inf)
    top = jnp.max(masked, axis=-1, keepdims=True)
    greedy = jax.nn.one_hot(jnp.argmax(masked, axis=-1), k, dtype=fdt)
    finite = jnp.where(jnp.isfinite(beta), beta, 1.0)
    odds = jnp.where(cand, jnp.exp(finite * (masked - jnp.where(jnp.isfinite(top), top, 0.0))), 0.0)
    drawn = odds / jnp.maximum(jnp.sum(odds, axis=-1, keepdims=True), _TINY)
    probs = jnp.where(jnp.isinf(beta), greedy, drawn) * jnp.any(cand, axis=-1, keepdims=True)
    probs = jnp.where(occupied[None], 0.0, probs)
    return probs * (1.0 - particles[:, THETA_SIZE:])


def _posterior(b: BeliefState, params) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``(posterior (H,), weight per unit of mass (H,), attacking mass (H, K))``."""
    nd = params.num_deadlines.astype(b.mass.dtype)
    attacking = jnp.sum(b.mass, axis=(1, 3)) / nd  # (H, K)
    epoch = jnp.sum(b.wait, axis=-1) / nd + jnp.sum(attacking, axis=-1)  # (H,)
    logp = b.log_evidence + jnp.log(jnp.maximum(epoch, _TINY))
    posterior = jax.nn.softmax(logp)
    return posterior, posterior / jnp.maximum(epoch, _TINY), attacking


def _predicted_target(posterior: jax.Array, probs: jax.Array) -> jax.Array:
    odds = jnp.sum(posterior[:, None] * probs, axis=0)
    return odds / jnp.maximum(jnp.sum(odds), _TINY)


def init_belief(params, view: AttackerView | None = None) -> BeliefState:
    """The filter at reset: every (hypothesis, deadline) waits since time 0; ``view`` (the
    attacker's view at reset) gives a particle block's predicted target, else it is zero."""
    h, k = len(hypothesis_names(params)), params.num_vertices
    fdt = params.dist.dtype
    dmask = _deadline_mask(params.deadlines, params.num_deadlines).astype(fdt)
    particles = params.obs.belief_mode == "particles"
    # particles: the attacks under way merge over deadlines (those started at one time on
    # one vertex end together), so the bank's size costs no factor |D|
    d = 1 if particles else params.deadlines.shape[-1]
    shape = (h, d, k, PARTICLE_SLOTS if particles else SLOTS)
    b = BeliefState(
        log_evidence=_log_prior(params),
        spawn=jnp.zeros((), fdt),
        wait=jnp.broadcast_to(dmask, (h, dmask.shape[0])),
        mass=jnp.zeros(shape, fdt),
        end=jnp.full(shape, jnp.inf, fdt),
        t=jnp.zeros((), fdt),
        head=jnp.zeros((h, 1, k) if particles else (0,), jnp.int32),
        summary=jnp.zeros(3 * k + 2 if particles else 0, fdt),
    )
    if not particles:
        return b
    probs = hypothesis_distributions(view, params) if view is not None else None
    return b.replace(summary=_summary(b, params, probs))


def _summary(b: BeliefState, params, probs: jax.Array | None) -> jax.Array:
    """The particle block of ``b`` (module docstring); ``probs`` (hypothesis_distributions
    now) gives the predicted target, zero without it."""
    posterior, weight, attacking = _posterior(b, params)
    real = params.vertex_mask
    threat = jnp.where(real, jnp.sum(weight[:, None] * attacking, axis=0), 0.0)
    nd = params.num_deadlines.astype(b.mass.dtype)
    left = jnp.sum(jnp.where(b.mass > 0, b.mass * (b.end - b.t), 0.0), axis=(1, 3)) / nd
    fraction = jnp.sum(weight[:, None] * left, axis=0) / jnp.maximum(threat, _TINY)
    fraction = jnp.where(real & (threat > 0), jnp.clip(fraction / params.attack_times, 0, 1), 0)
    target = jnp.zeros_like(threat) if probs is None else _predicted_target(posterior, probs)
    possible = b.log_evidence > _IMPOSSIBLE / 2
    logs = jnp.where(posterior > 0, jnp.log(jnp.maximum(posterior, _TINY)), 0.0)
    entropy = -jnp.sum(posterior * logs) / jnp.log(jnp.maximum(jnp.sum(possible), 2.0))
    fit = jnp.stack([posterior[len(params.known)], entropy])
    return jnp.concatenate([threat, fraction, jnp.where(real, target, 0.0), fit])


def _switched(log_evidence: jax.Array, params) -> jax.Array:
    """The evidence after a capture when the attacker keeps its rule with odds ``1 - rho``
    and draws another from the prior with odds ``rho`` (``ObsConfig.belief_switch``): a
    hidden Markov chain over the hypotheses, so after each capture every hypothesis keeps at
    least ``rho`` times its prior."""
    rho = params.obs.belief_switch
    log_prior = _log_prior(params)
    mix = (1.0 - rho) * jax.nn.softmax(log_evidence) + rho * jax.nn.softmax(log_prior)
    possible = log_prior > _IMPOSSIBLE / 2
    return jnp.where(possible, jnp.log(jnp.maximum(mix, _TINY)), _IMPOSSIBLE).astype(
        log_evidence.dtype
    )


def _first_free(free: jax.Array) -> jax.Array:
    """The first free slot along the last axis, or the last slot if none is free, as a mask
    (elementwise, unrolled over the ``SLOTS`` slots: an argmax is a slow reduction on CPU)."""
    taken = jnp.zeros(free.shape[:-1], bool)
    first = []
    for i in range(SLOTS):
        first.append(free[..., i] & ~taken)
        taken = taken | free[..., i]
    first[-1] = first[-1] | ~taken
    return jnp.stack(first, axis=-1)


def update_belief(
    b: BeliefState, t: jax.Array, view: AttackerView, captured: jax.Array, params
) -> BeliefState:
    """One transition of the filter; ``view`` is the attacker's view after the move."""
    fdt = b.mass.dtype
    k = b.mass.shape[2]
    particles = params.obs.belief_mode == "particles"
    dmask = _deadline_mask(params.deadlines, params.num_deadlines)
    nd = params.num_deadlines.astype(fdt)

    # 1. Resolve the hypothetical attacks under way. The capture predictions are all at the
    # patroller's vertex: their mass is that column's.
    m_pos, e_pos = b.mass[:, :, view.pos, :], b.end[:, :, view.pos, :]
    likelihood = jnp.sum(jnp.where((m_pos > 0) & (t <= e_pos), m_pos, 0.0), axis=(1, 2)) / nd
    log_evidence = jnp.where(
        captured, b.log_evidence + jnp.log(jnp.maximum(likelihood, _TINY)), b.log_evidence
    )
    if params.obs.belief_switch:  # the attacker may redraw its rule as it re-spawns
        log_evidence = jnp.where(captured, _switched(log_evidence, params), log_evidence)
    # (a barrier: fused with the sum above, XLA's CPU loops over the slots run ~3x slower)
    mass, end, log_evidence = jax.lax.optimization_barrier((b.mass, b.end, log_evidence))
    # Every attack at the patroller's vertex is resolved (caught, or ruled out as ended),
    # as is every attack elsewhere that has ended; a slot's end is read only where it holds
    # mass, so a freed slot keeps its stale end.
    at_pos = (jnp.arange(k) == view.pos)[None, None, :, None]
    mass = jnp.where(captured | at_pos | (t > end), 0.0, mass)
    wait = jnp.where(captured, jnp.broadcast_to(dmask.astype(fdt), b.wait.shape), b.wait)
    spawn = jnp.where(captured, t, b.spawn)

    # 2. Start attacks where the deadline has passed.
    eligible = (t >= spawn + params.deadlines) & dmask  # (D,)
    probs = hypothesis_distributions(view, params)  # (H, K)
    moving = jnp.where(eligible[None, :], wait, 0.0)  # (A, D)
    wait = wait - moving * jnp.sum(probs, axis=-1)[:, None]
    if particles:  # one set of slots over the deadlines
        new = (jnp.sum(moving, axis=1)[:, None] * probs)[:, None, :]  # (H, 1, K)
    else:
        new = moving[:, :, None] * probs[:, None, :]  # (A, D, K)
    free = mass == 0
    head = b.head
    if particles:  # the ring's next slot (BeliefState.head)
        put = jnp.arange(PARTICLE_SLOTS) == head[..., None]
        head = jnp.where(new > 0, jnp.where(head + 1 < PARTICLE_SLOTS, head + 1, 0), head)
    else:
        put = _first_free(free)
    put = put & (new > 0)[..., None]
    new_end = (t + params.attack_times)[None, None, :, None]
    end = jnp.where(put & free, new_end, end)
    mass = mass + jnp.where(put, new[..., None], 0.0)
    b = BeliefState(log_evidence, spawn, wait, mass, end, t, head, b.summary)
    return b.replace(summary=_summary(b, params, probs)) if particles else b


def capture_odds(b: BeliefState, t: jax.Array, pos: jax.Array, params) -> jax.Array:
    """The filter's chance that arriving at ``pos`` at time ``t`` captures an attack, from
    ``b`` before this transition's update: the posterior-weighted mass of the attacks under
    way at ``pos`` that end no earlier than ``t``. Under domain randomization over the known
    models this is the expected capture given what the patroller has seen (exact while the
    filter is), so ``capture_reward`` times it is an unbiased, lower-variance stand-in for
    the sampled reward (``TrainConfig.reward_signal``)."""
    _, weight, _ = _posterior(b, params)
    m_pos, e_pos = b.mass[:, :, pos, :], b.end[:, :, pos, :]
    nd = params.num_deadlines.astype(b.mass.dtype)
    hit = jnp.sum(jnp.where((m_pos > 0) & (t <= e_pos), m_pos, 0.0), axis=(1, 2)) / nd
    return jnp.clip(jnp.sum(weight * hit), 0.0, 1.0)


def belief_posterior(b: BeliefState, params) -> tuple[jax.Array, jax.Array]:
    """``(posterior over the H hypotheses, P(an attack is under way at each vertex))``."""
    posterior, weight, attacking = _posterior(b, params)
    threat = jnp.sum(weight[:, None] * attacking, axis=0)
    return posterior, jnp.where(params.vertex_mask, threat, 0.0)


def belief_block(b: BeliefState, params) -> list[jax.Array]:
    """The observation's belief block, in order (module docstring): ``[posterior, threat]``
    (``models``), or ``[threat, time left, predicted target, (catch-all, entropy)]``
    (``particles``)."""
    if params.obs.belief_mode == "particles":
        k = params.num_vertices
        return [b.summary[:k], b.summary[k : 2 * k], b.summary[2 * k : 3 * k], b.summary[3 * k :]]
    posterior, threat = belief_posterior(b, params)
    return [_per_model(posterior, params), threat]


def model_posterior(b: BeliefState, params) -> jax.Array:
    """``(A,)``: the posterior of each known model (models mode), a model and its hesitant
    copy (``ObsConfig.belief_hesitation``) summed: the block's entries."""
    return _per_model(belief_posterior(b, params)[0], params)


def _per_model(posterior: jax.Array, params) -> jax.Array:
    a = len(params.known)
    return posterior[:a] + posterior[-a:] if params.obs.belief_hesitation else posterior
