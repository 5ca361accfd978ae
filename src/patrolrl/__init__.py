"""patrolrl: adversarial graph patrolling with deep reinforcement learning.

Importing the package registers the Gymnasium environment ``patrolrl/Patrol-v0``. The names
below are imported when first used, so that importing a light part of the package (the
command line's ``--help``, :mod:`patrolrl.errors`) does not import JAX.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from patrolrl.errors import InstanceError, PatrolError

if TYPE_CHECKING:
    from patrolrl.game import EnvParams, EnvState, ObsConfig, make_params, reset, step
    from patrolrl.instances import Instance, generate_instance, load_instance

__version__ = "0.1.0"

__all__ = [
    "EnvParams",
    "EnvState",
    "Instance",
    "InstanceError",
    "ObsConfig",
    "PatrolError",
    "generate_instance",
    "load_instance",
    "make_params",
    "reset",
    "step",
]

_LAZY = {
    "EnvParams": "patrolrl.game",
    "EnvState": "patrolrl.game",
    "ObsConfig": "patrolrl.game",
    "make_params": "patrolrl.game",
    "reset": "patrolrl.game",
    "step": "patrolrl.game",
    "Instance": "patrolrl.instances",
    "generate_instance": "patrolrl.instances",
    "load_instance": "patrolrl.instances",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'patrolrl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


ENV_ID = "patrolrl/Patrol-v0"


def _register() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="patrolrl.gym_env:PatrolEnv",
            vector_entry_point="patrolrl.vector_env:PatrolVectorEnv",
        )


_register()
