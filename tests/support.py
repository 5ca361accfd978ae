"""The tests' game kit: tiny hand-made instances, compiled game functions that every test
shares, the bundled traces, and a helper that plays a scripted game (``from support import
line, Game``). It lives apart from ``conftest.py`` so that xdist's controller, which runs no
test, does not import JAX."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp

from patrolrl.game import ResetDraws, StepDraws, make_params, reset_from_draws, transition
from patrolrl.game.belief import belief_posterior
from patrolrl.game.env import observation, reset, step
from patrolrl.instances import make_instance

# For the few tests whose running time, not their compile, dominates: the machine code
# optimized as users get it (``jax.jit(f).lower(...).compile(OPTIMIZED)``).
OPTIMIZED = {"xla_backend_optimization_level": 3}

# One compiled transition, reset and observation serve every test (params are an argument,
# not a constant, so games that differ only in their data share the program).
jit_transition = jax.jit(transition)
jit_reset_from_draws = jax.jit(reset_from_draws)
jit_observation = jax.jit(observation)
jit_reset, jit_step = jax.jit(reset), jax.jit(step)
jit_resets = jax.jit(jax.vmap(reset, in_axes=(0, None)))  # a batch of games, one params
jit_posterior = jax.jit(belief_posterior)

# Exact games and reference maps, kept with the tests so that a fresh clone runs all of them.
SHARED = Path(__file__).resolve().parent / "data"
TRACES = sorted((SHARED / "traces").glob("*.json"))
assert TRACES, f"no traces in {SHARED / 'traces'}"


def line(
    weights=(10.0,),
    values=(1.0, 2.0),
    attack_times=(15.0, 15.0),
    deadlines=(5.0,),
    subset=(1,),
    preference=(0.5, 0.5),
):
    """A path graph 0 - 1 - ... with the given edge weights."""
    edges = [[i, i + 1, w] for i, w in enumerate(weights)]
    return _hand_made(edges, "line", values, attack_times, deadlines, subset, preference)


def triangle(
    w=10.0,
    values=(1.0, 1.0, 1.0),
    attack_times=(30.0, 30.0, 30.0),
    deadlines=(5.0,),
    subset=(2,),
    preference=(0.2, 0.3, 0.5),
):
    """The triangle 0 - 1 - 2 - 0 with every edge of weight ``w``."""
    edges = [[0, 1, w], [1, 2, w], [0, 2, w]]
    return _hand_made(edges, "tri", values, attack_times, deadlines, subset, preference)


def _hand_made(edges, name, values, attack_times, deadlines, subset, preference):
    return make_instance(
        edges=edges,
        values=values,
        attack_times=attack_times,
        deadlines=deadlines,
        subset=subset,
        preference=preference,
        name=name,
    )


class Game:
    """A scripted game on the JAX engine with explicit draws."""

    def __init__(self, inst, attacker, start=0, horizon=1000, **kw):
        self.params = make_params(inst, attacker, horizon=horizon, **kw)
        k = inst.num_vertices
        u_pos = (start + 0.5) / k
        self.state = jit_reset_from_draws(
            ResetDraws(jnp.float32(u_pos), jnp.float32(0.0), jnp.float32(0.0)), self.params
        )
        assert int(self.state.pos) == start

    def move(self, action, neighbour=0.0, stay=0.5, deadline=0.0, target=0.0):
        draws = StepDraws(*(jnp.float32(x) for x in (neighbour, stay, deadline, target)))
        self.state, reward, term, trunc, info = jit_transition(
            self.state, action, draws, self.params
        )
        return float(reward), bool(term), bool(trunc), info

    @property
    def t(self):
        return float(self.state.t)

    @property
    def target(self):
        return int(self.state.target)

    @property
    def end(self):
        return float(self.state.end)
