"""Env steps per second of whole PPO trainings (rollout plus update) with the paper's networks
(actor and critic MLPs of 200 and 100 units) on a 10-vertex instance under domain randomization.

It measures, in one run on one machine:
- patrolrl at its defaults;
- patrolrl and Stable-Baselines3 PPO at matched settings: 32 games x 256 steps per update,
  minibatch 2048, 4 epochs; SB3 plays the same game through the Gymnasium registration;
- Stable-Baselines3 at its own defaults (1 game, 2048 steps, minibatch 64, 10 epochs).
patrolrl is reported with and without its compilation time.

    python benchmarks/train_throughput.py [--steps 1000000] [--sb3-steps 65536] [--json]

SB3 needs the ``bench`` extra: ``pip install -e ".[bench]"``.
"""

from __future__ import annotations

import argparse
import json
import time

import jax

from patrolrl.instances import generate_instance
from patrolrl.provenance import git_commit, machine_info
from patrolrl.training.config import TrainConfig
from patrolrl.training.ppo import DRSetting, env_params_for, make_learner

MATCHED = dict(num_envs=32, num_steps=256, num_minibatches=4, update_epochs=4)  # minibatch 2048


def time_ours(config: TrainConfig, instance) -> dict:
    params = env_params_for(config, instance)
    dr = DRSetting.from_config(config)
    init, update = make_learner(config, params)
    init, update = jax.jit(init), jax.jit(update)
    t0 = time.perf_counter()
    learner = init(jax.random.key(config.seed), dr)
    learner, m = update(learner, dr)
    jax.block_until_ready(m)
    t_first = time.perf_counter()
    for _ in range(config.num_updates - 1):
        learner, m = update(learner, dr)
    jax.block_until_ready(m)
    t_end = time.perf_counter()
    steps = config.num_updates * config.batch_size
    return {
        "env_steps": steps,
        "settings": {
            k: getattr(config, k)
            for k in ("num_envs", "num_steps", "num_minibatches", "update_epochs")
        },
        "minibatch_size": config.minibatch_size,
        "seconds_incl_compile": t_end - t0,
        "steps_per_second_incl_compile": steps / (t_end - t0),
        "first_update_seconds_incl_compile": t_first - t0,
        "steps_per_second_excl_compile": (steps - config.batch_size) / max(t_end - t_first, 1e-9),
    }


def time_sb3(steps: int, matched: bool, instance_seed: int = 0) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    import patrolrl  # noqa: F401  (registers the env)
    from patrolrl.instances import generate_instance as gen

    kwargs = {"instance": gen(10, instance_seed), "attacker": "dr"}
    policy_kwargs = {
        "net_arch": {"pi": [200, 100], "vf": [200, 100]},
        "activation_fn": torch.nn.Tanh,
    }
    if matched:
        venv = make_vec_env("patrolrl/Patrol-v0", n_envs=32, seed=0, env_kwargs=kwargs)
        model = PPO(
            "MlpPolicy",
            venv,
            n_steps=256,
            batch_size=2048,
            n_epochs=4,
            seed=0,
            device="cpu",
            policy_kwargs=policy_kwargs,
        )
    else:
        venv = make_vec_env("patrolrl/Patrol-v0", n_envs=1, seed=0, env_kwargs=kwargs)
        model = PPO("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs=policy_kwargs)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    done = model.num_timesteps
    return {
        "env_steps": done,
        "settings": {
            "n_envs": venv.num_envs,
            "n_steps": model.n_steps,
            "batch_size": model.batch_size,
            "n_epochs": model.n_epochs,
        },
        "seconds": wall,
        "steps_per_second": done / wall,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--steps", type=int, default=1_000_000, help="env steps of each patrolrl training"
    )
    ap.add_argument("--sb3-steps", type=int, default=65536, help="env steps of each SB3 training")
    ap.add_argument("--no-sb3", action="store_true", help="skip Stable-Baselines3")
    ap.add_argument("--json", action="store_true", help="print JSON only")
    args = ap.parse_args()

    inst = generate_instance(10, 0)
    result: dict = {
        "benchmark": "train_throughput",
        "instance": inst.name,
        "attacker": "dr",
        "network": "actor and critic MLPs (200, 100), tanh",
    }
    result["ours_default"] = time_ours(TrainConfig(attacker="dr", total_steps=args.steps), inst)
    result["ours_matched"] = time_ours(
        TrainConfig(attacker="dr", total_steps=args.steps, **MATCHED), inst
    )
    if not args.no_sb3:
        try:
            result["sb3_matched"] = time_sb3(args.sb3_steps, matched=True)
            result["sb3_default"] = time_sb3(args.sb3_steps // 4, matched=False)
        except ImportError as exc:
            result["sb3_error"] = (
                f"Stable-Baselines3 not installed ({exc}); pip install -e '.[bench]'"
            )
    if "sb3_matched" in result:
        ours = result["ours_matched"]["steps_per_second_excl_compile"]
        result["ratio_matched_ours_over_sb3"] = ours / result["sb3_matched"]["steps_per_second"]
        result["ratio_matched_ours_incl_compile_over_sb3"] = (
            result["ours_matched"]["steps_per_second_incl_compile"]
            / result["sb3_matched"]["steps_per_second"]
        )
        result["ratio_ours_default_over_sb3_default"] = (
            result["ours_default"]["steps_per_second_excl_compile"]
            / result["sb3_default"]["steps_per_second"]
        )
    result["commit"] = git_commit()
    result["machine"] = machine_info()
    if not args.json:
        for key in ("ours_default", "ours_matched"):
            r = result[key]
            print(
                f"{key:14s} {r['steps_per_second_excl_compile']:9.0f} steps/s "
                f"({r['steps_per_second_incl_compile']:.0f} with compilation)"
            )
        for key in ("sb3_matched", "sb3_default"):
            if key in result:
                print(f"{key:14s} {result[key]['steps_per_second']:9.0f} steps/s")
        if "ratio_matched_ours_over_sb3" in result:
            print(
                f"matched settings: patrolrl / SB3 = {result['ratio_matched_ours_over_sb3']:.1f}x"
            )
    print(json.dumps(result, indent=None if not args.json else 1))


if __name__ == "__main__":
    main()
