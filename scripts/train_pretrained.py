"""Train the pretrained graph-network patroller, test it zero-shot, and ship it in the package.

    python scripts/train_pretrained.py [--out results/generalize] [--steps 8000000]
        [--episodes 500]

Runs ``patrolrl generalize`` (which resumes whatever is already on disk): one GNN, with the
settings of ``scripts/pretrained_gnn.json`` (64 units per vertex, three message-passing layers
and a learning rate of 1e-3) over the DR defaults, trained
across 1,000 generated instances of 8 to 12 vertices, tested zero-shot on unseen generated
instances of 10, 20, 50, 60, 100 and 200 vertices and on every bundled map, beside MI-P and,
on five of them, an MLP trained on that instance alone with the same budget. Then copies
the GNN's run (``config.json``, ``instance.json``, ``policy.msgpack``) into
``src/patrolrl/patrollers/pretrained_gnn/`` with ``PROVENANCE.md`` (the commands, the commit,
the wall times and the zero-shot results) and ``provenance.json``.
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

from patrolrl.fileio import atomic_write_text
from patrolrl.provenance import script_record

TRAIN = "8-12:0-199"
TEST = "10:1000-1003,20|50|60|100|200:1000,maps"
MLP_ON = "10:1000-1003,60:1000"
PACKAGE = Path(__file__).resolve().parents[1] / "src/patrolrl/patrollers/pretrained_gnn"
SETTINGS = Path(__file__).resolve().with_name("pretrained_gnn.json")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/generalize"))
    ap.add_argument("--steps", type=int, default=8_000_000)
    ap.add_argument("--episodes", type=int, default=500)
    args = ap.parse_args()
    t0 = time.perf_counter()
    cmd = [
        "patrolrl", "generalize", "--train", TRAIN, "--test", TEST, "--mlp-instances", MLP_ON,
        "--steps", str(args.steps), "--episodes", str(args.episodes), "--out", str(args.out),
        "--config", os.path.relpath(SETTINGS), "--no-progress",
    ]  # fmt: skip
    print("$", " ".join(cmd), file=sys.stderr, flush=True)
    subprocess.run(cmd, check=True)
    run = args.out / "runs" / "gnn"
    PACKAGE.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "instance.json", "policy.msgpack"):
        shutil.copyfile(run / name, PACKAGE / name)
    status = json.loads((run / "status.json").read_text())
    record = script_record(
        time.perf_counter() - t0,
        generalize_command=" ".join(cmd),
        training_command=json.loads((run / "config.json").read_text())["command"],
        training_commit=json.loads((run / "config.json").read_text())["commit"],
        training_wall_seconds=status["wall_time"],
        env_steps=status["env_steps"],
        generalize_summary=json.loads((args.out / "run.json").read_text())["summary"],
    )
    atomic_write_text(PACKAGE / "provenance.json", json.dumps(record, indent=1) + "\n")
    table = (args.out / "generalize.md").read_text()
    atomic_write_text(
        PACKAGE / "PROVENANCE.md",
        "# The pretrained graph-network patroller\n\n"
        "`--patroller pretrained` and `--init pretrained` load this run. It was written by\n"
        f"`{record['command']}` at commit `{record['commit']}`.\n\n"
        f"- Training: `{record['training_command']}` (commit `{record['training_commit']}`),\n"
        f"  {record['env_steps']:,} env steps in {record['training_wall_seconds']:.0f} s on\n"
        f"  {record['machine']['cpu_count']} CPU cores.\n"
        f"- Zero-shot tests: `{record['generalize_command']}`.\n\n"
        f"## Zero-shot results ({args.episodes} games per cell)\n\n{table}",
    )
    print(f"pretrained patroller written to {PACKAGE}", file=sys.stderr)


if __name__ == "__main__":
    main()
