#!/usr/bin/env bash
# A team of 8 on cumberland started from the team of 4's policy (train --init), 24M steps.
cd "$(dirname "$0")"
start=$(date +%s)
git -C ../.. rev-parse --short HEAD > mlp-N8-from-N4-24M.commit
patrolrl train --patrollers 8 --attackers MIA,AIA,MISA,SIA,MVA,PA --instance cumberland \
  --init mlp-N4-24M --steps 24000000 --seed 0 --out mlp-N8-from-N4-24M --no-progress \
  > mlp-N8-from-N4-24M.log 2>&1
echo "rc=$? $(( $(date +%s) - start )) s" >> mlp-N8-from-N4-24M.log
