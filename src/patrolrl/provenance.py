"""What a result was produced by: the machine, the software versions and the git commit."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any


def git_commit(path: str | os.PathLike[str] | None = None) -> str | None:
    """The commit of the checkout holding ``path`` (default: this package), with ``-dirty``
    appended when tracked files have uncommitted changes. Outside a checkout (a plain
    ``pip install .``), the commit stamped into the package when it was built; None if
    neither is known."""
    commit = _checkout_commit(path)
    if commit is None and path is None:
        return build_commit()
    return commit


def build_commit() -> str | None:
    """The commit stamped into the installed package at build time (``setup.py``)."""
    stamp = Path(__file__).resolve().parent / "_build_commit.txt"
    try:
        return stamp.read_text().strip() or None
    except OSError:
        return None


def _checkout_commit(path: str | os.PathLike[str] | None) -> str | None:
    where = Path(path or __file__).resolve()
    where = where if where.is_dir() else where.parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=where,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=where,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("-dirty" if dirty.strip() else "")


def machine_info() -> dict[str, Any]:
    """The machine and software a measurement ran on."""
    import jax

    info: dict[str, Any] = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "jax": jax.__version__,
        "jax_backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
    }
    try:
        with open("/proc/cpuinfo") as fh:
            for row in fh:
                if row.startswith("model name"):
                    info["cpu_model"] = row.split(":", 1)[1].strip()
                    break
        with open("/proc/meminfo") as fh:
            info["memory_gib"] = round(int(fh.readline().split()[1]) / 2**20, 1)
    except OSError:
        pass
    return info


def script_record(wall_seconds: float, **fields: Any) -> dict[str, Any]:
    """What a results script writes beside its figures: the command that ran (``sys.argv``),
    the commit, the wall time, the script's own ``fields``, and the machine."""
    return {
        "command": "python " + " ".join(sys.argv),
        "commit": git_commit(),
        "wall_seconds": wall_seconds,
        **fields,
        "machine": machine_info(),
    }
