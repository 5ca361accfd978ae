"""What the belief block costs the JAX game: env steps per second of N games of a 10-vertex
instance under DR over the six, played by MI-P (its move made to read the observation) with
auto-reset, with no belief, today's belief over the known models, and the particle belief at
several bank sizes, with and without the pair hypotheses (every intruder of fixed
priorities), all in one run and timed in turns (a round times each setting once), so that
the ratios compare like with like.

With ``--reset-share`` each belief setting is also timed with every reset's belief built as
zeros of its shapes (auto-reset builds a fresh game's belief at every step, for every game,
and keeps it only where a game ended): what that build costs the step. Those streams play
wrong games (their filters start from zeros) and are timed only. ``--pairs`` with no sizes
times no pair hypotheses.

    python benchmarks/belief_cost.py [--envs 1024] [--steps 300] [--particles 16 64]
        [--pairs 32] [--reset-share] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time

import jax

import patrolrl.game.env as game_env
from patrolrl.experiments.rollout import make_stream
from patrolrl.game import make_params
from patrolrl.game.types import ObsConfig
from patrolrl.instances import generate_instance
from patrolrl.patrollers import max_idleness_patroller
from patrolrl.provenance import git_commit, machine_info


def _reading(patroller):
    """MI-P's move, made to depend on the whole observation (else XLA drops the unused
    belief from the loop and every setting times the same)."""

    def act(key, obs, state, params):
        move = patroller(key, obs, state, params)
        return jax.numpy.where(jax.numpy.sum(obs) == -1.2345, 0, move)

    return act


def compiled(obs: ObsConfig, vertices: int, envs: int, steps: int):
    """The stream of ``envs x steps`` transitions under ``obs``, compiled and run once."""
    params = make_params(generate_instance(vertices, 0), "dr", obs=obs)
    run = make_stream(_reading(max_idleness_patroller), params, envs, steps)
    jax.block_until_ready(run(jax.random.key(0)))
    return run


@contextlib.contextmanager
def reset_belief_as_zeros():
    """While tracing: the reset's belief built as zeros of its shapes (XLA drops the build)."""
    build = game_env.init_belief
    game_env.init_belief = lambda params, view: jax.tree.map(
        jax.numpy.zeros_like, build(params, view)
    )
    try:
        yield
    finally:
        game_env.init_belief = build


def best_in_turns(runs: dict, envs: int, steps: int, rounds: int) -> dict[str, float]:
    """Each compiled stream's best steps per second over ``rounds`` rounds, each round timing
    every stream once in turn, so that a drift in the machine's speed meets every one alike."""
    best = dict.fromkeys(runs, 0.0)
    for r in range(rounds):
        for name, run in runs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(run(jax.random.key(r + 1)))
            best[name] = max(best[name], envs * steps / (time.perf_counter() - t0))
    return best


def rates_of(
    settings: dict[str, ObsConfig],
    vertices: int,
    envs: int,
    steps: int,
    repeats: int,
    reset_share: bool = False,
):
    """Each setting's best steps per second (:func:`best_in_turns`); with ``reset_share``,
    also each belief setting's with the reset's belief as zeros, under ``NAME, no reset
    build``."""
    runs = {name: compiled(obs, vertices, envs, steps) for name, obs in settings.items()}
    if reset_share:
        with reset_belief_as_zeros():
            for name, obs in settings.items():
                if obs.belief:
                    runs[f"{name}, no reset build"] = compiled(obs, vertices, envs, steps)
    return best_in_turns(runs, envs, steps, repeats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", type=int, default=1024, help="games stepped at once")
    ap.add_argument("--steps", type=int, default=300, help="transitions per game per repeat")
    ap.add_argument("--vertices", type=int, default=10)
    ap.add_argument("--particles", type=int, nargs="+", default=[16, 64])
    ap.add_argument(
        "--pairs", type=int, nargs="*", default=[32], help="bank sizes also timed with pairs"
    )
    ap.add_argument("--repeats", type=int, default=5, help="timed rounds after compilation")
    ap.add_argument(
        "--reset-share",
        action="store_true",
        help="also time each belief setting with the reset's belief built as zeros",
    )
    ap.add_argument("--json", action="store_true", help="print JSON only")
    args = ap.parse_args()

    settings = {"no belief": ObsConfig(), "models": ObsConfig(belief=True)}
    for n in args.particles:
        settings[f"particles={n}"] = ObsConfig(belief=True, belief_mode="particles", particles=n)
    for n in args.pairs:
        settings[f"particles={n}+pairs"] = ObsConfig(
            belief=True, belief_mode="particles", particles=n, pair_hypotheses=True
        )
    rates = rates_of(settings, args.vertices, args.envs, args.steps, args.repeats, args.reset_share)
    result = {
        "benchmark": "belief_cost",
        "envs": args.envs,
        "steps_per_env": args.steps,
        "vertices": args.vertices,
        "attacker": "dr (six models, uniform)",
        "patroller": "MI-P",
        "steps_per_second": rates,
        "ratio_to_models_belief": {k: v / rates["models"] for k, v in rates.items()},
        # the share of a setting's step spent building the reset's belief
        "reset_share": {
            k: 1 - rates[k] / rates[f"{k}, no reset build"]
            for k in settings
            if f"{k}, no reset build" in rates
        },
        "commit": git_commit(),
        "machine": machine_info(),
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for name, r in rates.items():
            print(f"{name:>14}: {r:12,.0f} steps/s  ({r / rates['models']:.2f}x the models belief)")
        for name, share in result["reset_share"].items():
            print(f"{name:>14}: {share:.0%} of the step builds the reset's belief")


if __name__ == "__main__":
    main()
