"""JAX's persistent compilation cache, so that a second process does not compile again.

The command line turns it on for every command (``--no-cache`` or ``PATROLRL_NO_CACHE=1``
turn it off). The folder is ``PATROLRL_CACHE_DIR``, by default ``patrolrl/jax`` under the
user's cache directory (``XDG_CACHE_HOME``, else ``~/.cache``). Library users call
:func:`enable_compile_cache` themselves. A cached program is the same executable, so results
do not change.
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """Where compiled programs are kept."""
    env = os.environ.get("PATROLRL_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "patrolrl" / "jax"


def enable_compile_cache(path: str | os.PathLike[str] | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache in ``path`` (default :func:`cache_dir`).

    Every program is cached, however quick its compilation. Returns the folder, or None when
    it cannot be created (the cache then stays off, and nothing else changes).
    """
    import jax

    folder = Path(path) if path is not None else cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


def switched_on(name: str) -> bool:
    """Whether the environment variable ``name`` is set to something other than ``0`` or
    empty (how ``PATROLRL_NO_CACHE`` and ``PATROLRL_NO_EXPORT`` are read)."""
    return os.environ.get(name, "") not in ("", "0")


def cache_enabled_by_default() -> bool:
    """False when ``PATROLRL_NO_CACHE`` is set to something other than ``0`` or empty."""
    return not switched_on("PATROLRL_NO_CACHE")
