"""Mean training return per model of runs, in windows of env steps (results/gnn_probes)."""

from __future__ import annotations

import argparse
import csv
import json

MODELS = ("MIA", "AIA", "MISA", "SIA", "MVA", "PA")


def window_means(path: str, lo: float, hi: float) -> list[float]:
    """The mean return and each model's, averaged over the rows with lo <= steps < hi."""
    with open(path) as fh:
        rows = [r for r in csv.DictReader(fh) if lo <= float(r["env_steps"]) < hi]
    if not rows:
        raise SystemExit(f"{path}: no rows between {lo:.0f} and {hi:.0f} steps")
    keys = ["mean_return", *(f"return/{m}" for m in MODELS)]
    return [round(sum(float(r[k]) for r in rows) / len(rows), 1) for k in keys]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("window", nargs=2, type=float, help="LO HI env steps")
    parser.add_argument("metrics", nargs="+", help="metrics.csv files")
    args = parser.parse_args()
    out = {p: window_means(p, *args.window) for p in args.metrics}
    print(json.dumps({"columns": ["mean", *MODELS], "runs": out}, indent=1))


if __name__ == "__main__":
    main()
