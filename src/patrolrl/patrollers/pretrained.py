"""The pretrained graph-network patroller shipped in the package, and resolving run names
(which live with run folders, in :mod:`patrolrl.training.policy`).

``pretrained`` names it wherever a patroller or a run is taken (``--patroller pretrained``,
``--init pretrained``). It is an ordinary run directory (``config.json``, ``instance.json``,
``policy.msgpack``), written by ``scripts/train_pretrained.py``, whose ``PROVENANCE.md``
records the command, the commit and the wall time. A graph network plays any instance.
"""

from __future__ import annotations

from patrolrl.training.policy import PRETRAINED, pretrained_dir, resolve_run

__all__ = ["PRETRAINED", "pretrained_dir", "resolve_run"]
