"""Attackers that learn (SPEC section 3): the game from the attacker's side, a PPO trainer
for best responses, and trained attackers that the game plays through its attacker interface.

- :mod:`patrolrl.adversaries.env`: :class:`AttackerGame`, a fixed patroller (or a mixture of
  patrollers) played to the attacker's decision points;
- :mod:`patrolrl.adversaries.train`: the attacker's PPO (the patroller's jitted PPO objective
  and update epochs) and its run directory, resumable;
- :mod:`patrolrl.adversaries.learned`: loading a trained attacker and handing it to the game.
"""

from patrolrl.adversaries.env import AttackerGame
from patrolrl.adversaries.learned import LearnedAttacker, load_attacker, with_learned_attackers
from patrolrl.adversaries.train import AttackerConfig, train_attacker

__all__ = [
    "AttackerConfig",
    "AttackerGame",
    "LearnedAttacker",
    "load_attacker",
    "train_attacker",
    "with_learned_attackers",
]
