"""Where a run's settings come from: named presets, a JSON file of settings (a run's
``config.json`` too), and the specialist diagonal of a ``table1.csv`` (``--dr-reference``);
:func:`resolve_config` stacks a preset, a file and a command's options."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from patrolrl.errors import PatrolError
from patrolrl.training.config import PAPER_SETTINGS, TrainConfig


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


PRESETS: dict[str, dict[str, Any]] = {
    # Tuned on this project's 2-core machine: see docs/training.md.
    "default": {},
    # The paper's settings: clip 0.01, lr 1e-4 decaying exponentially, gamma 0.99, 30 games.
    "paper": {
        "clip_eps": 0.01,
        "lr": 1e-4,
        "lr_schedule": "exponential",
        "gamma": 0.99,
        "num_envs": 30,
        "num_steps": 256,
        "num_minibatches": 4,
        "update_epochs": 10,
        "ent_coef": 0.0,
        "normalize_reward": False,
        **PAPER_SETTINGS,
    },
}


def resolve_config(
    preset: str = "default", file_settings: dict[str, Any] | None = None, **overrides: Any
) -> TrainConfig:
    """Preset, then a config file's settings, then explicit overrides (None = not given)."""
    if preset not in PRESETS:
        raise PatrolError(f"--preset: unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    settings: dict[str, Any] = dict(PRESETS[preset])
    settings.update(file_settings or {})
    settings.update({k: v for k, v in overrides.items() if v is not None})
    return TrainConfig.from_dict(settings, source="config")
