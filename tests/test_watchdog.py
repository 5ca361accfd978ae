"""The watchdog: a worker that stops making progress is restarted from its last checkpoint,
and the run ends with the same results as one that never stalled."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

TIMING = {"wall_time", "sps"}


def _env(env_extra=None):
    """The suite's environment (its compilation cache, if on) without its watchdog setting."""
    env = dict(os.environ, **(env_extra or {}))
    env.pop("PATROLRL_WATCHDOG", None)
    return env


def _patrolrl(*args, env_extra=None, **kw):
    return subprocess.run(
        [sys.executable, "-m", "patrolrl.cli.main", *args],
        env=_env(env_extra),
        capture_output=True,
        text=True,
        timeout=600,
        **kw,
    )


def _start(*args):
    """``patrolrl args`` started in the background."""
    cmd = [sys.executable, "-m", "patrolrl.cli.main", *args]
    pipe = subprocess.PIPE
    return subprocess.Popen(cmd, env=_env(), stdout=pipe, stderr=pipe, text=True)


def _metrics(run_dir):
    with (run_dir / "metrics.csv").open() as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


def test_a_restart_watches_under_the_same_limit(monkeypatch):
    from patrolrl import watchdog

    seen = {}
    restarted = threading.Event()

    def execv(path, args):  # instead of replacing this process: note what it would run
        seen.update(args=args, limit=os.environ[watchdog.TIMEOUT_ENV])
        seen["restarts"] = os.environ[watchdog.RESTARTS_ENV]
        restarted.set()
        threading.Event().wait()  # the watchdog's (daemon) thread stops here for good

    monkeypatch.setattr(watchdog.os, "execv", execv)
    monkeypatch.setenv(watchdog.TIMEOUT_ENV, "900")  # the default a resume would otherwise get
    monkeypatch.setenv(watchdog.RESTARTS_ENV, "0")
    monkeypatch.delenv(watchdog.STARTUP_ENV, raising=False)  # what the restart sets goes after
    watchdog.start(0.2, ["train", "--resume", "RUN"], poll=0.05, startup=30)
    watchdog.heartbeat()  # the work has started; no heartbeat after
    assert restarted.wait(10)
    assert seen["args"][-3:] == ["train", "--resume", "RUN"]
    assert (seen["limit"], seen["restarts"]) == ("0.2", "1")
    assert os.environ[watchdog.STARTUP_ENV] == "30"  # and under the same start's limit


def test_a_start_has_its_own_limit_until_the_first_heartbeat(monkeypatch):
    from patrolrl import watchdog

    restarted = threading.Event()

    def execv(path, args):
        restarted.set()
        threading.Event().wait()

    monkeypatch.setattr(watchdog.os, "execv", execv)
    monkeypatch.setenv(watchdog.RESTARTS_ENV, "0")
    # The restart sets these for the command it starts: they go after the test (left set,
    # every later in-process command of this worker ran under a 0.1 s watchdog)
    monkeypatch.delenv(watchdog.STARTUP_ENV, raising=False)
    monkeypatch.delenv(watchdog.TIMEOUT_ENV, raising=False)
    began = time.monotonic()
    watchdog.start(0.1, ["train"], poll=0.05, startup=1.5)  # compiling: no heartbeat yet
    assert not restarted.wait(1.0)  # ten times the limit, within the start's
    assert restarted.wait(10) and time.monotonic() - began >= 1.5


def test_a_commands_watchdog_ends_with_the_command(monkeypatch):
    """A process that runs commands one after another (a notebook, this suite) is not
    restarted later by the watchdog of a command that has finished."""
    from patrolrl import watchdog
    from patrolrl.cli.common import watch
    from patrolrl.cli.main import main

    calls = []
    monkeypatch.setattr(watchdog.os, "execv", lambda *args: calls.append(args))
    for name in (watchdog.TIMEOUT_ENV, watchdog.STARTUP_ENV, watchdog.RESTARTS_ENV):
        monkeypatch.delenv(name, raising=False)
    before = set(threading.enumerate())
    watch(5.0)  # as a command starts its watchdog
    watchdog.heartbeat()
    (thread,) = [t for t in set(threading.enumerate()) - before if t.name == "patrolrl-watchdog"]
    assert main(["instance", "maps"]) == 0
    thread.join(3)  # it polls every second
    assert not thread.is_alive() and calls == []


TRAIN = ["train", "--vertices", "5", "--steps", "8192", "--no-progress"]  # 8 updates
# Small updates without the belief block (most of a compile), a checkpoint after each: these
# tests check the plumbing, not learning.
SMALL = {"num_envs": 32, "num_steps": 32, "num_minibatches": 2, "belief": False}


@pytest.mark.slow
def test_a_stalled_worker_is_restarted_and_finishes_the_same_run(tmp_path):
    # The worker hangs once after update 3 (checkpoints every update here), as a wedged XLA
    # call would; the watchdog notices within 5 s (its updates come every 0.05 s; a start,
    # before the first update, has the start's limit) and restarts it from its checkpoint
    # (the process execs itself).
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({**SMALL, "checkpoint_every_steps": 1024}))
    # The same run without a stall, trained while the stalled one waits for its watchdog.
    ref = _start(*TRAIN, "--config", str(cfg), "--out", str(tmp_path / "ref"), "--watchdog", "0")
    stalled = _patrolrl(
        *TRAIN,
        "--config",
        str(cfg),
        "--out",
        str(tmp_path / "stalled"),
        "--watchdog",
        "5",
        env_extra={"PATROLRL_FAULT_STALL_AFTER": "3"},
    )
    assert stalled.returncode == 0, stalled.stderr
    assert "watchdog: no progress" in stalled.stderr and "--resume" in stalled.stderr
    assert (tmp_path / "stalled" / ".fault-stalled").exists()
    _, err = ref.communicate(timeout=600)
    assert ref.returncode == 0, err
    assert _metrics(tmp_path / "stalled") == _metrics(tmp_path / "ref")


@pytest.mark.slow
def test_ctrl_c_reaches_the_worker_through_the_watchdog(tmp_path):
    out = tmp_path / "run"
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps(SMALL))
    proc = _start(
        *("train", "--vertices", "5", "--steps", "50000000", "--config", str(cfg)),
        *("--out", str(out), "--no-progress", "--watchdog", "60"),
    )
    deadline = time.time() + 300
    while time.time() < deadline and not (
        (out / "metrics.csv").exists() and len((out / "metrics.csv").read_text().splitlines()) > 3
    ):
        time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    assert (out / "checkpoint.msgpack").exists()
