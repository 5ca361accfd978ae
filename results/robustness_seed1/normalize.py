"""The seed-1 run on instance 101: each column divided by its specialist
(``experiments.generalization.over_ceiling``), and the evaluation's first-catch rates.

    python results/robustness_seed1/normalize.py
"""

import csv
import json

from patrolrl.experiments.generalization import over_ceiling

MODELS = ["MIA", "AIA", "MISA", "SIA", "MVA", "PA"]
RUN = "results/robustness_seed1/runs/delaunay-10-seed101-train1/eval2000.json"

with open("results/robustness/specialists.csv") as fh:
    specialist = {r["patroller"]: r for r in csv.DictReader(fh)}["delaunay-10-seed101"]
with open(RUN) as fh:
    cells = {c["attacker"]: c for c in json.load(fh)}
values = [cells[m]["mean_return"] for m in MODELS]
norm = over_ceiling(values, [float(specialist[m]) for m in MODELS])
print(" | ".join(f"{v:.1f} ({n:.2f})" for v, n in zip(values, norm, strict=True)))
print(f"mean {sum(values) / 6:.1f}, min normalized {min(norm):.2f}")
print("first catch", {m: cells[m]["first_catch_rate"] for m in MODELS})
print("captures given first", {m: round(cells[m]["captures_given_first"], 1) for m in MODELS})
