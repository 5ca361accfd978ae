"""What a trained patroller's belief knows after the first capture: it plays games against
one attacker on a generated instance, and prints (JSON) the mean over games of the belief's
posterior over its hypotheses at the step of each game's first capture, with how many games
had one. A posterior spread over several models means one capture does not identify the
attacker (results/robustness_regret/README.md).

    python scripts/first_capture_posterior.py RUN --instance-seed 103 --attacker SIA \
        [--vertices 10] [--games 1000] [--seed 0] [--max-steps 400]
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.game import make_params
from patrolrl.game.belief import model_posterior
from patrolrl.game.env import reset, step
from patrolrl.instances import generate_instance
from patrolrl.patrollers import get_patroller
from patrolrl.patrollers.base import as_apply


def first_capture_posterior(
    run: str, instance_seed: int, attacker: str, vertices: int, games: int, seed: int, steps: int
) -> dict:
    spec = get_patroller(run)
    params = make_params(generate_instance(vertices, instance_seed), attacker, obs=spec.obs)
    if not params.obs.belief or params.obs.belief_mode != "models":
        raise SystemExit(f"{run}: not a run with the models belief")
    apply, policy = as_apply(spec, params)
    posterior = jax.vmap(lambda b: model_posterior(b, params))
    act = jax.vmap(apply, in_axes=(None, 0, 0, 0, None))
    move = jax.vmap(step, in_axes=(0, 0, 0, None))

    @jax.jit
    def advance(key, obs, state, done, post):
        k_act, k_step = jax.random.split(key)
        action = act(policy, jax.random.split(k_act, games), obs, state, params)
        obs, new, _, term, trunc, _ = move(jax.random.split(k_step, games), state, action, params)
        first = ~done & (new.captures > 0) & (state.captures == 0)
        post = jnp.where(first[:, None], posterior(new.belief), post)
        return obs, new, done | first | term | trunc, post

    keys = jax.random.split(jax.random.key(seed), games)
    obs, state = jax.vmap(reset, in_axes=(0, None))(keys, params)
    post = jnp.full(posterior(state.belief).shape, jnp.nan)
    done = jnp.zeros(games, bool)
    key = jax.random.key(seed + 1)
    for _ in range(steps):
        key, k = jax.random.split(key)
        obs, state, done, post = advance(k, obs, state, done, post)
        if bool(done.all()):
            break
    post = np.asarray(post)
    caught = ~np.isnan(post[:, 0])
    names = list(params.known.names)
    mean = post[caught].mean(axis=0) if caught.any() else np.full(len(names), np.nan)
    after = {n: round(float(x), 4) for n, x in zip(names, mean, strict=True)}
    return {
        "run": run,
        "instance_seed": instance_seed,
        "attacker": attacker,
        "games": games,
        "games_with_a_capture": int(caught.sum()),
        "posterior_after_first_capture": after,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run")
    ap.add_argument("--instance-seed", type=int, required=True)
    ap.add_argument("--attacker", required=True)
    ap.add_argument("--vertices", type=int, default=10)
    ap.add_argument("--games", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=400)
    a = ap.parse_args()
    out = first_capture_posterior(
        a.run, a.instance_seed, a.attacker, a.vertices, a.games, a.seed, a.max_steps
    )
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
