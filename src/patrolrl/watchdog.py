"""A watchdog for long commands: restart a worker that stops making progress.

``patrolrl train`` and ``patrolrl reproduce`` run their work in a worker process and watch
it. The worker touches a heartbeat file after every training update and every evaluation
chunk (:func:`heartbeat`). When no heartbeat comes within the stated time, the watchdog
says so on stderr, kills the worker (a wedged process cannot save anything more; what it
saved, its last checkpoint, is what resumes), and starts it again, resuming from the last
checkpoint. Every stage of both commands resumes, so a restart costs at most the progress
since the last checkpoint.

This guards against XLA's CPU runtime wedging (no CPU use, the main thread waiting in
``BlockUntilReady``; see ``benchmarks/stall_stress.py``) and against anything else that
hangs a worker.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

HEARTBEAT_ENV = "PATROLRL_HEARTBEAT"
_last_beat = 0.0


def heartbeat() -> None:
    """Tell the watchdog (if any) that work progresses; at most one file write a second."""
    global _last_beat
    path = os.environ.get(HEARTBEAT_ENV)
    now = time.monotonic()
    if not path or now - _last_beat < 1.0:
        return
    _last_beat = now
    try:
        Path(path).touch()
    except OSError:
        pass


def injected_stall(updates: int, run_dir: Path) -> None:
    """Fault injection for the watchdog's tests: with ``PATROLRL_FAULT_STALL_AFTER=N``, hang
    once (per run directory) after update N, as a wedged XLA call would."""
    after = os.environ.get("PATROLRL_FAULT_STALL_AFTER")
    marker = Path(run_dir) / ".fault-stalled"
    if after and updates == int(after) and not marker.exists():
        marker.touch()
        while True:
            time.sleep(3600)


def default_timeout() -> float:
    """The watchdog's limit in seconds: ``PATROLRL_WATCHDOG`` (0 turns it off), else 900."""
    try:
        return float(os.environ.get("PATROLRL_WATCHDOG", "900"))
    except ValueError:
        return 900.0


def in_worker() -> bool:
    """True inside a watched worker (which must not start a watchdog of its own)."""
    return bool(os.environ.get(HEARTBEAT_ENV))


def supervise(
    argv: Sequence[str],
    timeout: float,
    restart_argv: Callable[[], Sequence[str]] | None = None,
    max_restarts: int = 5,
    poll: float = 1.0,
) -> int:
    """Run ``patrolrl argv`` in a worker; restart it when no heartbeat comes in ``timeout`` s.

    ``restart_argv()`` gives the command of a restarted worker (default: ``argv`` again).
    Returns the worker's exit status. Ctrl-C reaches the worker, which saves and exits.
    """
    fd, beat = tempfile.mkstemp(prefix="patrolrl-heartbeat-")
    os.close(fd)
    env = dict(os.environ, **{HEARTBEAT_ENV: beat})
    command = list(argv)
    restarts = 0
    try:
        while True:
            Path(beat).touch()
            # Its own session: a Ctrl-C at the terminal reaches the watchdog only, which passes
            # it on once (a second one could interrupt the worker's checkpoint).
            proc = subprocess.Popen(
                [sys.executable, "-m", "patrolrl.cli.main", *command],
                env=env,
                start_new_session=True,
            )
            try:
                while True:
                    try:
                        return_code = proc.wait(timeout=poll)
                        return return_code
                    except subprocess.TimeoutExpired:
                        pass
                    idle = time.time() - os.path.getmtime(beat)
                    if idle > timeout:
                        break
            except KeyboardInterrupt:
                proc.send_signal(signal.SIGINT)
                return proc.wait()
            proc.kill()
            proc.wait()
            if restarts >= max_restarts:
                print(
                    f"patrolrl: watchdog: no progress for {timeout:.0f} s after {restarts} "
                    "restarts; giving up (rerun the same command to resume)",
                    file=sys.stderr,
                )
                return 3
            restarts += 1
            command = list(restart_argv() if restart_argv else argv)
            print(
                f"patrolrl: watchdog: no progress for {idle:.0f} s (limit {timeout:.0f} s); "
                f"restarted the worker from its last checkpoint ({restarts}/{max_restarts}): "
                f"patrolrl {' '.join(command)}",
                file=sys.stderr,
            )
    finally:
        Path(beat).unlink(missing_ok=True)
