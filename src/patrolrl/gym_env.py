"""The Gymnasium interface: ``gymnasium.make("patrolrl/Patrol-v0", ...)``.

A single game wrapped as a :class:`gymnasium.Env`. By default (``backend="numpy"``) it steps
the plain-numpy engine (:mod:`patrolrl.game.numpy_engine`, and for a team
:mod:`patrolrl.game.numpy_team`), with no JAX call per step; that
is what single-env users (SB3 with a ``DummyVecEnv``, say) want. ``backend="jax"`` steps the
JAX engine instead: one jitted call and one device-to-host transfer per step. Both play the
same game; the belief block and the graph layout need the JAX engine, which ``backend="auto"``
then picks. For
many games at once, ``gymnasium.make_vec("patrolrl/Patrol-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` steps all of them in one jitted call
(:mod:`patrolrl.vector_env`).
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.game.env import AttackerSpec, make_params, observation, reset, step
from patrolrl.game.numpy_engine import NumpyGame
from patrolrl.game.numpy_team import NumpyTeam
from patrolrl.game.types import ObsConfig
from patrolrl.instances import Instance, generate_instance, load_instance

_NUM_SCALARS = 8


@jax.jit
def _reset_fn(key: jax.Array, params):
    key, sub = jax.random.split(key)
    obs, state = reset(sub, params)
    return key, state, obs


@jax.jit
def _place_fn(state, start: jax.Array, params):
    """The state at reset with the patroller put on ``start`` (its history filled with it)."""
    state = state.replace(pos=start, history=jnp.full_like(state.history, start))
    return state, observation(state, params)


@jax.jit
def _step_fn(key: jax.Array, state, action: jax.Array, params):
    key, sub = jax.random.split(key)
    obs, state, reward, term, trunc, info = step(sub, state, action, params)
    # One packed vector, so that a step costs one device-to-host transfer.
    scalars = jnp.stack(
        [
            reward,
            term,
            trunc,
            info["captured"],
            info["attack_succeeded"],
            state.captures,
            state.n,
            state.attacker,
        ]
    )
    return key, state, jnp.concatenate([obs, scalars.astype(jnp.float32)])


def env_instance(
    instance: Instance | str | os.PathLike[str] | None, instance_seed: int, deadlines: str
) -> Instance:
    """The instance an env is made with: by default the generated 10-vertex one of seed 0."""
    if instance is None:
        return generate_instance(10, 0)
    return load_instance(instance, seed=instance_seed, deadlines=deadlines)  # type: ignore[arg-type]


def env_obs_config(obs: ObsConfig | dict[str, Any] | None) -> ObsConfig:
    """An :class:`ObsConfig` from the ``obs`` keyword (a config, a dict of its fields, None);
    an oracle observation (the attacker's model) is refused: it is for ablations only; so is
    the critic's block (the game's hidden state), which only a trainer's critic reads."""
    cfg = ObsConfig(**obs) if isinstance(obs, dict) else (obs or ObsConfig())
    if cfg.oracle_model != "none":
        raise PatrolError("obs: oracle_model shows the attacker's model; ablations only")
    if cfg.critic_state:
        raise PatrolError("obs: critic_state shows the game's hidden state, to a trainer's critic")
    return cfg


class PatrolEnv(gym.Env):
    """One patrolling game.

    Args:
        instance: an :class:`Instance`, a path (``.json`` or ``.graph``), or a bundled map
            name; by default the generated 10-vertex instance of seed 0.
        attacker: a model name (``MIA`` ... ``PA``), ``"dr"`` for domain randomization over
            all models, a list of names, or a ``{name: weight}`` mapping.
        instance_seed: seed for the attributes of a ``.graph`` map.
        deadlines: a map's deadline set, ``"scaled"`` by ``m / 27.3`` (the default) or
            ``"absolute"`` (SPEC section 1); JSON instances keep their own.
        obs: the observation layout (:class:`ObsConfig` or a dict of its fields).
        render_mode: ``None`` or ``"rgb_array"``.
        backend: ``"numpy"`` (the default), ``"jax"``, or ``"auto"`` (numpy unless the
            observation has the belief block or the graph layout, or the attacker is the
            family under its prior).
        patrollers: N, a team (SPEC section 7; default 1). The agent then acts for every
            patroller in turn: each step is the decision of the patroller the game picks
            (``info["decider"]``), observed from its place (:mod:`patrolrl.game.team`); the
            reward is the team's.
        ``reset(options={"start": v})`` puts the patroller on vertex ``v``.
        Other keywords (``capture_reward``, ``failure_penalty``, ``horizon``, ``stay_scale``,
        ``pass_through``) are the game options of :func:`patrolrl.game.make_params`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        instance: Instance | str | os.PathLike[str] | None = None,
        attacker: AttackerSpec = "dr",
        *,
        instance_seed: int = 0,
        deadlines: str = "scaled",
        obs: ObsConfig | dict[str, Any] | None = None,
        render_mode: str | None = None,
        capture_reward: float = 5.0,
        failure_penalty: float = 0.0,
        horizon: int = 1000,
        stay_scale: float = 2.0,
        pass_through: bool = False,
        backend: str = "numpy",
        patrollers: int = 1,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if backend not in ("numpy", "jax", "auto"):
            raise ValueError(f"backend must be 'numpy', 'jax' or 'auto', got {backend!r}")
        self.render_mode = render_mode
        self.instance = env_instance(instance, instance_seed, deadlines)
        obs_cfg = env_obs_config(obs)
        self.params = make_params(
            self.instance,
            attacker,
            capture_reward=capture_reward,
            failure_penalty=failure_penalty,
            horizon=horizon,
            stay_scale=stay_scale,
            obs=obs_cfg,
            pass_through=pass_through,
            patrollers=patrollers,
        )
        k = self.instance.num_vertices
        self.observation_space = gym.spaces.Box(
            low=0.0, high=np.inf, shape=(self.params.observation_size,), dtype=np.float32
        )
        self.action_space = gym.spaces.Discrete(k)
        self._key: jax.Array | None = None
        self._state = None
        self._names = list(self.params.models.names)
        if backend == "auto":
            numpy_plays = not obs_cfg.belief and obs_cfg.layout == "flat"
            backend = "numpy" if numpy_plays and not self.params.models.draws_members else "jax"
        self.backend = backend
        self._game: NumpyGame | None = None
        if backend == "numpy":
            self._game = (NumpyTeam if patrollers > 1 else NumpyGame)(self.params)
        self._started = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        start = (options or {}).get("start")
        if start is not None and self.params.patrollers > 1:
            raise ValueError("options['start'] places one patroller; a team's are drawn")
        if start is not None and not 0 <= int(start) < self.instance.num_vertices:
            raise ValueError(
                f"options['start'] must be a vertex 0..{self.instance.num_vertices - 1}"
            )
        if self._game is not None:
            g = self._game
            # the same draws as the JAX reset's (and a team's other start vertices)
            obs = g.reset(*self.np_random.random(2 + self.params.patrollers).tolist())
            if start is not None:
                obs = g.place(int(start))
            self._started = True
            return obs, {"attacker": self._names[g.attacker]}
        if seed is not None or self._key is None:
            self._key = jax.random.key(int(self.np_random.integers(2**31 - 1)))
        self._key, self._state, obs = _reset_fn(self._key, self.params)
        if start is not None:
            self._state, obs = _place_fn(self._state, np.int32(start), self.params)
        obs, attacker = jax.device_get((obs, self._state.attacker))
        return np.asarray(obs), {"attacker": self._names[int(attacker)]}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._game is not None:
            if not self._started:
                raise RuntimeError("call reset() before step()")
            g = self._game
            u = self.np_random.random(4).tolist()
            reward, term, trunc, captured, failed = g.step(int(action), *u)
            info = {
                "captured": captured,
                "attack_succeeded": failed,
                "captures": g.captures,
                "length": g.n,
                "attacker": self._names[g.attacker],
            }
            if isinstance(g, NumpyTeam):  # who decides next
                info["decider"] = g.decider
            return g.observation(), reward, term, trunc, info
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        self._key, self._state, out = _step_fn(
            self._key, self._state, np.int32(action), self.params
        )
        packed = np.asarray(out)
        obs, (reward, term, trunc, captured, failed, captures, n, attacker) = (
            packed[:-_NUM_SCALARS],
            packed[-_NUM_SCALARS:],
        )
        info = {
            "captured": bool(captured),
            "attack_succeeded": bool(failed),
            "captures": int(captures),
            "length": int(n),
            "attacker": self._names[int(attacker)],
        }
        if self.params.patrollers > 1:  # who decides next
            info["decider"] = int(self._state.decider)
        return obs, float(reward), bool(term), bool(trunc), info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from patrolrl.game.viewer import render_state

        if self._game is not None:
            if not self._started:
                return None
            s: Any = self._game
            history = np.asarray(s.history)
        elif self._state is not None:
            s = jax.device_get(self._state)
            history = np.asarray(s.history)
        else:
            return None
        return render_state(
            self.instance,
            pos=int(s.pos),
            history=history,
            idleness=np.asarray(s.t - s.last)[: self.instance.num_vertices],
            target=int(s.target),
            end=float(s.end),
            t=float(s.t),
            captures=int(s.captures),
            attacker=self._names[int(s.attacker)],
        )
