"""patrolrl: adversarial graph patrolling with deep reinforcement learning.

Importing the package registers the Gymnasium environment ``patrolrl/Patrol-v0``.
"""

from __future__ import annotations

import gymnasium

from patrolrl.errors import InstanceError, PatrolError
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

ENV_ID = "patrolrl/Patrol-v0"
if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="patrolrl.gym_env:PatrolEnv",
        vector_entry_point="patrolrl.vector_env:PatrolVectorEnv",
    )
