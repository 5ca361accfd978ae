"""The Cyclic team's tour: the shortest tour (``patrollers/tour.py``'s integer program) against
networkx's Christofides tour refined by threshold accepting (its fallback, and Cyclic's tour
before), on every bundled map and on generated instances: lengths, their ratio, and each
solve's seconds.

    python benchmarks/tour_lengths.py [--sizes 10,20,50,100] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from patrolrl.game import make_params
from patrolrl.instances import example_maps, generate_instance, load_instance
from patrolrl.patrollers.tour import heuristic_tour, shortest_tour, tour_length
from patrolrl.provenance import git_commit, machine_info


def _row(inst) -> dict:
    params = make_params(inst)
    real = int(np.sum(np.asarray(params.vertex_mask)))
    d = np.asarray(params.dist, dtype=np.float64)[:real, :real]
    t0 = time.perf_counter()
    exact = shortest_tour(d)
    t1 = time.perf_counter()
    heuristic = heuristic_tour(d)
    t2 = time.perf_counter()
    shortest = tour_length(d, exact) if exact is not None else float("nan")
    longer = tour_length(d, heuristic)
    return {
        "instance": inst.name,
        "vertices": real,
        "shortest": shortest,
        "heuristic": longer,
        "heuristic_over_shortest": longer / shortest,
        "shortest_seconds": t1 - t0,
        "heuristic_seconds": t2 - t1,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10,20,50,100", help="generated instances' vertices")
    ap.add_argument("--seed", type=int, default=0, help="the generated instances' seed")
    ap.add_argument("--json", action="store_true", help="print JSON only")
    args = ap.parse_args()
    insts = [load_instance(m) for m in example_maps()]
    insts += [generate_instance(int(k), args.seed) for k in args.sizes.split(",")]
    rows = [_row(inst) for inst in insts]
    result = {
        "benchmark": "tour_lengths",
        "rows": rows,
        "commit": git_commit(),
        "machine": machine_info(),
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return
    for r in rows:
        print(
            f"{r['instance']:>24} {r['vertices']:4d}  shortest {r['shortest']:9.2f} "
            f"({r['shortest_seconds']:.2f} s)  heuristic {r['heuristic']:9.2f} "
            f"x{r['heuristic_over_shortest']:.3f}"
        )


if __name__ == "__main__":
    main()
