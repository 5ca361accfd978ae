"""The pretrained graph-network patroller shipped in the package, and resolving run names.

``pretrained`` names it wherever a patroller or a run is taken (``--patroller pretrained``,
``--init pretrained``). It is an ordinary run directory (``config.json``, ``instance.json``,
``policy.msgpack``), written by ``scripts/train_pretrained.py``, whose ``PROVENANCE.md``
records the command, the commit and the wall time. A graph network plays any instance.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from patrolrl.errors import PatrolError

PRETRAINED = "pretrained"


def pretrained_dir() -> Path:
    """The shipped run directory (it holds a policy once ``scripts/train_pretrained.py`` has
    written one into the source tree)."""
    return Path(str(resources.files("patrolrl.patrollers") / "pretrained_gnn"))


def resolve_run(name: str | os.PathLike[str]) -> Path:
    """The run directory ``name`` stands for: ``pretrained``'s, or ``name`` itself."""
    text = os.fspath(name)
    if text.lower() == PRETRAINED:
        folder = pretrained_dir()
        if not (folder / "policy.msgpack").exists():
            raise PatrolError(
                "pretrained: this install has no pretrained patroller; run "
                "scripts/train_pretrained.py from a source checkout"
            )
        return folder
    return Path(text)
