"""MI-P against the six attackers on every bundled map, with the scaled deadline set (the
default, SPEC section 1) and with the absolute one; writes results/maps/.

Each cell gives the mean return and the mean game length (transitions), over ``--episodes``
games, on the map's attributes of ``--attribute-seed``.

    python scripts/map_table.py [--episodes 2000] [--attribute-seed 0] [--out results/maps]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from patrolrl.experiments.evaluate import evaluate
from patrolrl.experiments.reproduce import MODELS
from patrolrl.fileio import atomic_write_text
from patrolrl.game import make_params
from patrolrl.instances import DEADLINE_MODES, example_maps, load_instance
from patrolrl.patrollers import max_idleness_patroller
from patrolrl.provenance import script_record


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--attribute-seed", type=int, default=0)
    ap.add_argument("--out", default="results/maps")
    args = ap.parse_args()
    out = Path(args.out)
    t0 = time.perf_counter()
    rows = []
    for name in example_maps():
        for mode in DEADLINE_MODES:
            inst = load_instance(name, seed=args.attribute_seed, deadlines=mode)  # type: ignore[arg-type]
            cells = evaluate(
                max_idleness_patroller,
                make_params(inst, "dr"),
                MODELS,
                args.episodes,
                seed=0,
                name="MI-P",
                show_progress=False,
            )
            rows.append(
                {
                    "map": name,
                    "deadlines": mode,
                    "vertices": inst.num_vertices,
                    "m": inst.mean_distance,
                    "deadline_set": inst.deadlines.tolist(),
                    "cells": [c.as_dict() for c in cells],
                }
            )
    wall = time.perf_counter() - t0
    head = "| map | K | m | deadlines | " + " | ".join(MODELS) + " | length vs MIA |"
    lines = [
        f"MI-P, mean return ± s.e. over {args.episodes} games per cell; attributes of seed "
        f"{args.attribute_seed}.",
        "",
        head,
        "|---" * (head.count("|") - 1) + "|",
    ]
    for r in rows:
        cells = {c["attacker"]: c for c in r["cells"]}
        d = ", ".join(f"{v:.0f}" for v in r["deadline_set"])
        lines.append(
            f"| {r['map']} | {r['vertices']} | {r['m']:.1f} | {r['deadlines']}: {d} | "
            + " | ".join(
                f"{cells[m]['mean_return']:.2f} ± {cells[m]['stderr']:.2f}" for m in MODELS
            )
            + f" | {cells['MIA']['mean_length']:.1f} |"
        )
    record = script_record(
        wall, episodes=args.episodes, attribute_seed=args.attribute_seed, rows=rows
    )
    atomic_write_text(out / "maps.json", json.dumps(record, indent=1) + "\n")
    atomic_write_text(out / "maps_table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"{len(rows) * len(MODELS) * args.episodes} games in {wall:.1f} s")


if __name__ == "__main__":
    main()
