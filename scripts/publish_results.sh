#!/usr/bin/env bash
# Regenerates everything under results/ (the published reproduction), on the full budgets.
# Wall time on the project's 2-core machine: see results/*/run.json. It runs the package
# as a module, so that PYTHONPATH can point it at a checkout (a git worktree, say).
set -euo pipefail
cd "$(dirname "$0")/.."
python -m patrolrl.cli.main reproduce table1 --out results/table1 --no-progress
python -m patrolrl.cli.main reproduce ablation --steps 2000000 --out results/ablation --no-progress
python -m patrolrl.cli.main reproduce table1 --instance-seeds 0,1,2 --steps 1000000 --dr-steps 4000000 \
    --episodes 2000 --out results/multi_instance --no-progress
python scripts/mip_table.py
python scripts/map_table.py
python scripts/dr_variants.py
for s in 1 2; do  # the default DR patroller on instances it was not chosen on
  run="results/dr_unseen/instance_seed_$s"
  [ -f "$run/policy.msgpack" ] || python -m patrolrl.cli.main train --vertices 10 \
      --instance-seed "$s" --steps 16000000 --out "$run" --no-progress
done
python scripts/dr_unseen.py
python scripts/replays.py --patroller results/dr_variants/runs/belief-distill
