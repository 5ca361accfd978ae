"""Traced programs kept on disk, so that a second process neither traces nor lowers them.

JAX's persistent compilation cache (:mod:`patrolrl.cache`) saves the compile, but a new
process still traces and lowers every program to find its cache key, and for the PPO update
that is most of a warm start. :func:`cached_update` keeps the update as a serialized
:mod:`jax.export` module instead: a later process deserializes it, and the compile of the
small program that calls it hits the persistent cache. Nothing is traced again.

A module is reused only under the same key: the program's name, the caller's settings, the
structure, shapes and dtypes of the arguments, the jax and jaxlib versions, the backend and
device kind, and a hash of patrolrl's own source files (so any change to the code traces
afresh). It is used only when the compilation cache is on (the CLI's default;
``--no-cache`` turns both off). The module is the same program, so results do not change
(``tests/test_cache.py`` checks them bit for bit); where export fails, or the cache folder
cannot be written, the plain ``jax.jit`` (or the module in memory) serves.

Within one process, a program is built once under the same key (with the arguments'
structure as it is, attacker functions and all, rather than as text): a second training of
the same settings and shapes (another seed, another instance of the size, the next run of an
experiment) calls the first one's compiled update, and :func:`cached_jit` does the same for
a program that is not kept on disk (a learner's ``init``). The last :data:`KEEP` programs
are kept.
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
import warnings
from collections import OrderedDict
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import jax

from patrolrl.cache import switched_on
from patrolrl.fileio import atomic_write_bytes, atomic_write_text


@functools.cache
def source_hash() -> str:
    """A hash of every Python file of the installed patrolrl package."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def export_dir() -> Path | None:
    """Where modules are kept: beside the compilation cache (``DIR-exported``), or None when
    it is off or ``PATROLRL_NO_EXPORT`` is set (to anything but ``0``): where most programs
    are built once, as in the test suite, exporting one costs more than it saves later."""
    folder = jax.config.jax_compilation_cache_dir
    if not folder or switched_on("PATROLRL_NO_EXPORT"):
        return None
    return Path(folder).with_name(Path(folder).name + "-exported")


def _structure(tree: Any) -> str:
    """A pytree's structure as text that is the same in every process (no addresses)."""
    return re.sub(r" at 0x[0-9a-fA-F]+", "", str(jax.tree.structure(tree)))


def tree_digest(tree: Any) -> str:
    """A hash of a pytree's structure (static fields included) and of its leaves: of what a
    program closes over, which becomes part of it. Arrays count by their bytes, any other
    leaf (a string, a number) by its text."""
    import numpy as np

    h = hashlib.sha256(_structure(tree).encode())
    for leaf in jax.tree.leaves(tree):
        if isinstance(leaf, jax.Array) and jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key):
            leaf = jax.random.key_data(leaf)
        if isinstance(leaf, jax.Array | np.ndarray | np.generic):
            a = np.asarray(leaf)
            h.update(str((a.shape, a.dtype)).encode())
            h.update(a.tobytes())
        else:
            h.update(re.sub(r" at 0x[0-9a-fA-F]+", "", repr(leaf)).encode())
    return h.hexdigest()


def _key(name: str, settings: Mapping[str, Any], leaves: list[Any], tree: str) -> str:
    import jaxlib

    parts = {
        "name": name,
        "settings": settings,
        "tree": tree,
        "leaves": [(tuple(x.shape), str(x.dtype)) for x in leaves],
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        # a module is locked to the backend it was exported on
        "backend": jax.default_backend(),
        "device": jax.devices()[0].device_kind,
        "source": source_hash(),
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:32]


KEEP = 16  # programs kept in memory, the most recently used
_PROGRAMS: OrderedDict[Any, Any] = OrderedDict()


def forget_programs() -> None:
    """Drop the programs kept in this process (as a new process starts)."""
    _PROGRAMS.clear()


def _signature(tree: Any, leaves: list[Any]) -> tuple:
    """Flattened arguments as a key: their structure (static fields included, as objects)
    and each leaf's shape and dtype."""
    return (tree, *((jax.numpy.shape(x), _dtype(x)) for x in leaves))


def _dtype(x: Any) -> Any:
    """An array's dtype, or a Python number's as JAX would make it (a float: float32)."""
    return x.dtype if hasattr(x, "dtype") else jax.numpy.result_type(x)


def _strong(x: Any) -> Any:
    """``x`` as the kept program returns its leaves: strongly typed and committed to its
    device. A first state is often neither (Flax's ``TrainState.create`` counts ``step`` from
    a Python 0, and ``init``'s outputs are not committed); without this, the second update
    would trace and compile the program again."""
    if getattr(x, "weak_type", not hasattr(x, "dtype")) or not getattr(x, "committed", True):
        x = jax.numpy.asarray(x, dtype=_dtype(x))
        return jax.device_put(x, next(iter(x.devices())))
    return x


def _kept(memo: Any, build: Callable[[], Any]) -> Any:
    """The program kept under ``memo``, built (and the oldest dropped) if there is none."""
    if memo not in _PROGRAMS:
        _PROGRAMS[memo] = build()
        while len(_PROGRAMS) > KEEP:
            _PROGRAMS.popitem(last=False)
    _PROGRAMS.move_to_end(memo)
    return _PROGRAMS[memo]


def cached_jit(
    fn: Callable[..., Any], name: str, settings: Mapping[str, Any]
) -> Callable[..., Any]:
    """``jax.jit(fn)``, kept in this process: a later ``cached_jit`` under the same ``name``
    and ``settings`` (what fixes the program beyond its arguments), called with arguments of
    the same structure and shapes, runs the first one's compiled program."""
    plain = jax.jit(fn)
    fixed_text = json.dumps(settings, sort_keys=True, default=str)

    def call(*args: Any) -> Any:
        leaves, tree = jax.tree.flatten(args)
        return _kept((name, fixed_text, _signature(tree, leaves)), lambda: plain)(*args)

    return call


def cached_update(
    update: Callable[[Any, Any], tuple[Any, dict[str, Any]]],
    name: str,
    settings: Mapping[str, Any],
) -> Callable[[Any, Any], tuple[Any, dict[str, Any]]]:
    """A jitted ``update(state, data) -> (state, metrics)``, whose new state has the old
    one's structure and whose metrics are a flat dict of arrays, kept in this process and on
    disk (module docstring) under ``name`` and ``settings`` (JSON-able: what fixes the
    program, beyond the arguments)."""
    plain = jax.jit(update)
    folder = export_dir()
    fixed_text = json.dumps(settings, sort_keys=True, default=str)

    def call(state: Any, data: Any) -> tuple[Any, dict[str, Any]]:
        state_leaves, state_tree = jax.tree.flatten(state)
        data_leaves, data_tree = jax.tree.flatten(data)
        leaves = [_strong(x) for x in state_leaves + data_leaves]

        def build() -> Any:  # the key (hashing, file reads) only for a new program
            if folder is not None:
                tree = jax.tree.structure((state, data))
                key = _key(name, settings, leaves, _structure((state, data)))
                found = _load(folder, key) or _export(update, folder, key, leaves, tree)
                if found is not None:
                    return found
            return plain, None

        memo = (name, fixed_text, folder, _signature((state_tree, data_tree), leaves))
        program, metric_names = _kept(memo, build)
        if metric_names is None:
            return program(state, data)
        out = program(*leaves)
        n_state = len(state_leaves)
        new_state = jax.tree.unflatten(state_tree, out[:n_state])
        return new_state, dict(zip(metric_names, out[n_state:], strict=True))

    return call


def _load(folder: Path, key: str):
    blob, meta = folder / f"{key}.bin", folder / f"{key}.json"
    if not (blob.exists() and meta.exists()):
        return None
    try:
        exported = jax.export.deserialize(bytearray(blob.read_bytes()))
        names = json.loads(meta.read_text())["metrics"]
    except Exception:  # a torn or foreign file: trace afresh
        return None
    return jax.jit(exported.call), names


def _export(update, folder: Path, key: str, leaves: list[Any], tree):
    names: list[str] = []

    def flat(*leaves):
        s, d = jax.tree.unflatten(tree, leaves)
        new, metrics = update(s, d)
        if jax.tree.structure(new) != jax.tree.structure(s):
            raise ValueError("the update changed its state's structure")
        names[:] = sorted(metrics)
        if not all(isinstance(metrics[k], jax.Array) for k in names):
            raise ValueError("the update's metrics are not a flat dict of arrays")
        return [*jax.tree.leaves(new), *(metrics[k] for k in names)]

    try:
        exported = jax.export.export(jax.jit(flat))(*leaves)
        blob = exported.serialize()
    except Exception as exc:  # the plain jit still works: say why, once
        warnings.warn(f"not keeping the update on disk ({exc})", stacklevel=3)
        return None
    try:
        atomic_write_text(folder / f"{key}.json", json.dumps({"metrics": names}) + "\n")
        atomic_write_bytes(folder / f"{key}.bin", bytes(blob))
    except OSError as exc:  # a full or read-only cache folder: keep the module in memory only
        warnings.warn(f"not keeping the update on disk ({exc})", stacklevel=3)
    return jax.jit(exported.call), names
