"""The ``--attackers-file`` option: users' files of ``@register_attacker`` functions, each
read once per process, and the model names they added (which the commands' name checks
accept beside the six)."""

from __future__ import annotations

from pathlib import Path

import typer

ATTACKERS_FILE_OPTION = typer.Option(
    [],
    "--attackers-file",
    help="A Python file of @register_attacker functions, whose models are then named like "
    "the six; repeatable. A run trained against them needs the file wherever it is played.",
)
_READ: dict[Path, list[str]] = {}  # each file read: the models it added


def load_attackers_files(paths: list[Path]) -> list[str]:
    """Import each ``--attackers-file`` (a file read before in this process, some of whose
    models are still registered, is not read again); the options that read them again (a
    restart's). Without files it imports nothing (the commands' help and cheap errors need
    no JAX)."""
    if not paths:
        return []
    from patrolrl.game.attackers import load_attacker_file, registered_names

    for path in paths:
        names = _READ.get(key := Path(path).resolve())
        if names is None or not set(names) & set(registered_names()):  # none left: read again
            _READ[key] = load_attacker_file(path)
    return [arg for path in paths for arg in ("--attackers-file", str(path))]


def file_models() -> tuple[str, ...]:
    """The models the files read so far added, those still registered."""
    if not _READ:
        return ()
    from patrolrl.game.attackers import registered_names

    there = set(registered_names())
    return tuple(m for names in _READ.values() for m in names if m in there)
