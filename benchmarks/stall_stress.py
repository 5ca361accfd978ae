"""Stress test for XLA CPU stalls: the pattern that was seen to wedge (a vmapped
initialization of several training runs, then a vmapped update and an evaluation), run in
fresh processes, each with a time limit. Prints JSON: tries, stalls, seconds.

    python benchmarks/stall_stress.py [--tries 200] [--timeout 120] [--runs 6] [--json]

A try that passes its time limit counts as a stall; its native stacks are written with gdb
(``thread apply all bt``) to ``--stacks DIR`` when gdb is installed.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import jax
from patrolrl.experiments.evaluate import evaluate
from patrolrl.game import make_params
from patrolrl.instances import generate_instance
from patrolrl.patrollers import max_idleness_patroller
from patrolrl.training.config import TrainConfig
from patrolrl.training.ppo import DRSetting, env_params_for, make_learner, stack_settings

runs = int(__import__("sys").argv[1])
inst = generate_instance(10, 0)
models = ["MIA", "AIA", "MISA", "SIA", "MVA", "PA"]
cfgs = [TrainConfig(attacker=models[i % 6], num_envs=256, num_steps=16) for i in range(runs)]
env_params = env_params_for(cfgs[0], inst)
init, update = make_learner(cfgs[0], env_params)
drs = stack_settings([DRSetting.from_config(c) for c in cfgs])
keys = jax.random.split(jax.random.key(0), runs)
learners = jax.jit(jax.vmap(init))(keys, drs)          # the pattern that wedged
learners, _ = jax.jit(jax.vmap(update))(learners, drs)
jax.block_until_ready(learners)
evaluate(max_idleness_patroller, make_params(inst, "dr"), models, 500, show_progress=False)
print("ok")
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tries", type=int, default=200)
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--stacks", default=None, help="folder for gdb stacks of stalled tries")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    env = dict(os.environ, PATROLRL_NO_CACHE="1")
    stalls, failures, seconds = 0, 0, []
    gdb = shutil.which("gdb")
    for i in range(args.tries):
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(args.runs)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        try:
            out, err = proc.communicate(timeout=args.timeout)
            if proc.returncode != 0 or "ok" not in out:
                failures += 1
                print(f"try {i}: failed\n{err[-2000:]}", file=sys.stderr)
        except subprocess.TimeoutExpired:
            stalls += 1
            if gdb and args.stacks:
                Path(args.stacks).mkdir(parents=True, exist_ok=True)
                bt = subprocess.run(
                    [gdb, "-p", str(proc.pid), "-batch", "-ex", "thread apply all bt"],
                    capture_output=True,
                    text=True,
                    timeout=120,
                )
                (Path(args.stacks) / f"stall-{i}.txt").write_text(bt.stdout)
            proc.kill()
            proc.communicate()
            print(f"try {i}: stalled", file=sys.stderr)
        seconds.append(time.perf_counter() - t0)
    result = {
        "benchmark": "stall_stress",
        "tries": args.tries,
        "runs_per_try": args.runs,
        "timeout_s": args.timeout,
        "stalls": stalls,
        "failures": failures,
        "median_try_s": sorted(seconds)[len(seconds) // 2] if seconds else None,
    }
    from patrolrl.provenance import git_commit, machine_info

    result.update(commit=git_commit(), machine=machine_info())
    print(json.dumps(result, indent=1 if not args.json else None))


if __name__ == "__main__":
    main()
