"""XLA's compile settings for the test suite: ``conftest`` sets them before any JAX loads.

The tests' programs are tiny and run a few steps, so their compile dominates the suite. They
compile with XLA's backend (LLVM) optimizations off, which roughly halves it, and with the CPU
backend's loop emitters for fusions instead of its MLIR fusion emitters, which compile a PPO
update about 2.5 times faster (3.7 s against 1.4 s on one core). The HLO passes still run, so
the programs are the same; only their machine code differs. The workers and every process a
test starts inherit the settings through ``XLA_FLAGS``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from importlib import metadata

FLAGS = ("--xla_backend_optimization_level=0", "--xla_cpu_use_fusion_emitters=false")


def accepted(flag: str) -> bool:
    """Whether this jaxlib knows ``flag``: XLA aborts a process on an unknown flag, so a
    child process tries it first (a newer jaxlib may drop an emitter's switch)."""
    probe = "import jax.numpy as jnp; jnp.zeros(1).block_until_ready()"
    env = dict(os.environ, XLA_FLAGS=flag, JAX_PLATFORMS="cpu")
    done = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True)
    return done.returncode == 0


def set_flags(remembered: Callable[[str, Callable[[], bool]], bool] | None = None) -> str:
    """Add :data:`FLAGS` to ``XLA_FLAGS`` (once: a worker finds them set by the controller).

    Whether the installed jaxlib knows the emitters' switch takes a child process that loads
    JAX (seconds); ``remembered(key, ask)`` may keep the answer between runs (conftest keeps
    it in pytest's cache, under the jaxlib version)."""
    current = os.environ.get("XLA_FLAGS", "")
    new = [f for f in FLAGS if f.split("=")[0] not in current]
    try:
        version = metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        version = "unknown"

    def knows(flag: str) -> bool:
        if remembered is None:
            return accepted(flag)
        return remembered(f"{flag.split('=')[0]}@jaxlib-{version}", lambda: accepted(flag))

    new = [f for f in new if "fusion_emitters" not in f or knows(f)]
    os.environ["XLA_FLAGS"] = " ".join(filter(None, (current, *new)))
    return os.environ["XLA_FLAGS"]
