#!/usr/bin/env bash
# table_per_patroller/ with the team of 8 started from the team of 4 at N = 8 (its other cells
# copied from table_per_patroller/cells: the same runs and games).
cd "$(dirname "$0")"
git -C ../.. rev-parse --short HEAD > table_per_patroller_init/commit.txt
start=$(date +%s)
patrolrl reproduce teams --out table_per_patroller_init --instances cumberland --patrollers 1,2,4,8 \
  --per-patroller --run "MLP team=mlp-N1-24M" --run "MLP team=mlp-N2-24M" \
  --run "MLP team=mlp-N4-24M" --run "MLP team=mlp-N8-from-N4-24M" --episodes 2000 --no-progress \
  > table_per_patroller_init/reproduce.log 2>&1
echo "rc=$? $(( $(date +%s) - start )) s" >> table_per_patroller_init/reproduce.log
