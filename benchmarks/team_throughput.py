"""Decisions per second of the team game (SPEC section 7) against the one-patroller game on
the same map: N = 1, 2, 4, 8 patrollers of the MI-P team, under domain randomization over
the six attackers, with auto-reset, in one jitted scan each. Ratios to N = 1 come from one
run, timed in turns (``--repeats`` rounds over the sizes), so the machine's load hits every
size alike.

    python benchmarks/team_throughput.py [--map cumberland] [--envs 1024] [--steps 300] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import jax

from patrolrl.experiments.rollout import make_stream
from patrolrl.game import make_params
from patrolrl.instances import load_instance
from patrolrl.patrollers.team import mip_team
from patrolrl.provenance import git_commit, machine_info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", default="cumberland", help="a bundled map or an instance file")
    ap.add_argument("--sizes", default="1,2,4,8", help="team sizes N")
    ap.add_argument("--envs", type=int, default=1024, help="games stepped at once")
    ap.add_argument("--steps", type=int, default=300, help="decisions per game per repeat")
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds after compilation")
    ap.add_argument("--json", action="store_true", help="print JSON only")
    args = ap.parse_args()

    inst = load_instance(args.map)
    sizes = [int(n) for n in args.sizes.split(",")]
    runs = {}
    compile_s = {}
    for n in sizes:
        params = make_params(inst, "dr", patrollers=n)
        runs[n] = make_stream(mip_team, params, args.envs, args.steps)
        t0 = time.perf_counter()
        jax.block_until_ready(runs[n](jax.random.key(0)))
        compile_s[n] = time.perf_counter() - t0
    rates: dict[int, list[float]] = {n: [] for n in sizes}
    for r in range(args.repeats):
        for n in sizes:
            t0 = time.perf_counter()
            jax.block_until_ready(runs[n](jax.random.key(r + 1)))
            rates[n].append(args.envs * args.steps / (time.perf_counter() - t0))
    best = {n: max(v) for n, v in rates.items()}
    result = {
        "benchmark": "team_throughput",
        "map": inst.name,
        "vertices": inst.num_vertices,
        "envs": args.envs,
        "decisions_per_env": args.steps,
        "patroller": "MI-P team",
        "attacker": "dr (six models, uniform)",
        "decisions_per_second": {str(n): best[n] for n in sizes},
        "decisions_per_second_all": {str(n): rates[n] for n in sizes},
        "ratio_to_one": {str(n): best[n] / best[sizes[0]] for n in sizes},
        "first_call_seconds_incl_compile": {str(n): compile_s[n] for n in sizes},
        "commit": git_commit(),
        "machine": machine_info(),
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for n in sizes:
            ratio = best[n] / best[sizes[0]]
            print(f"N = {n}: {best[n] / 1e3:.1f} k decisions/s ({ratio:.2f}x N = {sizes[0]})")
        print(json.dumps(result))


if __name__ == "__main__":
    main()
