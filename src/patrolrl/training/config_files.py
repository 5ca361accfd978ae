"""Settings read from files: a JSON file of settings (a run's ``config.json`` too) and the
specialist diagonal of a ``table1.csv`` (``--dr-reference``)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from patrolrl.errors import PatrolError
from patrolrl.training.config import PAPER_SETTINGS


def load_config_file(path: str | Path | None, commands_own: Sequence[str] = ()) -> dict[str, Any]:
    """Settings from a JSON file (a run's ``config.json`` works too), none without one;
    ``commands_own`` names the settings a command takes from its own options, left out."""
    if path is None:
        return {}
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise PatrolError(f"--config: {path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise PatrolError(
            f"--config: {path}: not valid JSON ({exc.msg}, line {exc.lineno})"
        ) from None
    if not isinstance(data, dict):
        raise PatrolError(f"--config: {path}: expected a JSON object of settings")
    if isinstance(data.get("config"), dict):  # a run's config.json: its settings
        data = {**PAPER_SETTINGS, **data["config"]}  # (an older run's lack the new defaults)
    for key in ("instance", *commands_own):
        data.pop(key, None)
    return data


def reference_from_table(path: str | Path, option: str = "--dr-reference") -> tuple[float, ...]:
    """The specialist diagonal of a ``table1.csv``: row ``PPO-<MODEL>``, column ``MODEL``,
    for every registered model, in model order."""
    import csv

    from patrolrl.game.attackers import attacker_names

    try:
        with Path(path).open() as fh:
            rows = {r.get("patroller", ""): r for r in csv.DictReader(fh)}
    except OSError as exc:
        raise PatrolError(f"{option}: {path}: cannot read ({exc.strerror or exc})") from None
    out = []
    for model in attacker_names():
        row = rows.get(f"PPO-{model}")
        try:
            value = float(row[model]) if row is not None else float("nan")
        except (KeyError, ValueError):
            value = float("nan")
        if not value > 0:
            raise PatrolError(f"{option}: {path}: no positive PPO-{model} entry in column {model}")
        out.append(value)
    return tuple(out)
