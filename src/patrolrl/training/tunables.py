"""The PPO update's numeric settings as data: one compiled update for every value of them.

A training's update program closes over its config. Settings that fix shapes or the program's
structure (the network, the batch, the observation layout, the schedule's kind) must be part of
it; the numbers in :data:`TUNABLE` need not. :class:`Tunables` carries them as arrays, an
argument of the jitted update, so trainings that differ only in them (a sweep's trials over
``lr`` and ``clip_eps``, a PBT trial going on under perturbed settings, a resume with a new
``ent_coef``) run one compiled program, kept in the process and on disk
(:mod:`patrolrl.exported`). :class:`Tuned` is the config the update reads, with those
numbers taken from the data.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
from flax import struct

# Read inside the update only as numbers (never in a Python branch or a shape).
TUNABLE = ("lr", "clip_eps", "ent_coef", "vf_coef", "gamma", "gae_lambda", "max_grad_norm")


@struct.dataclass
class Tunables:
    """The values of :data:`TUNABLE`, float32 scalars."""

    lr: Any
    clip_eps: Any
    ent_coef: Any
    vf_coef: Any
    gamma: Any
    gae_lambda: Any
    max_grad_norm: Any

    @classmethod
    def from_config(cls, config: Any) -> Tunables:
        return cls(**{k: jnp.float32(getattr(config, k)) for k in TUNABLE})


class Tuned:
    """``config`` with the :data:`TUNABLE` settings read from ``values`` (traced arrays, in an
    update that takes them as data); every other setting is ``config``'s."""

    def __init__(self, config: Any, values: Tunables) -> None:
        self._config, self._values = config, values

    def __getattr__(self, name: str) -> Any:
        if name in TUNABLE:
            return getattr(self._values, name)
        return getattr(self._config, name)


def without_tunables(settings: dict[str, Any]) -> dict[str, Any]:
    """A config's settings (``to_dict``) less :data:`TUNABLE`: what fixes an update program
    that takes them as data."""
    return {k: v for k, v in settings.items() if k not in TUNABLE}
