"""Env steps per second of PPO training with the GRU policy against the MLP, at the trainer's
defaults otherwise (256 games x 64 steps, 4 minibatches, 4 epochs), on a 10-vertex instance
under domain randomization, in one run on one machine. Prints JSON with the ratio.

    python benchmarks/gru_throughput.py [--updates 20] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import jax

from patrolrl.instances import generate_instance
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.config import DR_DEFAULTS, TrainConfig
from patrolrl.training.ppo import DRSetting, env_params_for, make_learner


def steps_per_second(config: TrainConfig, updates: int) -> dict[str, float]:
    params = env_params_for(config, generate_instance(10, 0))
    init, update = make_learner(config, params)
    dr = DRSetting.from_config(config)
    learner = jax.jit(init)(jax.random.key(0), dr)
    step = jax.jit(update)
    t0 = time.perf_counter()
    learner, metrics = step(learner, dr)
    jax.block_until_ready(metrics)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(updates):
        learner, metrics = step(learner, dr)
    jax.block_until_ready(metrics)
    wall = time.perf_counter() - t0
    return {"steps_per_second": updates * config.batch_size / wall, "first_update_s": compile_s}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--updates", type=int, default=20)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    base = TrainConfig(attacker="dr", total_steps=10**8).replace(**DR_DEFAULTS)
    result: dict = {"benchmark": "gru_throughput", "updates": args.updates}
    for policy in ("mlp", "gru"):
        result[policy] = steps_per_second(base.replace(policy=policy), args.updates)
    result["gru_over_mlp"] = result["gru"]["steps_per_second"] / result["mlp"]["steps_per_second"]
    result["memory_size"] = base.memory_size
    result.update(commit=git_commit(), machine=machine_info())
    print(json.dumps(result, indent=1 if args.json else None))


if __name__ == "__main__":
    main()
