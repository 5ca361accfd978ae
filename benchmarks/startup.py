"""Wall time of a `patrolrl train` process with a cold and a warm compilation cache (the
same command twice, in fresh processes, one fresh cache folder), and optionally of the quick
reproduction, with its evaluation and training stages. Prints JSON.

    python benchmarks/startup.py [--steps 65536] [--reproduce] [--json]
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


def _timed(args: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "patrolrl.cli.main", *args],
        env=env,
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=65536)
    ap.add_argument("--reproduce", action="store_true", help="also time reproduce --quick")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    result: dict = {"benchmark": "startup", "train_steps": args.steps}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, PATROLRL_CACHE_DIR=str(Path(tmp) / "cache"))
        env.pop("PATROLRL_NO_CACHE", None)
        train = ["train", "--vertices", "10", "--steps", str(args.steps), "--no-progress"]
        result["train_cold_cache_s"] = _timed([*train, "--out", f"{tmp}/a"], env)
        result["train_warm_cache_s"] = _timed([*train, "--out", f"{tmp}/b"], env)
        result["train_no_cache_s"] = _timed(["--no-cache", *train, "--out", f"{tmp}/c"], env)
        result["warm_speedup"] = result["train_cold_cache_s"] / result["train_warm_cache_s"]
        same = (Path(tmp) / "a" / "metrics.csv").read_text().count("\n")
        result["same_rows"] = same == (Path(tmp) / "b" / "metrics.csv").read_text().count("\n")
        if args.reproduce:
            for label in ("cold", "warm"):
                out = Path(tmp) / f"q-{label}"
                wall = _timed(
                    ["reproduce", "table1", "--quick", "--out", str(out), "--no-progress"], env
                )
                stages = json.loads((out / "run.json").read_text())["stage_seconds"]
                result[f"reproduce_quick_{label}_cache"] = {"wall_s": wall, "stages": stages}
    result.update(commit=git_commit(), machine=machine_info())
    print(json.dumps(result, indent=None if args.json else 1))


if __name__ == "__main__":
    main()
