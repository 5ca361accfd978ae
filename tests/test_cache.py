"""The persistent compilation cache: a second process reuses the programs and writes the same
results (its speed is measured in benchmarks/startup.py, not here)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

TIMING = {"wall_time", "sps"}


def _train(out, cache, *extra):
    env = dict(os.environ, PATROLRL_CACHE_DIR=str(cache))
    env.pop("PATROLRL_NO_CACHE", None)
    cmd = [sys.executable, "-m", "patrolrl.cli.main", *extra, "train", "--vertices", "5"]
    cmd += ["--steps", "4096", "--out", str(out), "--no-progress"]
    subprocess.run(cmd, check=True, env=env, capture_output=True, timeout=600)
    with (out / "metrics.csv").open() as fh:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(fh)]


def test_second_process_hits_the_cache_and_gives_the_same_results(tmp_path):
    cache = tmp_path / "cache"
    first = _train(tmp_path / "a", cache)
    entries = set(os.listdir(cache))
    assert entries  # the first process wrote compiled programs
    second = _train(tmp_path / "b", cache)
    assert set(os.listdir(cache)) == entries  # the second compiled nothing new
    assert first == second
    # --no-cache leaves the folder alone and changes nothing either.
    third = _train(tmp_path / "c", tmp_path / "unused", "--no-cache")
    assert not (tmp_path / "unused").exists() and third == first
