"""A watchdog for long commands: restart the work when it stops making progress.

``patrolrl train`` and ``patrolrl reproduce`` start a monitor thread (:func:`start`). The
work calls :func:`heartbeat` after every training update and every evaluation chunk. When
no heartbeat comes within the stated time, the monitor says so on stderr and replaces the
process with the same command resuming from its last checkpoint (``os.execv``: the wedged
threads go with the old image, the process id and the terminal stay). Until the work's first
heartbeat the limit is the start's (``PATROLRL_WATCHDOG_STARTUP``, default 600 s, or the
limit itself if longer): a start imports JAX and compiles the first programs, which takes
minutes on a large graph, and a short limit for a wedged update must not restart a start
that is only compiling. Every stage of both
commands resumes, so a restart costs at most the progress since the last checkpoint. After
``max_restarts`` restarts of one command it gives up with exit status 3. A command's
watchdog ends with it (:func:`stop`, which :func:`patrolrl.cli.main.main` calls), so a
process that runs commands one after another (a notebook, a test suite) is not restarted
later by the watchdog of one that has finished.

This guards against XLA's CPU runtime wedging (as it did before patrolrl stopped calling
LAPACK's QR under vmap; see ``benchmarks/stall_stress.py``) and anything else that hangs.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

RESTARTS_ENV = "PATROLRL_WATCHDOG_RESTARTS"
TIMEOUT_ENV = "PATROLRL_WATCHDOG"
STARTUP_ENV = "PATROLRL_WATCHDOG_STARTUP"
_last_beat = time.monotonic()
_beats = 0  # heartbeats since the watchdog started
_stop = threading.Event()  # set: the current watchdog ends


def heartbeat() -> None:
    """Tell the watchdog (if any) that the work progresses."""
    global _last_beat, _beats
    _last_beat = time.monotonic()
    _beats += 1


def default_timeout() -> float:
    """The watchdog's limit in seconds: ``PATROLRL_WATCHDOG`` (0 turns it off), else 900."""
    try:
        return float(os.environ.get(TIMEOUT_ENV, "900"))
    except ValueError:
        return 900.0


def startup_timeout() -> float:
    """The limit before the work's first heartbeat: ``PATROLRL_WATCHDOG_STARTUP``, else 600."""
    try:
        return float(os.environ.get(STARTUP_ENV, "600"))
    except ValueError:
        return 600.0


def start(
    timeout: float,
    restart_argv: Sequence[str],
    max_restarts: int = 5,
    poll: float = 1.0,
    startup: float | None = None,
) -> threading.Thread:
    """Watch the heartbeat from a daemon thread; on ``timeout`` s of silence, restart as
    ``patrolrl restart_argv`` (the process image is replaced). Before the first heartbeat
    the silence may last ``max(timeout, startup)`` s (``startup`` defaults to
    :func:`startup_timeout`)."""
    global _last_beat, _beats, _stop
    stop()  # one watchdog at a time: the one it replaces ends
    _last_beat, _beats, _stop = time.monotonic(), 0, threading.Event()
    first = max(timeout, startup_timeout() if startup is None else startup)
    restarts = int(os.environ.get(RESTARTS_ENV, "0") or 0)
    stopped = _stop

    def watch() -> None:
        while not stopped.wait(poll):
            idle = time.monotonic() - _last_beat
            limit = timeout if _beats else first
            if idle <= limit:
                continue
            if restarts >= max_restarts:
                print(
                    f"patrolrl: watchdog: no progress for {idle:.0f} s after {restarts} "
                    "restarts; giving up (rerun the same command to resume)",
                    file=sys.stderr,
                    flush=True,
                )
                os._exit(3)
            command = list(restart_argv)
            print(
                f"patrolrl: watchdog: no progress for {idle:.0f} s (limit {limit:.0f} s); "
                f"restarting from the last checkpoint ({restarts + 1}/{max_restarts}): "
                f"patrolrl {' '.join(command)}",
                file=sys.stderr,
                flush=True,
            )
            sys.stdout.flush()
            os.environ[RESTARTS_ENV] = str(restarts + 1)
            # the restarted command watches under the same limit (its own arguments may not
            # say it: a resume's are the run folder's)
            os.environ[TIMEOUT_ENV] = f"{timeout:g}"
            os.environ[STARTUP_ENV] = f"{first:g}"
            os.execv(sys.executable, [sys.executable, "-m", "patrolrl.cli.main", *command])

    thread = threading.Thread(target=watch, name="patrolrl-watchdog", daemon=True)
    thread.start()
    return thread


def stop() -> None:
    """End the current watchdog (if any): its command has finished."""
    _stop.set()


def injected_stall(updates: int, run_dir: Path) -> None:
    """Fault injection for the watchdog's tests: with ``PATROLRL_FAULT_STALL_AFTER=N``, hang
    once (per run directory) after update N, as a wedged XLA call would."""
    after = os.environ.get("PATROLRL_FAULT_STALL_AFTER")
    marker = Path(run_dir) / ".fault-stalled"
    if after and updates == int(after) and not marker.exists():
        marker.touch()
        while True:
            time.sleep(3600)
