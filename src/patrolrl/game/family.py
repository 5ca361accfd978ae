"""The scoring family of attackers (SPEC section 3): one parametric attacker whose members
include the six models, so that domain randomization can range over behaviours.

A member is ``theta = (w_idle, w_avg, w_value, w_pref, subset, beta, occupied)``, held as a
float vector of :data:`THETA_SIZE` entries (``subset`` and ``occupied = wait`` as 0/1,
``beta = inf`` as ``inf``). It scores vertex ``i`` by
``idle[i]^w_idle * avg[i]^w_avg * v[i]^w_value * p[i]^w_pref`` (``0^0 = 1``), over the real
vertices (MISA's subset only when ``subset``; the occupied vertex only when ``occupied =
wait``, where picking it means waiting), and picks the best (``beta = inf``, ties to the
lowest index) or draws one with probability proportional to ``score^beta``.

Members are named ``score:idle=W,avg=W,value=W,pref=W,subset=yes|no,beta=B|inf,
occupied=avoid|wait`` (an omitted weight is 0; the defaults are ``subset=no,beta=inf,
occupied=avoid``): :func:`parse_member` reads a name, :func:`member_name` writes the
canonical one. :data:`FAMILY` names the whole family under its default prior
(:func:`prior_theta`), a member drawn per game at reset. Every function here is jittable and
reads a member as data, so a batch of games can each face a different one.

Beyond the SPEC, :data:`PRIORITY` names a second kind of attacker drawn per game: an
intruder with fixed preferences over the assets, whatever the idleness. It attacks its
favourite vertex ``first``, or while a patroller stands there its fallback ``second``; a
quarter of them have no fallback and wait instead (a fixed target). With one patroller these
two vertices are the whole of any fixed priority order (only one vertex is ever occupied), so
the ``K (K - 1)`` pairs and ``K`` fixed targets are every intruder of that kind; the least
valuable vertex, or a member of the family that reads only the static arrays, is one of them.
A game's pair follows its family member in ``theta`` (:func:`priority_pair`).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp

from patrolrl.errors import PatrolError
from patrolrl.game.indices import categorical_from_uniform, index_from_uniform

FAMILY = "FAMILY"
PRIORITY = "PRIORITY"
PREFIX = "score:"
THETA_SIZE = 7
WEIGHTS = ("idle", "avg", "value", "pref")
# Uniform draws a prior member takes (prior_theta).
PRIOR_DRAWS = 9

# The six models as members (SPEC section 3): a member at one of these points plays the
# same game as the model, draw for draw.
SIX: dict[str, tuple[float, ...]] = {
    "MIA": (1.0, 0.0, 0.0, 0.0, 0.0, math.inf, 0.0),
    "AIA": (0.0, 1.0, 0.0, 0.0, 0.0, math.inf, 0.0),
    "MISA": (1.0, 0.0, 0.0, 0.0, 1.0, math.inf, 0.0),
    "SIA": (1.0, 0.0, 1.0, 0.0, 0.0, math.inf, 0.0),
    "MVA": (0.0, 0.0, 1.0, 0.0, 0.0, math.inf, 1.0),
    "PA": (0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0),
}


def is_member_name(name: str) -> bool:
    """Whether ``name`` names a member (``score:...``), the family (``family``) or the
    intruders of fixed priorities (``priority``), drawn per game like the family's members:
    ``dr`` draws none of them."""
    text = name.strip().lower()
    return text.startswith(PREFIX) or text in (FAMILY.lower(), PRIORITY.lower())


def parse_member(text: str) -> tuple[float, ...]:
    """``theta`` of a member named ``score:key=value,...``; a bad name is a one-line
    :class:`PatrolError` naming the key."""
    body = text.strip()
    if not body.lower().startswith(PREFIX):
        raise PatrolError(f"attacker {text!r}: a family member starts with {PREFIX!r}")
    w = dict.fromkeys(WEIGHTS, 0.0)
    subset, beta, wait = False, math.inf, False
    seen: set[str] = set()
    for part in filter(None, (p.strip() for p in body[len(PREFIX) :].split(","))):
        key, sep, value = (s.strip().lower() for s in part.partition("="))
        if not sep or not value:
            raise PatrolError(f"attacker {text!r}: {part!r} is not key=value")
        if key in seen:
            raise PatrolError(f"attacker {text!r}: {key} is given twice")
        seen.add(key)
        if key not in (*WEIGHTS, "subset", "beta", "occupied"):
            keys = ", ".join((*WEIGHTS, "subset", "beta", "occupied"))
            raise PatrolError(f"attacker {text!r}: unknown key {key!r} (one of {keys})")
        try:
            if key in w:
                w[key] = float(value)
                if not math.isfinite(w[key]):
                    raise ValueError
            elif key == "subset":
                subset = {"yes": True, "no": False}[value]
            elif key == "occupied":
                wait = {"wait": True, "avoid": False}[value]
            else:
                beta = math.inf if value == "inf" else float(value)
                if not beta > 0:
                    raise ValueError
        except (ValueError, KeyError):
            raise PatrolError(f"attacker {text!r}: bad value {value!r} for {key}") from None
    if w["idle"] < 0 or w["avg"] < 0:
        raise PatrolError(f"attacker {text!r}: idle and avg weights must be >= 0")
    return (*(w[k] for k in WEIGHTS), float(subset), beta, float(wait))


def member_name(theta: tuple[float, ...]) -> str:
    """The canonical name of member ``theta`` (weights of 0 and default settings left out)."""
    parts = [f"{k}={theta[i]:g}" for i, k in enumerate(WEIGHTS) if theta[i] != 0]
    if theta[4]:
        parts.append("subset=yes")
    if math.isfinite(theta[5]):
        parts.append(f"beta={theta[5]:g}")
    if theta[6]:
        parts.append("occupied=wait")
    return PREFIX + ",".join(parts)


def _power(x: jax.Array, w: jax.Array) -> jax.Array:
    """``x ** w`` with ``0^0 = 1``, exact for ``w`` of 0 and 1 (the six models' weights)."""
    safe = jnp.where(x > 0, x, 1.0)
    general = jnp.where(x > 0, jnp.exp(w * jnp.log(safe)), jnp.where(w > 0, 0.0, jnp.inf))
    return jnp.where(w == 0, 1.0, jnp.where(w == 1, x, general))


def _features(view: Any) -> tuple[jax.Array, ...]:
    return view.idle, view.avg, view.values, view.preference


def scores(theta: jax.Array, view: Any) -> tuple[jax.Array, jax.Array]:
    """``(score (K,), candidate mask (K,))`` of member ``theta`` in ``view`` (an
    :class:`~patrolrl.game.attackers.AttackerView`). A vertex with a zero feature under a
    negative weight (a zero preference, SPEC section 3) is no candidate."""
    theta = jnp.asarray(theta, view.idle.dtype)
    s = jnp.ones_like(view.idle)
    cand = view.vertex_mask
    for i, f in enumerate(_features(view)):
        s = s * _power(f, theta[i])
        cand = cand & ~((f <= 0) & (theta[i] < 0))
    occupied = view.occupied_mask
    cand = cand & jnp.where(theta[4] > 0, view.subset_mask, True)
    cand = cand & jnp.where(theta[6] > 0, True, ~occupied)
    return jnp.where(cand, s, 0.0), cand


def _draw_weights(theta: jax.Array, view: Any, s: jax.Array, cand: jax.Array) -> jax.Array:
    """A finite ``beta``'s odds over the candidates, ``score^beta`` up to a factor (computed
    from the log-scores, so no power overflows; ``score`` itself where ``beta = 1`` and
    every score is finite), or uniform if every candidate scores 0."""
    beta = jnp.where(jnp.isfinite(theta[5]), theta[5], 1.0)
    logs = jnp.zeros_like(s)
    for i, f in enumerate(_features(view)):
        term = jnp.where(f > 0, theta[i] * jnp.log(jnp.where(f > 0, f, 1.0)), -jnp.inf)
        logs = logs + jnp.where(theta[i] == 0, 0.0, term)
    logs = jnp.where(cand, logs, -jnp.inf)
    top = jnp.max(logs)
    scaled = jnp.where(cand & (logs > -jnp.inf), jnp.exp(beta * (logs - top)), 0.0)
    direct = (beta == 1) & jnp.all(jnp.isfinite(s))
    odds = jnp.where(direct, jnp.where(cand, s, 0.0), jnp.where(top > -jnp.inf, scaled, 0.0))
    return jnp.where(jnp.any(odds > 0), odds, cand.astype(s.dtype))


def member_pick(theta: jax.Array, view: Any) -> tuple[jax.Array, jax.Array]:
    """Member ``theta``'s ``(target, can_pick)``: it waits when it has no candidate or picks
    the occupied vertex (``occupied = wait``). A finite ``beta`` draws with ``view.draw``."""
    theta = jnp.asarray(theta, view.idle.dtype)
    s, cand = scores(theta, view)
    best = jnp.argmax(jnp.where(cand, s, -jnp.inf)).astype(jnp.int32)
    drawn = categorical_from_uniform(view.draw, _draw_weights(theta, view, s, cand))
    target = jnp.where(jnp.isinf(theta[5]), best, drawn)
    return target, jnp.any(cand) & ~view.occupied_mask[target]


def member_distribution(theta: jax.Array, view: Any) -> jax.Array:
    """``(K,)``: member ``theta``'s probability of starting an attack on each vertex now
    (the rest of the mass waits), for the belief filter."""
    theta = jnp.asarray(theta, view.idle.dtype)
    s, cand = scores(theta, view)
    k = s.shape[-1]
    best = jnp.argmax(jnp.where(cand, s, -jnp.inf))
    greedy = jax.nn.one_hot(best, k, dtype=s.dtype) * jnp.any(cand)
    odds = _draw_weights(theta, view, s, cand)
    drawn = odds / jnp.maximum(jnp.sum(odds), 1e-30)
    probs = jnp.where(jnp.isinf(theta[5]), greedy, drawn)
    return jnp.where(view.occupied_mask, 0.0, probs)


def prior_theta(u: jax.Array) -> jax.Array:
    """A member drawn from the default prior (SPEC section 3) with :data:`PRIOR_DRAWS`
    uniforms ``u``: each feature on with probability 1/2, drawn again if none is (the same
    as a uniform draw of one of the 15 non-empty sets), with weight ``U(0.5, 2)``; ``subset``
    with probability 1/4; ``beta = inf`` with probability 1/2, else log-uniform on
    ``[0.5, 20]``; ``occupied = wait`` with probability 1/4."""
    u = jnp.asarray(u)
    on_set = 1 + jnp.minimum(jnp.floor(u[0] * 15), 14).astype(jnp.int32)
    on = (on_set >> jnp.arange(4)) & 1
    weights = jnp.where(on > 0, 0.5 + 1.5 * u[1:5], 0.0)
    beta = jnp.where(
        u[6] < 0.5, jnp.inf, jnp.exp(jnp.log(0.5) + u[7] * (jnp.log(20.0) - jnp.log(0.5)))
    )
    subset = (u[5] < 0.25).astype(u.dtype)
    wait = (u[8] < 0.25).astype(u.dtype)
    return jnp.concatenate([weights, jnp.stack([subset, beta, wait])]).astype(u.dtype)


def priority_pair(
    u: jax.Array, num_real: jax.Array, favourites: jax.Array | None = None
) -> jax.Array:
    """``(first, second)`` of an intruder of fixed priorities (:data:`PRIORITY`) drawn with
    three of the member's uniforms ``u``: ``first`` uniform over the ``num_real`` real
    vertices (or with the weights ``favourites``, ``(K,)``, where given: a curriculum's),
    ``second`` uniform over the others, or ``-1`` (none: it waits while ``first`` is
    occupied) with probability 1/4."""
    u = jnp.asarray(u)
    n = jnp.asarray(num_real, jnp.int32)
    if favourites is None:
        first = index_from_uniform(u[0], n)
    else:
        first = categorical_from_uniform(u[0], favourites)
    other = index_from_uniform(u[1], n - 1)
    second = jnp.where(other >= first, other + 1, other)
    second = jnp.where((u[2] < 0.25) | (n < 2), -1, second)
    return jnp.stack([first, second]).astype(u.dtype)


def priority_pick(pair: jax.Array, view: Any) -> tuple[jax.Array, jax.Array]:
    """The intruder ``pair = (first, second)``'s ``(target, can_pick)``: ``first`` unless it
    is occupied, then ``second`` (none: it waits)."""
    first = jnp.asarray(pair[0]).astype(jnp.int32)
    second = jnp.asarray(pair[1]).astype(jnp.int32)
    allowed = view.allowed
    fallback = (second >= 0) & allowed[jnp.maximum(second, 0)]
    target = jnp.where(allowed[first], first, jnp.maximum(second, 0))
    return target, allowed[first] | fallback


def game_member_pick(view: Any) -> tuple[jax.Array, jax.Array]:
    """The family under its prior: the member drawn for this game (``view.theta``)."""
    return member_pick(view.theta, view)


def game_priority_pick(view: Any) -> tuple[jax.Array, jax.Array]:
    """An intruder of fixed priorities: the pair drawn for this game (``view.theta``, after
    the family's member)."""
    return priority_pick(view.theta[THETA_SIZE:], view)
