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
    """``fn()``; Ctrl-C (its checkpoint saved) says how to go on and exits 130. SIGTERM (a
    job scheduler's stop, ``kill``; the one way to stop a run started in the background by a
    script, which ignores Ctrl-C) does the same and exits 143."""
    import signal
    import threading

    got: list[int] = []

    def stop(signum: int, frame: Any) -> None:
        got.append(signum)
        raise KeyboardInterrupt

    main_thread = threading.current_thread() is threading.main_thread()
    before = signal.signal(signal.SIGTERM, stop) if main_thread else None
    try:
        return fn()
    except KeyboardInterrupt:
        stderr("interrupted: checkpoint saved; continue with `patrolrl train --resume RUN_DIR`")
        raise typer.Exit(128 + got[0] if got else 130) from None
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, before)


def quiet(progress: bool) -> list[str]:
    """The restarted process's progress option: the command's own."""
    return [] if progress else ["--no-progress"]
