"""Patrollers: the baselines (MI-P, Random) and learned policies, behind one interface.

:func:`get_patroller` resolves what a user names: ``mip``, ``random``, ``pretrained`` (the
shipped graph network), or a training run directory (a learned policy).
"""

from __future__ import annotations

import os

from patrolrl.errors import PatrolError
from patrolrl.patrollers.base import Apply, Patroller, PatrollerSpec, as_apply
from patrolrl.patrollers.baselines import max_idleness_patroller, random_patroller

BASELINES: dict[str, Patroller] = {"mip": max_idleness_patroller, "random": random_patroller}
DISPLAY_NAMES = {"mip": "MI-P", "random": "Random"}

__all__ = [
    "BASELINES",
    "Apply",
    "Patroller",
    "as_apply",
    "PatrollerSpec",
    "get_patroller",
    "max_idleness_patroller",
    "random_patroller",
]


def get_patroller(name: str | os.PathLike[str], greedy: bool = False) -> PatrollerSpec:
    """Resolve ``mip``, ``random``, ``pretrained`` (the shipped graph network), a training
    run directory or a mixture directory."""
    text = os.fspath(name)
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
        f"--patroller: {text!r} is neither a baseline ({', '.join(BASELINES)}), pretrained, "
        "a run directory nor a mixture directory"
    )
