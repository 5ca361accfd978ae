"""An upper bound on how often any patroller can catch the first attack of an intruder with a
fixed target it does not know (``priority`` without a fallback; Z-LEAST is one).

The first attack starts at some transition, with the patroller on a vertex ``p``, and ends
``a[v]`` later at the target ``v`` (SPEC section 2). Nothing tells the patroller where the
target is until the capture, so it catches it only if the path it takes from ``p`` reaches
``v`` within ``a[v]``. An attacker whose target is ``p`` itself waits until the patroller
leaves; ``p`` is counted as always covered, which over-counts for the patroller and keeps
the bound an upper bound. A path's covered set is every vertex it reaches in time (moves on
the shortest-path closure, so a path never gains by passing a vertex late).

Against a target drawn uniformly, no patroller catches more than ``(max_p C(p) + 1) / K`` of
first attacks (``C(p)``: the most vertices one path from ``p`` covers). Against the worst
target, no mixed strategy over starting vertices and paths does better than the value of
the zero-sum game "patroller picks a covered set, attacker picks a target", solved as a
linear program (scipy). Both are bounds: a real patroller must also be at ``p`` when the
attack starts, which it cannot see.

    python scripts/fixed_target_bound.py --instance-seeds 0 1 2 --json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.optimize import linprog

from patrolrl.instances import generate_instance


def covered_sets(dist: np.ndarray, attack: np.ndarray, p: int) -> set[frozenset[int]]:
    """Every set of vertices one path from ``p`` reaches within their attack times, with
    ``p``."""
    k = len(attack)
    found: set[frozenset[int]] = set()
    earliest: dict[tuple[int, frozenset[int]], float] = {}  # a path there, and its time

    def walk(u: int, t: float, seen: frozenset[int]) -> None:
        if earliest.get((u, seen), np.inf) <= t:
            return  # an earlier path to the same place with the same set covers as much
        earliest[(u, seen)] = t
        found.add(seen)
        for v in range(k):
            if v not in seen and t + dist[u, v] <= attack[v]:
                walk(v, t + dist[u, v], seen | {v})

    walk(p, 0.0, frozenset({p}))
    return found


def bounds(dist: np.ndarray, attack: np.ndarray) -> dict[str, float]:
    k = len(attack)
    sets = sorted({s for p in range(k) for s in covered_sets(dist, attack, p)}, key=sorted)
    uniform = max(len(s) for s in sets) / k
    # maximize z: sum_s x_s [v in s] >= z for every v, sum_s x_s = 1, x >= 0
    n = len(sets)
    cover = np.array([[v in s for s in sets] for v in range(k)], float)
    c = np.zeros(n + 1)
    c[-1] = -1.0
    a_ub = np.hstack([-cover, np.ones((k, 1))])
    a_eq = np.hstack([np.ones((1, n)), np.zeros((1, 1))])
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(k), A_eq=a_eq, b_eq=[1.0], bounds=(0, None))
    if not res.success:
        raise SystemExit(f"linprog: {res.message}")
    return {"uniform_target": uniform, "worst_target": float(-res.fun), "covered_sets": n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=10)
    ap.add_argument("--instance-seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    start = time.perf_counter()
    out = {}
    for seed in args.instance_seeds:
        inst = generate_instance(args.vertices, seed)
        out[inst.name] = bounds(np.asarray(inst.dist), np.asarray(inst.attack_times))
    if args.json:
        print(json.dumps({"bounds": out, "seconds": time.perf_counter() - start}, indent=1))
    else:
        for name, b in out.items():
            print(f"{name}: uniform {b['uniform_target']:.2f}, worst {b['worst_target']:.2f}")


if __name__ == "__main__":
    main()
