"""Env steps per second of the JAX game: N games of a 10-vertex instance under domain
randomization over the six attackers, played by MI-P with auto-reset, in one jitted scan.

    python benchmarks/env_throughput.py --envs 4096 [--steps 500] [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import jax

from patrolrl.experiments.rollout import make_stream
from patrolrl.game import make_params
from patrolrl.instances import generate_instance
from patrolrl.patrollers import max_idleness_patroller
from patrolrl.provenance import git_commit, machine_info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", type=int, default=4096, help="games stepped at once")
    ap.add_argument("--steps", type=int, default=500, help="transitions per game per repeat")
    ap.add_argument("--vertices", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs after compilation")
    ap.add_argument("--json", action="store_true", help="print JSON only")
    args = ap.parse_args()

    params = make_params(generate_instance(args.vertices, 0), "dr")
    run = make_stream(max_idleness_patroller, params, args.envs, args.steps)
    t0 = time.perf_counter()
    jax.block_until_ready(run(jax.random.key(0)))
    compile_s = time.perf_counter() - t0
    rates = []
    games = 0
    for r in range(args.repeats):
        t0 = time.perf_counter()
        _, finished = jax.block_until_ready(run(jax.random.key(r + 1)))
        rates.append(args.envs * args.steps / (time.perf_counter() - t0))
        games += int(finished)
    result = {
        "benchmark": "env_throughput",
        "envs": args.envs,
        "steps_per_env": args.steps,
        "vertices": args.vertices,
        "attacker": "dr (six models, uniform)",
        "patroller": "MI-P",
        "steps_per_second": max(rates),
        "steps_per_second_all": rates,
        "games_finished_per_repeat": games / args.repeats,
        "first_call_seconds_incl_compile": compile_s,
        "commit": git_commit(),
        "machine": machine_info(),
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(
            f"{result['steps_per_second'] / 1e6:.2f} M env steps/s "
            f"({args.envs} games x {args.steps} steps, best of {args.repeats}; "
            f"first call {compile_s:.1f} s with compilation)"
        )
        print(json.dumps(result))


if __name__ == "__main__":
    main()
