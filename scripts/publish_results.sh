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
