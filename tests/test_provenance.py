"""Provenance: the commit is known for a checkout and for a plain (non-editable) install."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

from patrolrl.provenance import git_commit

ROOT = Path(__file__).resolve().parents[1]


def test_a_built_wheel_carries_the_commit(tmp_path):
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = tmp_path.glob("patrolrl-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        stamp = zf.read("patrolrl/_build_commit.txt").decode().strip()
    assert stamp.split("-")[0] == head
    # From the checkout, the commit comes from git itself.
    assert git_commit().split("-")[0] == head
