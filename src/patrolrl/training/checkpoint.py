"""Checkpoints and saved policies: msgpack files written atomically.

A checkpoint is the whole learner (network, optimizer, normalization statistics, the games in
progress, the random key: :class:`~patrolrl.training.ppo.Learner`, or an attacker's), so that
a resumed training continues exactly where it stopped. A policy file holds only what playing
needs: the network parameters and the observation statistics.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import jax
from flax import serialization

from patrolrl.errors import PatrolError
from patrolrl.fileio import atomic_write_bytes

CHECKPOINT = "checkpoint.msgpack"  # a training's latest checkpoint, in its folder


def _raw_keys(tree: Any) -> Any:
    """Typed PRNG keys as their uint32 data (msgpack stores plain arrays only)."""

    def conv(x):
        if isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            return jax.random.key_data(x)
        return x

    return jax.tree.map(conv, tree)


def _typed_keys(tree: Any, template: Any) -> Any:
    def conv(x, t):
        if isinstance(t, jax.Array) and jax.dtypes.issubdtype(t.dtype, jax.dtypes.prng_key):
            return jax.random.wrap_key_data(x)
        return x

    return jax.tree.map(conv, tree, template)


def save_tree(path: str | os.PathLike[str], tree: Any) -> None:
    """Serialize a pytree (with PRNG keys) to ``path`` atomically."""
    data = serialization.to_bytes(jax.device_get(_raw_keys(tree)))
    atomic_write_bytes(Path(path), data)


# Statistics the learner has kept since a later release than some checkpoints: a checkpoint
# without them resumes with them as a fresh run's (training.curriculum.ModelStats).
FRESH_FIELDS = ("first_catch",)


def _unset_fields(state: Any, expected: Any) -> Any:
    """``state`` with the fields that ``expected`` holds as None and ``state`` lacks: fields
    added to the learner since the file was written, unused by the run (a checkpoint of an
    earlier release resumes); and with those of :data:`FRESH_FIELDS` it lacks (or holds as
    None) as a fresh run's (``expected``'s)."""
    if not isinstance(state, dict) or not isinstance(expected, dict):
        return state
    out = {k: _unset_fields(v, expected.get(k)) for k, v in state.items()}
    out.update({k: None for k, v in expected.items() if v is None and k not in state})
    fresh = [k for k in FRESH_FIELDS if expected.get(k) is not None and state.get(k) is None]
    out.update({k: expected[k] for k in fresh})
    return out


def load_tree(path: str | os.PathLike[str], template: Any) -> Any:
    """Read a pytree saved by :func:`save_tree`, shaped like ``template``."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise PatrolError(f"{path}: no such checkpoint") from None
    target = _raw_keys(template)
    expected = serialization.to_state_dict(target)
    try:
        state = _unset_fields(serialization.msgpack_restore(data), expected)
        raw = serialization.from_state_dict(target, state)
    except Exception as exc:  # msgpack and shape errors: a corrupt or foreign file
        raise PatrolError(f"{path}: not a checkpoint of this run ({type(exc).__name__})") from None
    return _typed_keys(raw, template)
