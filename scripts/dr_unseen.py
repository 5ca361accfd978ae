"""The default DR patroller (`patrolrl train --attacker dr`, trained by publish_results.sh
on instance seeds 1 and 2, which played no part in choosing it) against the six attackers,
beside MI-P on the same instance; writes results/dr_unseen/dr_unseen.md and .json.

    python scripts/dr_unseen.py [--episodes 5000] [--out results/dr_unseen]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from patrolrl.experiments.evaluate import evaluate
from patrolrl.experiments.reproduce import MODELS
from patrolrl.fileio import atomic_write_text
from patrolrl.game import make_params
from patrolrl.patrollers import get_patroller, max_idleness_patroller
from patrolrl.provenance import script_record


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=5000)
    ap.add_argument("--out", default="results/dr_unseen")
    args = ap.parse_args()
    out = Path(args.out)
    t0 = time.perf_counter()
    rows = {}
    for run_dir in sorted(p for p in out.iterdir() if (p / "policy.msgpack").exists()):
        spec = get_patroller(run_dir)
        params = make_params(spec.instance, "dr", obs=spec.obs)
        dr = evaluate(spec, params, MODELS, args.episodes, name=run_dir.name, show_progress=False)
        mip = evaluate(
            max_idleness_patroller,
            make_params(spec.instance, "dr"),
            MODELS,
            args.episodes,
            name="MI-P",
            show_progress=False,
        )
        rows[run_dir.name] = {
            "instance": spec.instance.name,
            "dr": [c.as_dict() for c in dr],
            "mip": [c.as_dict() for c in mip],
        }
    lines = ["| instance | patroller | " + " | ".join(MODELS) + " | mean | worst |"]
    lines.append("|---" * (len(MODELS) + 4) + "|")
    for r in rows.values():
        for label, key in (("DR-PPO (train defaults)", "dr"), ("MI-P", "mip")):
            v = np.array([c["mean_return"] for c in r[key]])
            lines.append(
                f"| {r['instance']} | {label} | "
                + " | ".join(f"{x:.1f}" for x in v)
                + f" | {v.mean():.1f} | {v.min():.1f} |"
            )
        d = np.array([c["mean_return"] for c in r["dr"]])
        m = np.array([c["mean_return"] for c in r["mip"]])
        lines.append(
            f"| | ratio to MI-P | | | | | | | {d.mean() / m.mean():.1f}x | "
            f"{d.min() / m.min():.1f}x |"
        )
    record = script_record(time.perf_counter() - t0, episodes=args.episodes, rows=rows)
    atomic_write_text(out / "dr_unseen.json", json.dumps(record, indent=1) + "\n")
    atomic_write_text(out / "dr_unseen.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
