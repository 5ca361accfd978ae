#!/usr/bin/env bash
# table/ again with the team of 8 started from the team of 4 (mlp-N8-from-N4-24M) at N = 8;
# every other cell is table/'s (copied: the same runs, the same games).
cd "$(dirname "$0")"
git -C ../.. rev-parse --short HEAD > table_init/commit.txt
start=$(date +%s)
patrolrl reproduce teams --out table_init --instances cumberland --patrollers 1,2,4,8 \
  --run "MLP team=mlp-N1-24M" --run "MLP team=mlp-N2-24M" --run "MLP team=mlp-N4-24M" \
  --run "MLP team=mlp-N8-from-N4-24M" --episodes 2000 --no-progress > table_init/reproduce.log 2>&1
echo "rc=$? $(( $(date +%s) - start )) s" >> table_init/reproduce.log
