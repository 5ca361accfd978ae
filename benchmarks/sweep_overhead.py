"""A sweep's overhead: the same trials one after another in fresh processes, against
`patrolrl sweep` on a local Ray (one trial at a time, and one per core). Prints JSON.

    python benchmarks/sweep_overhead.py [--trials 4] [--steps 500000] [--json]

Each trial is `patrolrl train` plus the evaluation the sweep runs (each in a fresh process,
as a sweep's trials are), with the compilation cache off in every run so that no run profits
from another's compilations. The overhead is ``(sweep wall - sequential wall) / sequential
wall``; with a worker per core the sweep may also be faster.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from patrolrl.provenance import git_commit, machine_info

LRS = [0.0003, 0.0005, 0.001, 0.002, 0.003, 0.005, 0.0001, 0.0002]


def sweep_yaml(trials: int, steps: int) -> str:
    lrs = ", ".join(str(x) for x in LRS[:trials])
    return (
        "base:\n  vertices: 10\n  attacker: MIA\n"
        f"  steps: {steps}\n"
        f"grid:\n  lr: [{lrs}]\n"
        "seeds: [0]\nmetric: return/worst\nepisodes: 1000\n"
    )


def timed(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--steps", type=int, default=500_000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    env = dict(os.environ, PATROLRL_NO_CACHE="1")
    cli = [sys.executable, "-m", "patrolrl.cli.main"]
    result: dict = {"benchmark": "sweep_overhead", "trials": args.trials, "steps": args.steps}
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "sweep.yaml"
        spec.write_text(sweep_yaml(args.trials, args.steps))
        seq = 0.0
        for i, lr in enumerate(LRS[: args.trials]):
            run = Path(tmp) / f"seq{i}"
            cfg = Path(tmp) / f"lr{i}.json"
            cfg.write_text(json.dumps({"lr": lr}))
            seq += timed(
                [
                    *cli,
                    "train",
                    "--vertices",
                    "10",
                    "--attacker",
                    "MIA",
                    "--config",
                    str(cfg),
                    "--steps",
                    str(args.steps),
                    "--out",
                    str(run),
                    "--no-progress",
                ],
                env,
            )
            seq += timed(
                [
                    *cli,
                    "evaluate",
                    "--patroller",
                    str(run),
                    "--attacker",
                    "MIA",
                    "--episodes",
                    "1000",
                    "--json",
                ],
                env,
            )
        result["sequential_seconds"] = seq
        for workers in (1, 2):
            out = Path(tmp) / f"sweep{workers}"
            wall = timed(
                [
                    *cli,
                    "sweep",
                    str(spec),
                    "--out",
                    str(out),
                    "--workers",
                    str(workers),
                    "--no-progress",
                ],
                env,
            )
            result[f"sweep_workers{workers}_seconds"] = wall
            result[f"overhead_workers{workers}"] = (wall - seq) / seq
    result.update(commit=git_commit(), machine=machine_info())
    print(json.dumps(result, indent=1 if args.json else None))


if __name__ == "__main__":
    main()
