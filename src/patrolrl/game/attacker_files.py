"""Users' attacker files: a Python file of ``@register_attacker`` functions, imported, and
imported again after an edit.

A file loaded a second time in one process (a notebook's user editing their intruder, say)
replaces the models it registered the first time: they are unregistered, the new version is
imported, and if it fails the old models are put back as they were. A cached program cannot
play the old version: the compiled programs' keys hold each model's code
(:func:`patrolrl.game.attackers.code_digest`). Models put back go after the others in the
registry's order; runs name their models, so nothing trained changes.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path

from patrolrl.errors import PatrolError
from patrolrl.game.attackers import (
    register_attacker,
    registered_names,
    registration,
    unregister_attacker,
)

_LOADED: dict[Path, list[str]] = {}  # each file loaded: the models it registered last


def load_attacker_file(path: str | Path) -> list[str]:
    """Import a Python file of ``@register_attacker`` functions; the names it registered.

    A trained policy plays them as it is: its observation weighs the models it was trained
    with (``ObsConfig.known``), whatever else the game plays. Loading a file again replaces
    the models it registered before (module docstring). A missing file, one that fails to
    import, or one that registers nothing is a one-line :class:`PatrolError` naming it, and
    the registry is left as it was."""
    path = Path(path)
    if not path.is_file():
        raise PatrolError(f"--attackers-file: {path}: no such file")
    key = path.resolve()
    previous = [_take_out(n) for n in _LOADED.get(key, []) if n in registered_names()]
    before = set(registered_names())
    name = f"patrolrl_user_attackers_{hashlib.sha256(str(key).encode()).hexdigest()[:8]}"
    problem = None
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        problem = "not a Python file"
    else:
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # so that inspect finds its source (code_digest)
        try:
            spec.loader.exec_module(module)
        except Exception as exc:  # a user's file: say what went wrong, in one line
            sys.modules.pop(name, None)
            first = str(exc).splitlines()[0] if str(exc) else ""
            problem = f"{type(exc).__name__}: {first}"
    added = [n for n in registered_names() if n not in before]
    if problem is None and not added:
        problem = "registers no attacker (@register_attacker)"
    if problem is not None:
        for n in added:
            unregister_attacker(n)
        for entry in previous:
            _put_back(*entry)
        raise PatrolError(f"--attackers-file: {path}: {problem}") from None
    _LOADED[key] = added
    return added


def loaded_models() -> tuple[str, ...]:
    """The models that the files loaded so far registered, those still registered."""
    there = set(registered_names())
    return tuple(m for names in _LOADED.values() for m in names if m in there)


def _take_out(name: str) -> tuple:
    """Unregister ``name``; what :func:`_put_back` needs to register it again as it was."""
    entry = (name, *registration(name))
    unregister_attacker(name)
    return entry


def _put_back(name, fn, description, distribution, held_out) -> None:
    register_attacker(name, description, distribution, held_out)(fn)
