"""Recording whole games for replay: everything the engine knows at each transition.

:func:`record_games` plays ``games`` games of a patroller against an attacker setting in one
jitted program and returns a JSON-ready recording (``patrolrl-replay/1``): the instance as
drawn, and per game the model it faced and, per transition, the time, the patroller's vertex
(its move; a team's: the vertex of the latest arrival, and under ``team`` each patroller's
vertex, destination, departure and arrival times), the idleness of every vertex, the attack
under way (target and end: hidden from the patroller, shown to the viewer), captures,
whether the attack succeeded, and the reward.
Entry 0 of every per-transition list is the state at reset. The HTML player, GIF and MP4
(:mod:`patrolrl.game.replay`, :mod:`patrolrl.game.animation`) read this recording.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.game.env import reset, step
from patrolrl.game.types import EnvParams
from patrolrl.game.viewer import layout
from patrolrl.instances import Instance
from patrolrl.patrollers.base import Patroller

FORMAT = "patrolrl-replay/1"


TEAM_FIELDS = ("positions", "dest", "depart", "arrive")  # a team's per-patroller state


def _play(patroller: Patroller, games: int, horizon: int):
    v_reset = jax.vmap(reset, in_axes=(0, None))
    v_act = jax.vmap(patroller, in_axes=(0, 0, 0, None))
    v_step = jax.vmap(step, in_axes=(0, 0, 0, None))

    @jax.jit
    def run(key: jax.Array, params: EnvParams):
        key, k_reset = jax.random.split(key)
        obs, state = v_reset(jax.random.split(k_reset, games), params)

        def snap(s, reward, captured, failed):
            team = {f: getattr(s, f) for f in TEAM_FIELDS if getattr(s, f, None) is not None}
            return team | {
                "t": s.t,
                "pos": s.pos,
                "idle": s.t[:, None] - s.last,
                "target": s.target,
                "end": s.end,
                "captures": s.captures,
                "captured": captured,
                "failed": failed,
                "reward": reward,
            }

        zeros = jnp.zeros(games, bool)
        first = snap(state, jnp.zeros(games), zeros, zeros)

        def one(carry, _):
            key, obs, state, done = carry
            key, k_act, k_step = jax.random.split(key, 3)
            action = v_act(jax.random.split(k_act, games), obs, state, params)
            obs2, state2, reward, term, trunc, info = v_step(
                jax.random.split(k_step, games), state, action, params
            )
            # Finished games stay as they ended.
            keep = jax.tree.map(
                lambda new, old: jnp.where(done.reshape((-1,) + (1,) * (new.ndim - 1)), old, new),
                (obs2, state2),
                (obs, state),
            )
            out = snap(keep[1], reward, info["captured"], info["attack_succeeded"])
            out["alive"] = ~done
            return (key, keep[0], keep[1], done | term | trunc), out

        _, steps = jax.lax.scan(one, (key, obs, state, zeros), None, length=horizon)
        return first, steps, state.attacker

    return run


def record_games(
    patroller: Patroller,
    params: EnvParams,
    instance: Instance,
    games: int = 1,
    seed: int = 0,
    patroller_name: str = "patroller",
    attacker: str = "dr",
) -> dict[str, Any]:
    """Play and record ``games`` games (see the module docstring for the format)."""
    if games < 1:
        raise ValueError("games must be >= 1")
    k = instance.num_vertices
    horizon = int(params.horizon) + params.patrollers - 1  # a team's choices at t = 0 too
    first, steps, models = jax.device_get(
        _play(patroller, games, horizon)(jax.random.key(seed), params)
    )
    names = params.models.names
    pos_xy = layout(instance)
    recorded = []
    for g in range(games):
        n = int(np.sum(steps["alive"][:, g]))

        def series(key: str, g: int = g, n: int = n) -> np.ndarray:
            return np.concatenate([first[key][g : g + 1], steps[key][:n, g]])

        target = series("target")
        end = series("end")
        failed = series("failed").astype(bool)
        team = {}
        if params.patrollers > 1:  # each patroller's vertex, destination and times
            team = {
                "team": {
                    "positions": [[int(x) for x in r] for r in series("positions")],
                    "dest": [[int(x) for x in r] for r in series("dest")],
                    "depart": [[round(float(x), 4) for x in r] for r in series("depart")],
                    "arrive": [[round(float(x), 4) for x in r] for r in series("arrive")],
                }
            }
        recorded.append(
            {
                "attacker": names[int(models[g])],
                "length": n,
                "outcome": "attack succeeded" if failed.any() else "truncated",
                "captures": int(series("captures")[-1]),
                "t": [round(float(x), 4) for x in series("t")],
                "pos": [int(x) for x in series("pos")],
                "idleness": [[round(float(x), 3) for x in row[:k]] for row in series("idle")],
                "target": [int(x) for x in target],
                "end": [
                    round(float(e), 4) if tg >= 0 else None
                    for tg, e in zip(target, end, strict=True)
                ],
                "captured": [bool(x) for x in series("captured")],
                "failed": [bool(x) for x in failed],
                "reward": [round(float(x), 4) for x in series("reward")],
                **team,
            }
        )
    return {
        "format": FORMAT,
        "patroller": patroller_name,
        "attacker": attacker,
        "seed": seed,
        "instance": {
            "name": instance.name,
            "vertices": k,
            "coords": [[float(pos_xy[i][0]), float(pos_xy[i][1])] for i in range(k)],
            "edges": [[int(i), int(j), float(w)] for i, j, w in instance.edges.tolist()],
            "values": [float(v) for v in instance.values],
            "attack_times": [float(v) for v in instance.attack_times],
            "mean_distance": instance.mean_distance,
        },
        "games": recorded,
    }
