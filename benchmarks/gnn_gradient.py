"""Where a graph network's update spends its time: milliseconds per gradient of a PPO-sized
minibatch (4,096 observations of a 10-vertex game at the DR defaults) for the graph network
with 0 to 3 rounds of message passing, against the MLP, interleaved in one run on one
machine. The difference between rows is the cost of one message-passing layer. Each is one
pass over the minibatch; ``gnn_accumulated`` is the default graph network's gradient as the
trainer computes it, accumulated over parts of the minibatch
(:func:`patrolrl.training.ppo.gradient_chunks`). Prints JSON.

    python benchmarks/gnn_gradient.py [--batch 4096] [--repeats 10] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.game.env import observation, reset
from patrolrl.instances import generate_instance
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.config import DR_DEFAULTS, TrainConfig
from patrolrl.training.factories import obs_normalizer, policy_network
from patrolrl.training.ppo import accumulated, env_params_for, gradient_chunks

VERTICES = 10


def observations(config: TrainConfig, batch: int) -> jax.Array:
    """``batch`` observations of fresh games on a generated instance, as the learner feeds
    them to its network (normalized)."""
    params = env_params_for(config, generate_instance(VERTICES, 0))
    keys = jax.random.split(jax.random.key(0), batch)
    states = jax.vmap(lambda k: reset(k, params)[1])(keys)
    obs = jax.vmap(observation, in_axes=(0, None))(states, params)
    normalizer = obs_normalizer(config)
    return normalizer.normalize(normalizer.update(normalizer.create(obs.shape[-1]), obs), obs)


def gradient_fn(config: TrainConfig, obs: jax.Array, chunks: int = 1):
    net = policy_network(config, VERTICES)
    variables = net.init(jax.random.key(1), obs[0])

    def loss(p: object, x: jax.Array) -> jax.Array:
        logits, value = net.apply(p, x)
        return jnp.mean(jax.nn.log_softmax(logits)[:, 0]) + jnp.mean(value**2)

    fn = jax.jit(accumulated(jax.value_and_grad(loss), chunks))
    jax.block_until_ready(fn(variables, obs))
    return lambda: jax.block_until_ready(fn(variables, obs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    base = TrainConfig().replace(**DR_DEFAULTS)
    configs = {"mlp": base}
    configs.update({f"gnn_{n}_layers": base.replace(policy="gnn", gnn_layers=n) for n in range(4)})
    runs = {name: gradient_fn(c, observations(c, args.batch)) for name, c in configs.items()}
    gnn = base.replace(policy="gnn")  # the default graph network, accumulated as it trains
    chunks = gradient_chunks(
        gnn.replace(num_envs=args.batch, num_steps=1, num_minibatches=1), VERTICES
    )
    runs["gnn_accumulated"] = gradient_fn(gnn, observations(gnn, args.batch), chunks)
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(args.repeats):
        for name, run in runs.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
    result = {
        "benchmark": "gnn_gradient",
        "batch": args.batch,
        "vertices": VERTICES,
        "median_ms": {k: 1000 * float(np.median(v)) for k, v in times.items()},
    }
    ms = result["median_ms"]
    result["default_layers"] = gnn.gnn_layers
    result["accumulated_parts"] = chunks
    result["gnn_over_mlp"] = ms[f"gnn_{gnn.gnn_layers}_layers"] / ms["mlp"]
    result["accumulated_gnn_over_mlp"] = ms["gnn_accumulated"] / ms["mlp"]
    result.update(commit=git_commit(), machine=machine_info())
    print(json.dumps(result, indent=1 if args.json else None))


if __name__ == "__main__":
    main()
