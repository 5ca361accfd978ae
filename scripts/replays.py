"""The committed replays: an example HTML player and the README's GIFs of a trained DR
patroller against two attackers; writes results/replay/ with a README that records the
commands, the commit and the wall time of each file.

    python scripts/replays.py [--patroller RUN_DIR] [--out results/replay]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from patrolrl.fileio import atomic_write_text
from patrolrl.provenance import git_commit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--patroller", default="results/table1/runs/DR-PPO-belief")
    ap.add_argument("--out", default="results/replay")
    args = ap.parse_args()
    out = Path(args.out)
    jobs = {
        "example.html": ["--attacker", "dr", "--games", "10", "--seed", "1"],
        # Seed 0 against MIA; against MVA seed 1, because the game of seed 0 lost its first
        # attack. Of the games of seeds 0-11, 8 of 12 against MIA and 11 of 12 against MVA
        # ran to the horizon with about 150 captures; Table I has the means.
        "dr_vs_MIA.gif": ["--attacker", "MIA", "--seed", "0", "--seconds-per-game", "15"],
        "dr_vs_MVA.gif": ["--attacker", "MVA", "--seed", "1", "--seconds-per-game", "15"],
    }
    rows = []
    for name, flags in jobs.items():
        cmd = [
            "patrolrl",
            "replay",
            "--patroller",
            args.patroller,
            *flags,
            "--out",
            str(out / name),
        ]
        t0 = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "patrolrl.cli.main", *cmd[1:]],
            check=True,
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t0
        rows.append(f"| `{name}` | `{' '.join(cmd)}` | {wall:.0f} s | {done.stderr.strip()} |")
        print(rows[-1])
    text = "\n".join(
        [
            "# Replays",
            "",
            f"Made by `python {' '.join(sys.argv)}` at commit {git_commit()} on the project's "
            "2-core CPU machine. Open `example.html` in any browser: it is one self-contained "
            "file (see docs/replay.md). The GIFs show seed 0 against MIA and seed 1 against "
            "MVA (seed 0's game against MVA lost its first attack); of seeds 0-11, 8 of 12 "
            "games against MIA and 11 of 12 against MVA ran to the horizon. Table I has the "
            "means.",
            "",
            "| file | command | wall time | what it wrote |",
            "|---|---|---|---|",
            *rows,
            "",
        ]
    )
    atomic_write_text(out / "README.md", text)


if __name__ == "__main__":
    main()
