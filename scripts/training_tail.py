"""Each model's training return and first-catch rate at the end of runs: the mean of
``metrics.csv``'s ``return/MODEL`` and ``first_catch/MODEL`` over a run's last updates (the
sampled policy's games, as training played them). For runs that ``evaluate`` cannot play,
such as the oracle's ablation bound (``--oracle-model``), beside runs that it can. Prints
JSON.

    python scripts/training_tail.py RUN [RUN ...] [--updates 60]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path


def tail(run: Path, updates: int) -> dict[str, dict[str, float]]:
    with open(run / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))[-updates:]
    models = [k.split("/", 1)[1] for k in rows[0] if k.startswith("return/")]
    out = {}
    for m in models:
        means = {}
        for stat in ("return", "first_catch"):
            values = [float(r[f"{stat}/{m}"]) for r in rows if r.get(f"{stat}/{m}")]
            values = [v for v in values if not math.isnan(v)]
            means[stat] = round(sum(values) / len(values), 4) if values else math.nan
        out[m] = means
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--updates", type=int, default=60)
    a = ap.parse_args()
    result = {str(r): tail(r, a.updates) for r in a.runs}
    print(json.dumps({"updates": a.updates, "runs": result}, indent=1))


if __name__ == "__main__":
    main()
