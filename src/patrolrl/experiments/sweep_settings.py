"""The settings a sweep may give, as pydantic types: the train settings and the instance options.

:func:`settings_model` is a model of every setting: the fields of
:class:`~patrolrl.training.config.TrainConfig` with their types (a list where the config holds a
tuple, as YAML gives it), ``steps`` and the instance options, with the checks a value can have
on its own: ``hidden`` takes positive integers, ``topology`` delaunay or complete. The attacker
models are the trainer's to read (:func:`~patrolrl.experiments.sweep_schema.check_trials`).
:data:`PBT_MUTABLE` lists the settings that PBT may change while a trial trains.
"""

import dataclasses
import functools
import typing
from types import UnionType
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, create_model

from patrolrl.experiments.sweep import ALIASES, INSTANCE_KEYS
from patrolrl.training.config import TrainConfig

# The settings PBT may change while a trial trains: none of them shapes the networks, the
# game or the batch, so a trial can go on from another's checkpoint under new values.
PBT_MUTABLE = (
    "lr",
    "lr_decay_rate",
    "clip_eps",
    "ent_coef",
    "vf_coef",
    "gamma",
    "gae_lambda",
    "max_grad_norm",
    "update_epochs",
    "distill_coef",
    "adaptive_temperature",
    "adaptive_floor",
)

Positive = Annotated[int, Field(gt=0)]


SETTING_TYPES: dict[str, Any] = {
    "hidden": list[Positive],
    "lr": Annotated[float, Field(gt=0)],
    "clip_eps": Annotated[float, Field(gt=0)],
    **{
        k: Positive
        for k in (
            "total_steps",
            "num_envs",
            "num_steps",
            "update_epochs",
            "num_minibatches",
            "horizon",
            "log_every",
            "checkpoint_every_steps",
        )
    },
    # the instance options and aliases, beside the train settings
    "vertices": Annotated[int, Field(ge=2)],
    "instance_seed": int,
    "instance": str,
    "deadlines": Literal["scaled", "absolute"],
    "topology": Literal["delaunay", "complete"],
    "steps": Positive,
}


def _yaml_type(hint: Any) -> Any:
    """A config field's type as YAML gives it: a list where the config holds a tuple."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        return list[_yaml_type(args[0])]
    if origin in (Union, UnionType):
        return Union[tuple(_yaml_type(a) for a in args)]  # noqa: UP007
    return hint


@functools.cache
def settings_model() -> type[BaseModel]:
    """A model of every setting a sweep may give (``seed`` is the sweep's ``seeds``)."""
    hints = typing.get_type_hints(TrainConfig)
    fields: dict[str, Any] = {
        f.name: (_yaml_type(hints[f.name]), None)
        for f in dataclasses.fields(TrainConfig)
        if f.name != "seed"
    }
    fields.update({k: (t, None) for k, t in SETTING_TYPES.items() if k in fields})
    fields.update({k: (SETTING_TYPES[k], None) for k in (*INSTANCE_KEYS, *ALIASES)})
    config = ConfigDict(extra="forbid", strict=True, arbitrary_types_allowed=True)
    return create_model("Settings", __config__=config, **fields)
