"""A public suite of attackers no patroller trains against: the measure of generalization.

Each is what a real intruder might do, outside the six models: hesitate, mix rules, change
its mind, aim where the patroller cannot be in time, or play a member of the scoring family
away from the six points. :data:`ZOO` names them; :func:`zoo` registers the hand-written
ones as held out (on demand, never at import; no ``dr`` game or run draws a held-out model)
and returns every name, which ``patrolrl evaluate --attacker zoo`` plays.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from patrolrl.game.attackers import (
    AttackerView,
    argmax_allowed,
    register_attacker,
    registered_names,
)


def _second_idlest(view: AttackerView):
    """The second-idlest vertex: MIA's rule, one place down."""
    first, ok = argmax_allowed(view.idle, view.allowed)
    rest = view.allowed & (jnp.arange(view.idle.shape[-1]) != first)
    second, ok2 = argmax_allowed(view.idle, rest)
    return jnp.where(ok2, second, first), ok


def _unreachable(view: AttackerView):
    """Where the patroller can least be in time: the largest distance from it minus the
    attack's duration (ties to the idlest)."""
    slack = view.dist - view.attack_times
    return argmax_allowed(slack + 1e-6 * view.idle, view.allowed)


def _farthest(view: AttackerView):
    """The vertex farthest from the patroller."""
    return argmax_allowed(view.dist, view.allowed)


def _hesitant(view: AttackerView):
    """MIA's target, but at each chance it starts only with probability 1/2 (it waits)."""
    target, ok = argmax_allowed(view.idle, view.allowed)
    return target, ok & (view.draw < 0.5)


def _mind_changer(view: AttackerView):
    """At each attack, MIA's rule or SIA's (idleness times value), one or the other at
    random."""
    mia, ok = argmax_allowed(view.idle, view.allowed)
    sia, _ = argmax_allowed(view.idle * view.values, view.allowed)
    return jnp.where(view.draw < 0.5, mia, sia), ok


def _noisy_mia(view: AttackerView):
    """MIA with 30% of its choices a uniformly random vertex."""
    target, ok = argmax_allowed(view.idle, view.allowed)
    n = jnp.sum(view.allowed)
    nth = jnp.minimum(jnp.floor((view.draw - 0.7) / 0.3 * n), n - 1).astype(jnp.int32)
    random = jnp.argmax(jnp.cumsum(view.allowed) > nth).astype(jnp.int32)
    return jnp.where(view.draw >= 0.7, random, target), ok


def _least_value(view: AttackerView):
    """The least valuable vertex."""
    return argmax_allowed(-view.values, view.allowed)


def _patient(view: AttackerView):
    """Waits for a better moment: attacks the idlest vertex only once its idleness is at
    least its attack time, else waits."""
    target, ok = argmax_allowed(view.idle, view.allowed)
    return target, ok & (view.idle[target] >= view.attack_times[target])


def _one_hot(target, ok, view: AttackerView):
    return jax.nn.one_hot(target, view.vertex_mask.shape[-1]) * ok


def _hesitant_odds(view: AttackerView):
    return 0.5 * _one_hot(*argmax_allowed(view.idle, view.allowed), view)


def _mind_changer_odds(view: AttackerView):
    mia, ok = argmax_allowed(view.idle, view.allowed)
    sia, _ = argmax_allowed(view.idle * view.values, view.allowed)
    return 0.5 * (_one_hot(mia, ok, view) + _one_hot(sia, ok, view))


def _noisy_mia_odds(view: AttackerView):
    allowed = view.allowed.astype(view.idle.dtype)
    uniform = allowed / jnp.maximum(jnp.sum(allowed), 1.0)
    return 0.7 * _one_hot(*argmax_allowed(view.idle, view.allowed), view) + 0.3 * uniform


# The odds of the rules that read the draw, for a belief that weighs them (a specialist's):
# without them it would weigh each rule at the draw 0, as if it were deterministic
# (game.attackers.target_distributions never shows a rule the game's own draw).
ODDS = {"Z-HESITANT": _hesitant_odds, "Z-MIND": _mind_changer_odds, "Z-NOISY": _noisy_mia_odds}

# name: (description, a hand-written rule, or a member of the scoring family)
ZOO: dict[str, tuple[str, object]] = {
    "Z-SECOND": ("the second-idlest vertex", _second_idlest),
    "Z-UNREACH": ("distance minus attack time: where the patroller can least be in time",
                  _unreachable),
    "Z-FAR": ("the vertex farthest from the patroller", _farthest),
    "Z-HESITANT": ("MIA's target, starting only half the times it could", _hesitant),
    "Z-MIND": ("MIA or SIA, chosen afresh at each attack", _mind_changer),
    "Z-NOISY": ("MIA with 30% of its choices random", _noisy_mia),
    "Z-LEAST": ("the least valuable vertex", _least_value),
    "Z-PATIENT": ("MIA, but only once the idleness reaches the attack time", _patient),
    "score:idle=2,value=-1,beta=3": ("family: idle squared over value, drawn with beta 3",
                                     None),
    "score:avg=1,pref=1,beta=5,occupied=wait": ("family: mean idleness times preference",
                                                None),
}  # fmt: skip


def zoo() -> list[str]:
    """Register the suite's hand-written attackers (once) and return every name of it."""
    for name, (description, fn) in ZOO.items():
        if fn is not None and name not in registered_names():
            odds = ODDS.get(name)
            register_attacker(name, description, distribution=odds, held_out=True)(fn)  # type: ignore[arg-type]
    return list(ZOO)
