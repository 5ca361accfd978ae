"""Steps per second of the Gymnasium interfaces, in one run so that their ratios compare:

- ``minimal``: a minimal numpy implementation of the same step (MIA, the paper's state), the
  floor any numpy env pays;
- ``single_numpy``: ``gym.make("patrolrl/Patrol-v0")`` on its default numpy engine;
- ``single_jax``: the same env with ``backend="jax"`` (one jitted call per step);
- ``team4_numpy`` and ``team4_jax``: a team of 4 patrollers (SPEC section 7), on each engine;
- ``vector_1024``: ``gym.make_vec(..., num_envs=1024, vectorization_mode="vector_entry_point")``;
- with ``--sb3``: SB3 PPO at matched settings (32 envs, 256 steps, minibatch 2048, 4 epochs)
  on the batched adapter and on 32 single numpy envs in a ``DummyVecEnv``.

All play random actions against MIA on the 10-vertex instance of seed 0. The machine is
shared and noisy, so the figures are measured in interleaved rounds (each interface once per
round) and each is the best of its rounds.

    python benchmarks/gym_envs.py [--steps 20000] [--sb3] [--sb3-steps 65536] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import patrolrl  # noqa: F401  (registers the env)
from patrolrl.instances import generate_instance
from patrolrl.provenance import git_commit, machine_info


def minimal_numpy_step_rate(steps: int) -> float:
    """A bare numpy version of one transition against MIA, with the paper's observation."""
    inst = generate_instance(10, 0)
    dist, attack = inst.dist, inst.attack_times
    k = inst.num_vertices
    rng = np.random.default_rng(0)
    deadlines = inst.deadlines
    t, pos, n = 0.0, 0, 0
    last, avg = np.zeros(k), np.zeros(k)
    hist = [0] * k
    target, end, deadline = -1, np.inf, deadlines[0]
    actions = rng.integers(k, size=steps)
    start = time.perf_counter()
    for a in actions:
        u = rng.random(4)
        a = int(a)
        if a == pos:
            a = (a + 1) % k
        t += dist[pos, a]
        pos = a
        n += 1
        last[a] = t
        idle = t - last
        avg += (idle - avg) / (n + 1)
        if target >= 0:
            if pos == target and t <= end:
                target, end = -1, np.inf
                deadline = t + deadlines[int(u[2] * len(deadlines))]
            elif t > end:
                t, pos, n, target, end, deadline = 0.0, 0, 0, -1, np.inf, deadlines[0]
                last[:] = 0.0
                avg[:] = 0.0
                continue
        if target < 0 and t >= deadline:
            scores = idle.copy()
            scores[pos] = -np.inf
            target = int(np.argmax(scores))
            end = t + attack[target]
        hist = hist[1:] + [a]
        np.concatenate([[t], hist, idle]).astype(np.float32)
    return steps / (time.perf_counter() - start)


def single_env_rate(steps: int, backend: str, patrollers: int = 1) -> float:
    env = gym.make("patrolrl/Patrol-v0", attacker="MIA", backend=backend, patrollers=patrollers)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(10, size=steps)
    for a in actions[:200]:  # warm up (and compile, for JAX)
        _, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset()
    start = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def vector_env_rate(num_envs: int, steps: int) -> float:
    env = gym.make_vec(
        "patrolrl/Patrol-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        attacker="MIA",
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(rng.integers(10, size=num_envs))
    start = time.perf_counter()
    for _ in range(steps):
        env.step(rng.integers(10, size=num_envs))
    return num_envs * steps / (time.perf_counter() - start)


def sb3_rates(total: int, rounds: int) -> dict[str, float]:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

    from patrolrl.integrations.sb3 import make_vec_env

    settings = dict(n_steps=256, batch_size=2048, n_epochs=4, verbose=0, seed=0, device="cpu")
    out: dict[str, float] = {}
    envs = {
        "sb3_batched_adapter": lambda: make_vec_env(32, attacker="dr"),
        "sb3_dummy_vec_32_single": lambda: sb3_make_vec_env(
            "patrolrl/Patrol-v0", n_envs=32, env_kwargs={"attacker": "dr"}
        ),
    }
    models = {}
    for name, make in envs.items():
        models[name] = PPO("MlpPolicy", make(), **settings)
        models[name].learn(32 * 256)  # warm up: one rollout and update
    for _ in range(rounds):  # interleaved, best of the rounds
        for name, model in models.items():
            start = time.perf_counter()
            model.learn(total, reset_num_timesteps=False)
            out[name] = max(out.get(name, 0.0), total / (time.perf_counter() - start))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000, help="single-env steps per figure")
    ap.add_argument("--vector-steps", type=int, default=200, help="batched steps of 1024 games")
    ap.add_argument("--sb3", action="store_true", help="also time SB3 PPO on both adapters")
    ap.add_argument("--sb3-steps", type=int, default=65536)
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (best of)")
    ap.add_argument("--json", action="store_true", help="print JSON only")
    args = ap.parse_args()
    measures = {
        "minimal_numpy_step": lambda: minimal_numpy_step_rate(args.steps),
        "single_numpy": lambda: single_env_rate(args.steps, "numpy"),
        "single_jax": lambda: single_env_rate(max(args.steps // 5, 1000), "jax"),
        "team4_numpy": lambda: single_env_rate(args.steps, "numpy", 4),
        "team4_jax": lambda: single_env_rate(max(args.steps // 5, 1000), "jax", 4),
        "vector_1024": lambda: vector_env_rate(1024, args.vector_steps),
    }
    all_rates: dict[str, list[float]] = {name: [] for name in measures}
    for _ in range(args.rounds):
        for name, measure in measures.items():
            all_rates[name].append(measure())
    rates = {name: max(r) for name, r in all_rates.items()}
    if args.sb3:
        rates.update(sb3_rates(args.sb3_steps, max(2, args.rounds // 2)))
    ratios = {
        "single_numpy / minimal_numpy_step": rates["single_numpy"] / rates["minimal_numpy_step"],
        "single_numpy / single_jax": rates["single_numpy"] / rates["single_jax"],
        "team4_numpy / team4_jax": rates["team4_numpy"] / rates["team4_jax"],
        "vector_1024 / single_numpy": rates["vector_1024"] / rates["single_numpy"],
    }
    if args.sb3:
        ratios["sb3: batched adapter / 32 single envs"] = (
            rates["sb3_batched_adapter"] / rates["sb3_dummy_vec_32_single"]
        )
    result = {
        "benchmark": "gym_envs",
        "steps_per_second": rates,
        "steps_per_second_all_rounds": all_rates,
        "ratios": ratios,
        "commit": git_commit(),
        "machine": machine_info(),
    }
    if not args.json:
        for name, rate in rates.items():
            print(f"{name:28s} {rate:12,.0f} steps/s")
        for name, r in ratios.items():
            print(f"{name:40s} {r:8.2f}x")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
