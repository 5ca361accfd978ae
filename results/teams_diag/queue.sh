#!/usr/bin/env bash
# The team recipe on DIAG_labs, N = 2: DR over the six and NONE, --idleness-limit 1800 (0.95x
# the Cyclic team's worst idleness with no attacker, 1901 in results/teams), 24M steps; then
# `reproduce teams` with the three baselines and the run (2000 games a cell). Resumable.
set -u
cd "$(dirname "$0")"
run=mlp-N2-limit1800-none-24M
if [ ! -s "$run/policy.msgpack" ]; then
  extra=""; [ -d "$run" ] && extra="--resume"
  start=$(date +%s)
  patrolrl train --patrollers 2 --instance DIAG_labs --attackers MIA,AIA,MISA,SIA,MVA,PA,NONE \
    --idleness-limit 1800 --steps 24000000 --seed 0 --out "$run" $extra --no-progress >> "$run.log" 2>&1
  echo "$run: rc=$? $(( $(date +%s) - start )) s at $(git rev-parse --short HEAD)" >> wall.txt
fi
start=$(date +%s)
patrolrl reproduce teams --out table --instances DIAG_labs --patrollers 2 \
  --run "MLP team=$run" --episodes 2000 --no-progress > table.log 2>&1
echo "table: rc=$? $(( $(date +%s) - start )) s at $(git rev-parse --short HEAD)" >> wall.txt
