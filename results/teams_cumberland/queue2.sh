#!/usr/bin/env bash
# The learned team on cumberland for N = 8, 4, 2, 1 (24M steps each, trained on the six
# alone, no idleness cost; N = 1 is the one-patroller DR-PPO of `train --attacker dr`), then
# `reproduce teams` with the three baselines and the four runs as one strategy (2000 games a
# cell). Resumable: a finished run is skipped, an interrupted one resumes (--resume).
set -u
cd "$(dirname "$0")"
six=MIA,AIA,MISA,SIA,MVA,PA
while pgrep -f "patrolrl train --patrollers 8 .*cumberland" > /dev/null; do sleep 20; done
for n in 8 4 2 1; do
  run=mlp-N$n-24M
  if [ ! -s "$run/policy.msgpack" ]; then
    extra=""; [ -d "$run" ] && extra="--resume"
    if [ "$n" = 1 ]; then team="--attacker dr"; else team="--patrollers $n --attackers $six"; fi
    start=$(date +%s)
    patrolrl train $team --instance cumberland --steps 24000000 --seed 0 --out "$run" $extra --no-progress >> "$run.log" 2>&1
    echo "$run: rc=$? $(( $(date +%s) - start )) s at $(git rev-parse --short HEAD)" >> wall.txt
  fi
done
start=$(date +%s)
patrolrl reproduce teams --out table --instances cumberland --patrollers 1,2,4,8 \
  --run "MLP team=mlp-N1-24M" --run "MLP team=mlp-N2-24M" --run "MLP team=mlp-N4-24M" \
  --run "MLP team=mlp-N8-24M" --episodes 2000 --no-progress > table.log 2>&1
echo "table: rc=$? $(( $(date +%s) - start )) s at $(git rev-parse --short HEAD)" >> wall.txt
