"""Stress test for the XLA CPU stall: the pattern that wedged (a vmapped initialization of
several training runs, then an evaluation), ``--tries`` times, in a worker process watched
with a time limit per try. Prints JSON: tries, stalls, seconds.

    python benchmarks/stall_stress.py [--tries 200] [--timeout 60] [--runs 6] [--lapack-init]

``--lapack-init`` uses Flax's orthogonal initializer (LAPACK's QR, batched under vmap), as
patrolrl did before the fix, to count stalls before it. A try that passes its time limit
counts as a stall: its native stacks are written with gdb (``thread apply all bt``) to
``--stacks DIR`` when gdb is installed, the worker is killed, and a new one goes on with the
remaining tries.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

WORKER = r"""
import sys
import jax
import flax.linen as nn
import patrolrl.training.networks as networks
from patrolrl.experiments.evaluate import evaluate
from patrolrl.game import make_params
from patrolrl.instances import generate_instance
from patrolrl.patrollers import max_idleness_patroller
from patrolrl.training.config import TrainConfig
from patrolrl.training.curriculum import stack_settings
from patrolrl.training.ppo import DRSetting, env_params_for, make_learner

first, last, runs, lapack = (int(x) for x in sys.argv[1:5])
if lapack:
    networks.orthogonal = nn.initializers.orthogonal  # the initializer before the fix
inst = generate_instance(10, 0)
models = ["MIA", "AIA", "MISA", "SIA", "MVA", "PA"]
cfgs = [TrainConfig(attacker=models[i % 6], num_envs=64, num_steps=8) for i in range(runs)]
init, _ = make_learner(cfgs[0], env_params_for(cfgs[0], inst))
drs = stack_settings([DRSetting.from_config(c) for c in cfgs])
v_init = jax.jit(jax.vmap(init))
params = make_params(inst, "dr")
for i in range(first, last):
    learners = v_init(jax.random.split(jax.random.key(i), runs), drs)  # the pattern that wedged
    jax.block_until_ready(learners)
    evaluate(max_idleness_patroller, params, [models[i % 6]], 64, seed=i, show_progress=False)
    print(f"done {i}", flush=True)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tries", type=int, default=200)
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds allowed per try")
    ap.add_argument("--runs", type=int, default=6, help="runs initialized together")
    ap.add_argument("--lapack-init", action="store_true", help="the initializer before the fix")
    ap.add_argument("--stacks", default=None, help="folder for gdb stacks of stalled tries")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    env = dict(os.environ, PATROLRL_NO_CACHE="1")
    gdb = shutil.which("gdb")
    stalls, failures, done = 0, 0, 0
    t_start = time.perf_counter()
    while done < args.tries:
        cmd = [sys.executable, "-c", WORKER, str(done), str(args.tries), str(args.runs)]
        cmd.append(str(int(args.lapack_init)))
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
        limit = args.timeout + 120  # the first try also compiles
        while done < args.tries:
            ready, _, _ = select.select([proc.stdout], [], [], limit)
            if not ready:
                stalls += 1
                print(f"try {done}: stalled", file=sys.stderr)
                if gdb and args.stacks:
                    Path(args.stacks).mkdir(parents=True, exist_ok=True)
                    bt = subprocess.run(
                        [gdb, "-p", str(proc.pid), "-batch", "-ex", "thread apply all bt"],
                        capture_output=True,
                        text=True,
                        timeout=120,
                    )
                    (Path(args.stacks) / f"stall-{done}.txt").write_text(bt.stdout)
                proc.kill()
                done += 1
                break
            line = proc.stdout.readline()
            if not line:  # the worker died
                failures += 1
                done += 1
                print(f"try {done}: the worker failed", file=sys.stderr)
                break
            done += 1
            limit = args.timeout
        proc.kill()
        proc.wait()
    result = {
        "benchmark": "stall_stress",
        "initializer": "flax orthogonal (LAPACK QR)" if args.lapack_init else "patrolrl orthogonal",
        "tries": args.tries,
        "runs_per_try": args.runs,
        "timeout_s": args.timeout,
        "stalls": stalls,
        "failures": failures,
        "seconds": time.perf_counter() - t_start,
    }
    from patrolrl.provenance import git_commit, machine_info

    result.update(commit=git_commit(), machine=machine_info())
    print(json.dumps(result, indent=None if args.json else 1))


if __name__ == "__main__":
    main()
