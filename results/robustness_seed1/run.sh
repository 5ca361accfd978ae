cd "$(git rev-parse --show-toplevel)"
start=$(date +%s)
patrolrl train --vertices 10 --instance-seed 101 --attacker dr --steps 24000000 --seed 1 --out results/robustness_seed1/runs/delaunay-10-seed101-train1 --no-progress > train.log 2>&1
echo "train rc=$? wall=$(( $(date +%s) - start ))" >> train.log
s2=$(date +%s)
patrolrl evaluate --patroller results/robustness_seed1/runs/delaunay-10-seed101-train1 --attacker all --episodes 2000 --seed 0 --json --no-progress > results/robustness_seed1/runs/delaunay-10-seed101-train1/eval2000.json 2>>train.log
echo "eval rc=$? wall=$(( $(date +%s) - s2 ))" >> train.log
