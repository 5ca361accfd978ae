"""MI-P against the six attackers on the generated 10-vertex instances of seeds 0-4 (5000
games per cell), beside the paper's MI-P row; writes results/mip/.

    python scripts/mip_table.py [--episodes 5000] [--seeds 0,1,2,3,4]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from patrolrl.experiments.evaluate import evaluate
from patrolrl.experiments.reproduce import MODELS, PAPER_MIP
from patrolrl.fileio import atomic_write_text
from patrolrl.game import make_params
from patrolrl.instances import generate_instance
from patrolrl.patrollers import max_idleness_patroller
from patrolrl.provenance import script_record


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=5000)
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--out", default="results/mip")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    out = Path(args.out)
    t0 = time.perf_counter()
    rows = {}
    for s in seeds:
        inst = generate_instance(10, s)
        cells = evaluate(
            max_idleness_patroller,
            make_params(inst, "dr"),
            MODELS,
            args.episodes,
            seed=0,
            name="MI-P",
            show_progress=False,
        )
        rows[s] = [c.as_dict() for c in cells]
    wall = time.perf_counter() - t0
    mean = np.mean([[c["mean_return"] for c in rows[s]] for s in seeds], axis=0)
    lines = ["| instance seed | " + " | ".join(MODELS) + " |", "|---" * 7 + "|"]
    for s in seeds:
        lines.append(
            f"| {s} | "
            + " | ".join(f"{c['mean_return']:.2f} ± {c['stderr']:.2f}" for c in rows[s])
            + " |"
        )
    lines.append("| **mean** | " + " | ".join(f"**{v:.2f}**" for v in mean) + " |")
    lines.append("| paper (Table I) | " + " | ".join(f"{v}" for v in PAPER_MIP) + " |")
    record = script_record(
        wall,
        episodes=args.episodes,
        seeds=seeds,
        mean=mean.tolist(),
        paper=list(PAPER_MIP),
        cells=rows,
    )
    atomic_write_text(out / "mip.json", json.dumps(record, indent=1) + "\n")
    atomic_write_text(out / "mip_table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"{len(seeds) * len(MODELS) * args.episodes} games in {wall:.1f} s")


if __name__ == "__main__":
    main()
