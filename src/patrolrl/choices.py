"""The values of every enumerated setting, defined once, with no heavy import: the game's
observation options, the trainer's settings and what the command line checks before it
imports JAX."""

from __future__ import annotations

# The game (patrolrl.game.types.ObsConfig)
ORACLE_MODES = ("none", "always", "after-first-capture")
LAYOUTS = ("flat", "graph")
BELIEF_MODES = ("models", "particles")

# The trainer (patrolrl.training.config.TrainConfig)
DR_MODES = ("uniform", "balanced", "adaptive", "regret", "catch")
SCHEDULES = ("linear", "exponential", "constant")
POLICIES = ("mlp", "gru", "gnn")
DISTILL_WHEN = ("after-first-capture", "belief", "always")
ACTIVATIONS = ("tanh", "relu")
# what the learner is paid per transition: the sampled capture, or the belief's expected one
REWARD_SIGNALS = ("sampled", "expected")


def check_choice(value: str, choices: tuple[str, ...], option: str) -> str:
    """``value`` if it is one of ``choices``, else a one-line error naming ``option``."""
    if value not in choices:
        from patrolrl.errors import PatrolError

        raise PatrolError(f"{option}: unknown value {value!r} (choose from {', '.join(choices)})")
    return value


def split_attackers(spec: str) -> list[str]:
    """The names in a comma list of attackers, where a member of the scoring family keeps its
    own commas (``MIA,score:idle=1,beta=2`` is two names)."""
    names: list[str] = []
    for part in (p.strip() for p in spec.split(",")):
        if not part:
            continue
        member = bool(names) and names[-1].lower().startswith("score:")
        if member and "=" in part and not part.lower().startswith("score:"):
            names[-1] += "," + part
        else:
            names.append(part)
    return names
