"""The ``--attackers-file`` option: users' files of ``@register_attacker`` functions, and
the model names they added (which the commands' name checks accept beside the six)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

ATTACKERS_FILE_OPTION = typer.Option(
    [],
    "--attackers-file",
    help="A Python file of @register_attacker functions, whose models are then named like "
    "the six; repeatable. A run trained against them needs the file wherever it is played.",
)


def load_attackers_files(paths: list[Path]) -> list[str]:
    """Import each ``--attackers-file`` (a file loaded before in this process is loaded
    again, its models replaced: ``game.attacker_files``); the options that read them again
    (a restart's). Without files it imports nothing (the commands' help and cheap errors
    need no JAX)."""
    if not paths:
        return []
    from patrolrl.game.attacker_files import load_attacker_file

    for path in paths:
        load_attacker_file(path)
    return [arg for path in paths for arg in ("--attackers-file", str(path))]


def file_models() -> tuple[str, ...]:
    """The models the files loaded so far added, those still registered."""
    if "patrolrl.game.attacker_files" not in sys.modules:  # none loaded: import nothing
        return ()
    from patrolrl.game.attacker_files import loaded_models

    return loaded_models()
