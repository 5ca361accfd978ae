"""An attackers file (``--attackers-file``): the six models with their timing randomized.

``M-H30`` and ``M-H70`` (``M`` one of the six) pick their target by ``M``'s rule, but at each
chance to start an attack they start only with odds 0.7 and 0.3 (they hesitate with odds
``h`` = 0.3 and 0.7): the same targets as the six, at other times. Each declares its odds to
the belief filter (``h`` times the model's own are left waiting), so a run that trains
against them weighs them by their odds; exactly while at most ``game.belief.SLOTS`` of one
hypothesis's attacks overlap on a vertex (a hesitant one can start one at every step;
beyond that the filter merges them into the last slot, which keeps its earlier end).
The draw that decides whether to start is scaled back to
``[0, 1)`` for the model's own use (PA draws its target with it).

    patrolrl train --attackers-file scripts/hesitant_models.py \\
        --attackers MIA,AIA,MISA,SIA,MVA,PA,MIA-H30,...,PA-H70 --out runs/timing
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from patrolrl.game.attackers import AttackerView, attacker_set, register_attacker

SIX = ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")
HESITATIONS = (0.3, 0.7)


def hesitant(model: str, h: float) -> None:
    """Register ``model`` hesitating with odds ``h`` as ``MODEL-H<100 h>``."""
    models = attacker_set([model])
    pick = models.fns[0]
    go = 1.0 - h

    def distribution(view: AttackerView) -> jax.Array:
        return go * models.target_distributions(view)[0]  # the model's own odds, or its pick

    @register_attacker(
        f"{model}-H{round(100 * h)}",
        f"{model}'s target; at each chance it starts with odds {go:g}",
        distribution=distribution,
    )
    def fn(view: AttackerView) -> tuple[jax.Array, jax.Array]:
        target, ok = pick(view._replace(draw=jnp.minimum(view.draw / go, 1.0 - 1e-7)))
        return target, ok & (view.draw < go)


for _model in SIX:
    for _h in HESITATIONS:
        hesitant(_model, _h)
