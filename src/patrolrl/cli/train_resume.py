"""`patrolrl train --resume DIR`: continue a run from its own directory, and what the train
command shares with it (Ctrl-C's message, the restarted process's progress option)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from patrolrl.cli.common import stderr, watch
from patrolrl.errors import PatrolError


def resume_run(
    resume: Path, out: Path | None, files: list[str], progress: bool, lines: Any, watchdog: Any
) -> None:
    """Continue the run in ``resume`` with its own config and instance."""
    if out is not None and Path(out) != resume:
        raise PatrolError("--resume and --out name different directories: give one")
    if not (Path(resume) / "config.json").is_file():
        raise PatrolError(f"--resume: {resume}: not a run directory (no config.json)")
    watch(watchdog, ["train", "--resume", str(resume), *files, *quiet(progress)])
    from patrolrl.training.run import train_run

    def again():  # the run's own config and instance, from its directory
        return train_run(None, None, resume, resume=True, show_progress=progress)  # type: ignore[arg-type]

    with lines:
        result = interruptible(again)
    stderr(f"{result.run_dir}: {result.env_steps} steps, {result.wall_time:.0f} s in all")


def interruptible(fn: Any) -> Any:
    """``fn()``; Ctrl-C (its checkpoint saved) says how to go on and exits 130."""
    try:
        return fn()
    except KeyboardInterrupt:
        stderr("interrupted: checkpoint saved; continue with `patrolrl train --resume RUN_DIR`")
        raise typer.Exit(130) from None


def quiet(progress: bool) -> list[str]:
    """The restarted process's progress option: the command's own."""
    return [] if progress else ["--no-progress"]
