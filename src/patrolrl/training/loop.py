"""The host loop of a training: jitted updates, their metrics, checkpoints and resume.

Every training (a patroller's run, a group of runs trained together, a best-response
attacker's) runs its updates through :func:`train_loop` and keeps its state in a folder
(:class:`RunFiles`): the latest checkpoint (the whole learner, written atomically, so a resumed
training gives the same numbers as an uninterrupted one) and ``status.json`` beside it (the
updates done, the wall time, whether it has finished). The loop shows a progress bar, hands
each update's metrics to the training's report (which logs them), checkpoints every so many
steps, and on Ctrl-C saves a checkpoint before it stops.
"""

from __future__ import annotations

import contextlib
import json
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import jax
import numpy as np
from rich.progress import TextColumn

from patrolrl.fileio import atomic_write_text
from patrolrl.progress import progress_bar
from patrolrl.training.checkpoint import CHECKPOINT, load_tree, save_tree
from patrolrl.training.logger import MetricsLogger
from patrolrl.watchdog import heartbeat, injected_stall

STATUS = "status.json"

L = TypeVar("L")  # a learner: a pytree with an ``updates`` count (one per run of a group)


@contextlib.contextmanager
def deferred_stop() -> Iterator[list[int]]:
    """Within it, Ctrl-C and SIGTERM only note their signal (in the list it yields) for the
    loop to stop between two updates: an exception raised at an arbitrary point (inside a
    logger's or the progress bar's lock) could leave the checkpoint's save waiting forever.
    On leaving, the handlers are restored and a noted signal is raised again, for them."""
    if threading.current_thread() is not threading.main_thread():
        yield []
        return
    got: list[int] = []
    kinds = [k for k in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(k) != signal.SIG_IGN]
    before = {k: signal.signal(k, lambda signum, frame: got.append(signum)) for k in kinds}
    try:
        yield got
    finally:
        for kind, handler in before.items():
            signal.signal(kind, signal.SIG_DFL if handler is None else handler)
    if got:
        signal.raise_signal(got[0])


def write_json(path: Path, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=1) + "\n")


@dataclass(frozen=True)
class RunFiles:
    """Where a training keeps its latest checkpoint and its status, in ``folder``."""

    folder: Path
    checkpoint: str = CHECKPOINT
    status: str = STATUS

    def has_checkpoint(self) -> bool:
        return (self.folder / self.checkpoint).exists()

    def read_status(self) -> dict[str, Any]:
        """The saved status (empty before the first checkpoint)."""
        path = self.folder / self.status
        return json.loads(path.read_text()) if path.exists() else {}

    def resume(self, learner: L) -> tuple[L, dict[str, Any]]:
        """``(learner, status)`` of the latest checkpoint, shaped like ``learner``; without a
        checkpoint, ``learner`` as it is and a fresh status."""
        status: dict[str, Any] = {"wall_time": 0.0, "finished": False}
        if self.has_checkpoint():
            learner = load_tree(self.folder / self.checkpoint, learner)
            status.update(self.read_status())
        return learner, status

    def save(self, learner: Any, status: dict[str, Any]) -> None:
        save_tree(self.folder / self.checkpoint, learner)
        write_json(self.folder / self.status, status)


def updates_done(learner: Any) -> int:
    """The updates a learner (or the first of a group's stacked learners) has done."""
    return int(np.ravel(np.asarray(learner.updates))[0])


def train_loop(
    learner: L,
    update: Callable[[L], tuple[L, dict[str, Any]]],
    files: RunFiles,
    status: dict[str, Any],
    *,
    num_updates: int,
    steps_per_update: int,
    report: Callable[[int, dict[str, Any]], str],
    loggers: Sequence[MetricsLogger],
    checkpoint_every_steps: int,
    describe: Callable[[L], dict[str, Any]] = lambda learner: {},
    finish: Callable[[L], None] = lambda learner: None,
    keep_checkpoints: bool = False,
    stop_after_steps: int | None = None,
    label: str = "training",
    show_progress: bool = True,
) -> tuple[L, bool]:
    """Run ``update`` until the learner has done ``num_updates``: ``(learner, finished)``.

    After each update, ``report(updates done, metrics)`` logs its metrics (fetched to the
    host, with ``sps`` and ``wall_time`` added) and gives the progress bar's text. Every
    ``checkpoint_every_steps`` steps (of ``steps_per_update`` an update) the learner is saved
    to ``files`` with ``status`` (updated with the updates, the wall time, the compile time
    and ``describe(learner)``), and the ``loggers`` flushed; with ``keep_checkpoints``, a
    copy stays under ``checkpoints/``. ``stop_after_steps`` stops early, with a checkpoint.
    At the end, a finished training's ``finish(learner)`` writes what it leaves (its policy)
    before the status says it has finished; the loggers are closed; Ctrl-C saves the
    checkpoint, then raises.
    """
    wall_before = float(status.get("wall_time", 0.0))
    t_start = time.perf_counter()
    start_steps = updates_done(learner) * steps_per_update
    next_ckpt = (start_steps // checkpoint_every_steps + 1) * checkpoint_every_steps
    compile_time: float | None = None

    def save(finished: bool) -> None:
        status.update(
            updates=updates_done(learner),
            finished=finished,
            wall_time=wall_before + time.perf_counter() - t_start,
            compile_seconds=compile_time,
            **describe(learner),
        )
        files.save(learner, status)
        for logger in loggers:
            logger.flush()

    interrupted = False
    with deferred_stop() as stop:  # a Ctrl-C or SIGTERM noted in it is raised again at its end
        try:
            with progress_bar(show_progress, TextColumn("{task.fields[info]}")) as bar:
                total = num_updates * steps_per_update
                task = bar.add_task(label, total=total, completed=start_steps, info="compiling")
                window: list[tuple[float, int]] = []
                while updates_done(learner) < num_updates:
                    t0 = time.perf_counter()
                    new, metrics = update(learner)
                    metrics = jax.device_get(metrics)
                    learner = new
                    done = updates_done(learner)
                    steps = done * steps_per_update
                    heartbeat()
                    injected_stall(done, files.folder)
                    now = time.perf_counter()
                    if compile_time is None:
                        compile_time = now - t0
                    window = (window + [(now, steps)])[-20:]
                    if len(window) > 1:
                        span = max(window[-1][0] - window[0][0], 1e-9)
                        sps = (window[-1][1] - window[0][1]) / span
                    else:
                        sps = steps_per_update / max(now - t0, 1e-9)
                    metrics["sps"] = sps
                    metrics["wall_time"] = wall_before + now - t_start
                    bar.update(task, completed=steps, info=report(done, metrics))
                    if steps >= next_ckpt:
                        save(finished=False)
                        if keep_checkpoints:
                            copy = files.folder / "checkpoints" / f"step_{steps:010d}.msgpack"
                            save_tree(copy, learner)
                        next_ckpt += checkpoint_every_steps
                    if stop or (stop_after_steps is not None and steps >= stop_after_steps):
                        break
        except KeyboardInterrupt:  # raised by a handler outside the loop's (a caller's own)
            interrupted = True
        finished = updates_done(learner) >= num_updates
        if finished:
            finish(learner)
        save(finished)
        for logger in loggers:
            logger.close()
    if interrupted:
        raise KeyboardInterrupt
    return learner, finished
