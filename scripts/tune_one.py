"""One tuning run: train with the given config overrides on the 10-vertex instance of seed 0,
then evaluate (1000 games) against the given attackers; prints one JSON line.

    python scripts/tune_one.py '{"attacker": "MIA", "total_steps": 3000000}' [MIA,AIA,...]

results/tuning/*.jsonl hold the lines this printed for the settings they name.
"""

import json
import sys
import time

import jax
import jax.numpy as jnp

from patrolrl.experiments.evaluate import evaluate
from patrolrl.game.attackers import attacker_names
from patrolrl.instances import generate_instance
from patrolrl.training.config import TrainConfig
from patrolrl.training.factories import policy_logits
from patrolrl.training.ppo import DRSetting, env_params_for, make_learner

over = json.loads(sys.argv[1])
evals = sys.argv[2].split(",") if len(sys.argv) > 2 else None
cfg = TrainConfig(**over)
ep = env_params_for(cfg, generate_instance(10, over.get("extra", {}).get("iseed", 0)))
dr = DRSetting.from_config(cfg)
init, update = make_learner(cfg, ep)
init = jax.jit(init)
update = jax.jit(update)
t0 = time.time()
L = init(jax.random.key(cfg.seed), dr)
for _ in range(cfg.num_updates):
    L, m = update(L, dr)
jax.block_until_ready(L)
wall = time.time() - t0
lf = policy_logits(cfg, ep)
tree = (L.train_state.params, L.obs_stats)


def act(k, o, s, p):
    return jax.random.categorical(k, lf(tree[0], tree[1], o)).astype(jnp.int32)


names = evals or ([cfg.attacker] if cfg.attacker in attacker_names() else attacker_names())
res = evaluate(act, ep, names, 1000, show_progress=False)
print(
    json.dumps(
        {
            "over": over,
            "wall": round(wall, 1),
            "eval": {c.attacker: round(c.mean_return, 2) for c in res},
        }
    ),
    flush=True,
)
