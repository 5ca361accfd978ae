"""The patrolling game: pure JAX dynamics, the attacker models, a reference step and a viewer."""

from patrolrl.game.attacker_files import load_attacker_file
from patrolrl.game.attackers import (
    AttackerSet,
    AttackerView,
    argmax_allowed,
    attacker_index,
    attacker_names,
    attacker_set,
    register_attacker,
    unregister_attacker,
)
from patrolrl.game.env import (
    attacker_weights,
    make_params,
    observation,
    reset,
    reset_from_draws,
    stack_params,
    step,
    step_autoreset,
    transition,
    with_attacker,
)
from patrolrl.game.types import EnvParams, EnvState, ObsConfig, ResetDraws, StepDraws

__all__ = [
    "AttackerSet",
    "AttackerView",
    "EnvParams",
    "EnvState",
    "ObsConfig",
    "ResetDraws",
    "StepDraws",
    "argmax_allowed",
    "attacker_index",
    "attacker_names",
    "attacker_set",
    "attacker_weights",
    "load_attacker_file",
    "make_params",
    "observation",
    "register_attacker",
    "reset",
    "reset_from_draws",
    "stack_params",
    "step",
    "step_autoreset",
    "transition",
    "unregister_attacker",
    "with_attacker",
]
