#!/usr/bin/env bash
# Regenerates everything under results/ (the published reproduction), on the full budgets.
# Wall time on the project's 2-core machine: see results/*/run.json.
set -euo pipefail
cd "$(dirname "$0")/.."
patrolrl reproduce table1 --out results/table1 --no-progress
patrolrl reproduce ablation --steps 2000000 --out results/ablation --no-progress
patrolrl reproduce table1 --instance-seeds 0,1,2 --steps 1000000 --dr-steps 4000000 \
    --episodes 2000 --out results/multi_instance --no-progress
