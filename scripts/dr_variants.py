"""Train domain-randomized variants on one instance and evaluate each against the six
attackers; writes results/dr_variants/ (a table with mean, worst and the share of the best
specialist per column, cells.json and run.json).

Every variant is an ordinary run directory under OUT/runs; rerunning the command skips the
finished ones and resumes the unfinished ones.

    python scripts/dr_variants.py [--steps 24000000] [--episodes 5000] \
        [--teachers results/table1/runs] [--variants belief-distill,...] [--out results/dr_variants]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from patrolrl.experiments.reproduce import MODELS
from patrolrl.fileio import atomic_write_text
from patrolrl.provenance import git_commit, machine_info

BASE = ["--attacker", "dr", "--dr-mode", "balanced", "--per-model-advantages"]
VARIANTS: dict[str, list[str]] = {
    # RL only, the paper's state plus the last-capture block
    "last-capture": BASE + ["--last-capture"],
    # RL only, with the belief block
    "belief": BASE + ["--last-capture", "--belief"],
    # RL only, with the belief block, a GRU policy (memory 64) in place of the MLP
    "gru-belief": BASE + ["--last-capture", "--belief", "--policy", "gru"],
    # PPO on every step, distillation from the specialists after the first capture
    "belief-distill": BASE + ["--last-capture", "--belief", "--teachers", "{teachers}"],
    # the same, distillation weighted by the belief's posterior of the game's model
    "belief-distill-weighted": BASE
    + ["--last-capture", "--belief", "--teachers", "{teachers}", "--distill-when", "belief"],
}


def _patrolrl(*args: str) -> str:
    cmd = [sys.executable, "-m", "patrolrl.cli.main", *args]
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=24_000_000)
    ap.add_argument("--episodes", type=int, default=5000)
    ap.add_argument("--instance-seed", type=int, default=0)
    ap.add_argument("--teachers", default="results/table1/runs")
    ap.add_argument("--reference", default="results/table1/table1.csv")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--out", default="results/dr_variants")
    args = ap.parse_args()
    out = Path(args.out)
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in names if v not in VARIANTS]
    if unknown:
        sys.exit(f"--variants: unknown variant {unknown[0]!r} (choose from {', '.join(VARIANTS)})")
    record_path = out / "run.json"
    record = json.loads(record_path.read_text()) if record_path.exists() else {"variants": {}}
    for name in names:
        run_dir = out / "runs" / name
        status = run_dir / "status.json"
        done = status.exists() and json.loads(status.read_text()).get("finished")
        t0 = time.perf_counter()
        if not done:
            if (run_dir / "config.json").exists():
                _patrolrl("train", "--resume", str(run_dir), "--no-progress")
            else:
                flags = [f.format(teachers=args.teachers) for f in VARIANTS[name]]
                _patrolrl(
                    "train",
                    "--vertices",
                    "10",
                    "--instance-seed",
                    str(args.instance_seed),
                    *flags,
                    "--steps",
                    str(args.steps),
                    "--out",
                    str(run_dir),
                    "--no-progress",
                )
        t1 = time.perf_counter()
        cells = json.loads(
            _patrolrl(
                "evaluate",
                "--patroller",
                str(run_dir),
                "--episodes",
                str(args.episodes),
                "--json",
                "--no-progress",
            )
        )
        entry = record["variants"].get(name, {})
        entry.update(
            flags=VARIANTS[name],
            cells=cells,
            evaluate_seconds=time.perf_counter() - t1,
            train_wall_seconds=json.loads(status.read_text())["wall_time"],
            commit=git_commit(),
        )
        if not done:
            entry["train_invocation_seconds"] = t1 - t0
        record["variants"][name] = entry
        record.update(
            command="python " + " ".join(sys.argv),
            steps=args.steps,
            episodes=args.episodes,
            instance_seed=args.instance_seed,
            machine=machine_info(),
        )
        atomic_write_text(record_path, json.dumps(record, indent=1) + "\n")
        print(f"{name}: done", file=sys.stderr)
    best = _best_specialists(Path(args.reference))
    head = "| variant | " + " | ".join(MODELS) + " | mean | worst | min normalized |"
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for name, entry in record["variants"].items():
        ret = {c["attacker"]: c["mean_return"] for c in entry["cells"]}
        vals = np.array([ret[m] for m in MODELS])
        norm = vals / np.array([best[m] for m in MODELS]) if best else None
        lines.append(
            f"| {name} | "
            + " | ".join(f"{v:.1f}" for v in vals)
            + f" | {vals.mean():.1f} | {vals.min():.1f} | "
            + (f"{norm.min():.2f}" if norm is not None else "")
            + " |"
        )
        first = {c["attacker"]: c["first_catch_rate"] for c in entry["cells"]}
        lines.append(
            "| (first attack caught) | "
            + " | ".join(f"{first[m]:.2f}" for m in MODELS)
            + " | | | |"
        )
    if best:
        lines.append(
            "| best specialist (reference) | "
            + " | ".join(f"{best[m]:.1f}" for m in MODELS)
            + " | | | |"
        )
    atomic_write_text(out / "dr_variants.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


def _best_specialists(path: Path) -> dict[str, float]:
    """The best specialist (``PPO-<MODEL>`` rows) of each column of a table1.csv."""
    if not path.exists():
        return {}
    import csv

    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    spec = [r for r in rows if r["patroller"].startswith("PPO-")]
    return {m: max(float(r[m]) for r in spec) for m in MODELS}


if __name__ == "__main__":
    main()
