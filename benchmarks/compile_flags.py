"""What XLA's CPU compile settings cost and buy: the compile of the default DR patroller's
PPO update (10 vertices) and its training speed, under the settings users get and under the
test suite's (``tests/xla_flags.py``: backend optimizations off, loop emitters instead of the
MLIR fusion emitters), each alone and both together.

Each setting runs in its own process (XLA reads ``XLA_FLAGS`` once), one after the other, on
the same machine, so compare the ratios of one run.

    python benchmarks/compile_flags.py [--updates 20]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

SETTINGS = {
    "default": "",
    "fusion_emitters_off": "--xla_cpu_use_fusion_emitters=false",
    "backend_O0": "--xla_backend_optimization_level=0",
    "suite": "--xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false",
}


def measure(updates: int) -> dict:
    """In this process: trace, lower and compile the update, then time ``updates`` of it."""
    import jax

    from patrolrl.instances import generate_instance
    from patrolrl.training.config import TrainConfig
    from patrolrl.training.ppo import DRSetting, env_params_for, make_learner

    config = TrainConfig()
    params = env_params_for(config, generate_instance(10, 0))
    dr = DRSetting.from_config(config)
    init, update = make_learner(config, params)
    learner = jax.jit(init)(jax.random.key(0), dr, params)
    t0 = time.perf_counter()
    lowered = jax.jit(update).lower(learner, dr, params)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    learner, m = compiled(learner, dr, params)  # the first run, not timed
    jax.block_until_ready(m)
    t3 = time.perf_counter()
    for _ in range(updates):
        learner, m = compiled(learner, dr, params)
    jax.block_until_ready(m)
    t4 = time.perf_counter()
    return {
        "trace_and_lower_seconds": t1 - t0,
        "compile_seconds": t2 - t1,
        "steps_per_second": updates * config.batch_size / (t4 - t3),
        "batch_size": config.batch_size,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--updates", type=int, default=20, help="timed updates per setting")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(measure(args.updates)))
        return
    from patrolrl.provenance import git_commit, machine_info

    out = {"machine": machine_info(), "commit": git_commit(), "updates": args.updates}
    for name, flags in SETTINGS.items():
        env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
        env.update(XLA_FLAGS=flags, PATROLRL_NO_CACHE="1")
        cmd = [sys.executable, __file__, "--child", "--updates", str(args.updates)]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
        out[name] = {"xla_flags": flags, **json.loads(done.stdout.strip().splitlines()[-1])}
    base = out["default"]
    for name in SETTINGS:
        row = out[name]
        row["compile_ratio_to_default"] = row["compile_seconds"] / base["compile_seconds"]
        row["speed_ratio_to_default"] = row["steps_per_second"] / base["steps_per_second"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
