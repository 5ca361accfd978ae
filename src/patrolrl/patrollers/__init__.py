"""Patrollers: the baselines (MI-P, Random; the team baselines HCR and Cyclic) and learned
policies, behind one interface.

:func:`get_patroller` resolves what a user names: ``mip``, ``random``, ``hcr``, ``cyclic``,
``pretrained`` (the shipped graph network), or a training run directory (a learned policy).
``mip`` is the MI-P team (:mod:`patrolrl.patrollers.team`), which with one patroller is MI-P
exactly.
"""

from __future__ import annotations

import os

from patrolrl.errors import PatrolError
from patrolrl.patrollers.base import (
    Apply,
    Patroller,
    PatrollerSpec,
    as_apply,
    bind,
    size_mismatch,
    team_mismatch,
    trained_team,
)
from patrolrl.patrollers.baselines import max_idleness_patroller, random_patroller
from patrolrl.patrollers.team import cyclic_spec, hcr_team, mip_team

BASELINES: dict[str, Patroller] = {"mip": mip_team, "random": random_patroller, "hcr": hcr_team}
DISPLAY_NAMES = {"mip": "MI-P", "random": "Random", "hcr": "HCR", "cyclic": "Cyclic"}
TEAM_BASELINES = ("mip", "hcr", "cyclic")  # the baselines that play as a team (SPEC section 7)

__all__ = [
    "BASELINES",
    "Apply",
    "Patroller",
    "as_apply",
    "bind",
    "PatrollerSpec",
    "get_patroller",
    "max_idleness_patroller",
    "random_patroller",
    "size_mismatch",
    "team_mismatch",
    "trained_team",
]


def get_patroller(name: str | os.PathLike[str], greedy: bool = False) -> PatrollerSpec:
    """Resolve ``mip``, ``random``, ``pretrained`` (the shipped graph network), a training
    run directory or a mixture directory."""
    text = os.fspath(name)
    if text.lower() == "cyclic":
        return cyclic_spec()
    if text.lower() in BASELINES:
        return PatrollerSpec(DISPLAY_NAMES[text.lower()], BASELINES[text.lower()])
    if text.lower() == "pretrained":
        from patrolrl.patrollers.learned import load_patroller
        from patrolrl.training.policy import resolve_run

        return load_patroller(resolve_run(text), greedy=greedy)
    if os.path.isdir(text):
        from patrolrl.patrollers.learned import load_patroller
        from patrolrl.patrollers.mixture import MIXTURE, load_mixture

        if os.path.exists(os.path.join(text, MIXTURE)):
            return load_mixture(text, greedy=greedy)

        return load_patroller(text, greedy=greedy)
    raise PatrolError(
        f"--patroller: {text!r} is neither a baseline ({', '.join(DISPLAY_NAMES)}), pretrained, "
        "a run directory nor a mixture directory"
    )
