#!/usr/bin/env bash
# The four runs and the baselines on cumberland, N = 1, 2, 4, 8, in games of 1000 arrivals of
# each patroller (reproduce teams --per-patroller). N = 1's cells are table/'s (the same games).
cd "$(dirname "$0")"
git -C ../.. rev-parse --short HEAD > table_per_patroller/commit.txt
start=$(date +%s)
patrolrl reproduce teams --out table_per_patroller --instances cumberland --patrollers 1,2,4,8 \
  --per-patroller --run "MLP team=mlp-N1-24M" --run "MLP team=mlp-N2-24M" \
  --run "MLP team=mlp-N4-24M" --run "MLP team=mlp-N8-24M" --episodes 2000 --no-progress \
  > table_per_patroller/reproduce.log 2>&1
echo "rc=$? $(( $(date +%s) - start )) s" >> table_per_patroller/reproduce.log
