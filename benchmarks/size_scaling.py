"""Steps per second against the graph's size (10, 50, 100, 200 vertices), in one run on one
machine: the game alone (random moves, 256 games in one vmapped call) with the paper's
vector observation and with the graph layout, and PPO training of the MLP and of the graph
network at the DR defaults (belief and last-capture blocks), the graph network also with
sparse messages (``gnn_degree``: each vertex's edges in as many slots as the graph's largest
degree, instead of the ``K x K`` weights). Training uses a smaller batch
than the trainer's default (``--envs`` x ``--steps``, default 64 x 32), so that a 200-vertex
graph network's rollout (a 200 x 200 weight block per observation) fits in memory. Also
reports the GNN's training speed over the MLP's at 10 vertices with the trainer's defaults
(256 x 64), and that of the pretrained patroller's settings (``scripts/pretrained_gnn.json``
with the targets block). Prints JSON.

    python benchmarks/size_scaling.py [--sizes 10,50,100,200] [--updates 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

from patrolrl.game.env import make_params, reset, step
from patrolrl.instances import generate_instance
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.config import DR_DEFAULTS, TrainConfig
from patrolrl.training.config_files import load_config_file
from patrolrl.training.factories import obs_config
from patrolrl.training.ppo import DRSetting, env_params_for, make_learner

PRETRAINED_SETTINGS = Path(__file__).resolve().parents[1] / "scripts" / "pretrained_gnn.json"


def max_degree(k: int) -> int:
    """The largest number of edges at a vertex of the ``k``-vertex benchmark instance."""
    return int((generate_instance(k, 0).weights > 0).sum(axis=1).max())


def game_steps_per_second(config: TrainConfig, k: int, games: int = 256, length: int = 64):
    params = make_params(generate_instance(k, 0), obs=obs_config(config))
    v_reset = jax.vmap(reset, in_axes=(0, None))
    v_step = jax.vmap(step, in_axes=(0, 0, 0, None))

    def body(carry, key):
        obs, state = carry
        k_act, k_step = jax.random.split(key)
        action = jax.random.randint(k_act, (games,), 0, k)
        obs, state, *_ = v_step(jax.random.split(k_step, games), state, action, params)
        return (obs, state), obs[:, 0]

    @jax.jit
    def run(key):
        carry = v_reset(jax.random.split(key, games), params)
        return jax.lax.scan(body, carry, jax.random.split(key, length))[1]

    jax.block_until_ready(run(jax.random.key(0)))
    t0 = time.perf_counter()
    for i in range(3):
        out = run(jax.random.key(i + 1))
    jax.block_until_ready(out)
    return 3 * games * length / (time.perf_counter() - t0)


def train_steps_per_second(config: TrainConfig, k: int, updates: int) -> float:
    params = env_params_for(config, generate_instance(k, 0))
    init, update = make_learner(config, params)
    dr = DRSetting.from_config(config)
    learner = jax.jit(init)(jax.random.key(0), dr)
    fn = jax.jit(update)
    learner, metrics = fn(learner, dr)
    jax.block_until_ready(metrics)
    t0 = time.perf_counter()
    for _ in range(updates):
        learner, metrics = fn(learner, dr)
    jax.block_until_ready(metrics)
    return updates * config.batch_size / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10,50,100,200")
    ap.add_argument("--updates", type=int, default=5)
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=32)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    base = TrainConfig(total_steps=10**8).replace(**DR_DEFAULTS)
    small = base.replace(num_envs=args.envs, num_steps=args.steps)
    rows = []
    for k in (int(s) for s in args.sizes.split(",")):
        row: dict = {"vertices": k, "max_degree": max_degree(k)}
        variants = {
            "mlp": small.replace(policy="mlp"),
            "gnn": small.replace(policy="gnn"),
            "gnn_sparse": small.replace(policy="gnn", gnn_degree=row["max_degree"]),
        }
        for name, cfg in variants.items():
            row[f"game_{name}_layout_sps"] = game_steps_per_second(cfg, k)
            row[f"train_{name}_sps"] = train_steps_per_second(cfg, k, args.updates)
        for name in ("gnn", "gnn_sparse"):
            row[f"train_{name}_over_mlp"] = row[f"train_{name}_sps"] / row["train_mlp_sps"]
        rows.append(row)
    default = {
        p: train_steps_per_second(base.replace(policy=p), 10, args.updates) for p in ("mlp", "gnn")
    }
    shipped = base.replace(policy="gnn", targets=True, **load_config_file(PRETRAINED_SETTINGS))
    default["shipped"] = train_steps_per_second(shipped, 10, args.updates)
    result = {
        "benchmark": "size_scaling",
        "train_batch": [args.envs, args.steps],
        "updates": args.updates,
        "sizes": rows,
        "defaults_10_vertices": {
            "mlp_sps": default["mlp"],
            "gnn_sps": default["gnn"],
            "gnn_over_mlp": default["gnn"] / default["mlp"],
            "shipped_gnn_sps": default["shipped"],
            "shipped_gnn_over_mlp": default["shipped"] / default["mlp"],
        },
        "commit": git_commit(),
        "machine": machine_info(),
    }
    print(json.dumps(result, indent=1 if args.json else None))


if __name__ == "__main__":
    main()
