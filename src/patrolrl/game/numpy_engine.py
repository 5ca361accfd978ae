"""One game in plain numpy: the SPEC's rules with no JAX call per step, for single-env users.

:class:`NumpyGame` plays exactly the game of :mod:`patrolrl.game.env`, from the same
:class:`~patrolrl.game.types.EnvParams` and with the same uniform draws mapped to choices by
the same rules (``floor(u * count)``, inverse CDF), so the two agree transition by
transition when given the same draws (tested in float64), and in distribution otherwise.
The Gymnasium env uses it by default; it is what an SB3 user with one env steps.

The six models have numpy versions here, and a member of the scoring family at one of their
points (:data:`~patrolrl.game.family.SIX`) plays with its model's, so that it plays the same
game, draw for draw (SPEC section 3), in this engine's float64 too. A model registered later
(a JAX function), or any other member, is called as it is, on numpy inputs (in JAX's
float32): correct, only slower.
The belief block, the graph layout and the family under its prior (a member drawn per game)
need the JAX engine.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.game.attackers import AttackerView
from patrolrl.game.family import PREFIX, SIX, parse_member
from patrolrl.game.types import EnvParams


def _argmax_allowed(scores: np.ndarray, allowed: np.ndarray) -> int | None:
    if not allowed.any():
        return None
    return int(np.argmax(np.where(allowed, scores, -np.inf)))


def _pick_mia(g: NumpyGame, allowed: np.ndarray, u: float) -> int | None:
    return _argmax_allowed(g.t - g.last, allowed)


def _pick_aia(g: NumpyGame, allowed: np.ndarray, u: float) -> int | None:
    return _argmax_allowed(g.avg, allowed)


def _pick_misa(g: NumpyGame, allowed: np.ndarray, u: float) -> int | None:
    return _argmax_allowed(g.t - g.last, allowed & g.subset_mask)


def _pick_sia(g: NumpyGame, allowed: np.ndarray, u: float) -> int | None:
    return _argmax_allowed((g.t - g.last) * g.values, allowed)


def _pick_mva(g: NumpyGame, allowed: np.ndarray, u: float) -> int | None:
    return g.best_value if allowed[g.best_value] else None  # waits while it is occupied


def _pick_pa(g: NumpyGame, allowed: np.ndarray, u: float) -> int | None:
    target = _inverse_cdf(u, g.pref_cdf, g.pref_last)
    return target if allowed[target] else None


PICKERS: dict[str, Callable[[NumpyGame, np.ndarray, float], int | None]] = {
    "MIA": _pick_mia,
    "AIA": _pick_aia,
    "MISA": _pick_misa,
    "SIA": _pick_sia,
    "MVA": _pick_mva,
    "PA": _pick_pa,
}


def numpy_picker(name: str) -> Callable[[NumpyGame, np.ndarray, float], int | None] | None:
    """The numpy version of model ``name``: one of the six, or a family member at one of their
    points (a member's name is checked when its game is made); None for any other."""
    if name in PICKERS:
        return PICKERS[name]
    if name.lower().startswith(PREFIX):
        theta = parse_member(name)
        return next((PICKERS[m] for m, point in SIX.items() if theta == point), None)
    return None


def _index(u: float, count: int) -> int:
    """``floor(u * count)``, clipped to ``count - 1``."""
    return min(int(u * count), count - 1)


def _inverse_cdf(u: float, cdf: np.ndarray, last_positive: int) -> int:
    """The smallest i with ``cdf[i] > u * cdf[-1]``, never past the last positive entry."""
    return min(int(np.searchsorted(cdf, u * cdf[-1], side="right")), last_positive)


class NumpyGame:
    """One game on numpy arrays (SPEC section 2), with the observation of SPEC section 4."""

    def __init__(self, params: EnvParams) -> None:
        if params.obs.belief:
            raise PatrolError("the belief block needs the JAX engine (backend='jax')")
        if params.obs.layout != "flat" or params.obs.critic_state:
            what = "the critic's block" if params.obs.critic_state else "the graph layout"
            raise PatrolError(f"{what} needs the JAX engine (backend='jax')")
        p = {k: np.asarray(v) for k, v in vars(params).items() if k not in ("obs", "pass_through")}
        self.obs_cfg = params.obs
        self.pass_through = params.pass_through
        self.dist = p["dist"].astype(np.float64)
        self.weights = p["weights"].astype(np.float64)
        self.values = p["values"].astype(np.float64)
        self.attack_times = p["attack_times"].astype(np.float64)
        self.subset_mask = p["subset_mask"].astype(bool)
        self.vertex_mask = p["vertex_mask"].astype(bool)
        self.deadlines = p["deadlines"][: int(p["num_deadlines"])].astype(np.float64).tolist()
        self.pass_offsets = p["pass_offsets"].astype(np.float64)
        self.capture_reward = float(p["capture_reward"])
        self.failure_penalty = float(p["failure_penalty"])
        self.stay_scale = float(p["stay_scale"])
        self.horizon = int(p["horizon"])
        self.k = self.values.shape[0]
        self.num_real = int(self.vertex_mask.sum())
        self.history_length = params.history_length
        self.neighbours = [np.flatnonzero(self.weights[i] > 0) for i in range(self.k)]
        self.best_value = int(np.argmax(np.where(self.vertex_mask, self.values, -np.inf)))
        pref = np.where(self.vertex_mask, p["preference"].astype(np.float64), 0.0)
        self.pref_cdf = np.cumsum(pref)
        self.pref_last = int(np.flatnonzero(pref > 0)[-1])
        self.set_attacker_weights(p["attacker_weights"])
        models = params.models
        if models.draws_members:
            raise PatrolError(
                "the numpy engine plays named members of the scoring family (score:...), not "
                "attackers drawn per game (the family under its prior, priority): use the JAX "
                "engine (backend='jax')"
            )
        self.pickers = [
            numpy_picker(n) or self._jax_picker(f)
            for n, f in zip(models.names, models.fns, strict=True)
        ]
        self.preference = pref
        self._not_pos = [self.vertex_mask & (np.arange(self.k) != i) for i in range(self.k)]
        self._occupied: np.ndarray | None = None  # a team's occupied vertices (None: pos)
        self.t = 0.0
        cfg = params.obs
        # The paper's state on an unpadded instance: written straight into one buffer.
        self._fast_obs = (
            cfg.include_time
            and cfg.include_history
            and cfg.include_idleness
            and not (cfg.one_hot_history or cfg.last_capture or cfg.mean_idleness)
            and bool(self.vertex_mask.all())
        )
        self._obs_size = params.observation_size

    def set_attacker_weights(self, weights: Any) -> None:
        w = np.asarray(weights, dtype=np.float64)
        self.attacker_cdf = np.cumsum(w)
        self.attacker_last = int(np.flatnonzero(w > 0)[-1])

    def _jax_picker(self, fn: Callable) -> Callable[[NumpyGame, np.ndarray, float], int | None]:
        def pick(g: NumpyGame, allowed: np.ndarray, u: float) -> int | None:
            view = AttackerView(
                np.int32(g.pos),
                g.t - g.last,
                g.avg,
                g.values,
                g.subset_mask,
                g.preference,
                g.vertex_mask,
                np.float32(u),
                attack_times=g.attack_times,
                dist=g.dist[g.pos],
                occupied=g._occupied,
            )
            target, ok = fn(view)
            return int(target) if bool(ok) else None

        return pick

    # ------------------------------------------------------------- reset / step
    def reset(self, u_pos: float, u_deadline: float, u_attacker: float) -> np.ndarray:
        """Start a game from its three uniform draws; the observation."""
        self.start(u_pos, u_deadline, u_attacker)
        return self.observation()

    def start(self, u_pos: float, u_deadline: float, u_attacker: float) -> None:
        """The state at reset, from the reset's three draws."""
        self.pos = _index(u_pos, self.num_real)
        self.t = 0.0
        self.last = np.zeros(self.k)
        self.avg = np.zeros(self.k)
        self.n = 0
        self.deadline = self.deadlines[_index(u_deadline, len(self.deadlines))]
        self.target = -1
        self.end = float("inf")
        self.attacker = _inverse_cdf(u_attacker, self.attacker_cdf, self.attacker_last)
        self.history = np.full(self.history_length, self.pos, dtype=np.int64)
        self.captures = 0
        self.t_cap = 0.0
        self.v_cap = -1

    def place(self, start: int) -> np.ndarray:
        """Put the patroller on ``start`` at reset (its history filled with it)."""
        self.pos = int(start)
        self.history[:] = self.pos
        return self.observation()

    def step(
        self, action: int, u_neighbour: float, u_stay: float, u_deadline: float, u_target: float
    ) -> tuple[float, bool, bool, bool, bool]:
        """One transition: ``(reward, terminated, truncated, captured, failed)``."""
        j, pos = int(action), self.pos
        # 1. Move; then the arrival and what follows it (steps 2-5).
        t = self.t + self.move_time(pos, j, u_neighbour, u_stay)
        return self.arrive(pos, self.t, j, t, u_deadline, u_target, self._not_pos[j])

    def move_time(self, pos: int, j: int, u_neighbour: float, u_stay: float) -> float:
        """How long a move from ``pos`` to ``j`` takes (a stay: out along a drawn edge and
        back)."""
        if j != pos:
            return float(self.dist[pos, j])
        nbrs = self.neighbours[pos]
        u = nbrs[_index(u_neighbour, nbrs.shape[0])]
        return self.stay_scale * u_stay * float(self.weights[pos, u])

    def arrive(
        self,
        origin: int,
        depart: float,
        j: int,
        t: float,
        u_deadline: float,
        u_target: float,
        allowed: np.ndarray,
    ) -> tuple[float, bool, bool, bool, bool]:
        """A patroller that left ``origin`` at ``depart`` reaches ``j`` at ``t``, and SPEC
        section 2's steps 2-5 follow; ``allowed`` are the vertices an attack may start on."""
        self.t = t
        self.n += 1
        last = self.last
        if self.pass_through:
            off = self.pass_offsets[origin, j]
            on_way = off >= 0
            last[on_way] = np.maximum(last[on_way], depart + off[on_way])
        last[j] = t
        self.pos = j
        # 2. Idleness statistics.
        self.avg += (t - last - self.avg) / (self.n + 1)
        # 3. Resolve the attack under way.
        captured = failed = False
        if self.target >= 0:
            if j == self.target and t <= self.end:
                captured = True
                self.captures += 1
                self.t_cap, self.v_cap = t, j
                self.target, self.end = -1, float("inf")
                self.deadline = t + self.deadlines[_index(u_deadline, len(self.deadlines))]
            elif t > self.end:
                failed = True
        # 4. Start an attack.
        if not failed and self.target < 0 and t >= self.deadline:
            picked = self.pickers[self.attacker](self, allowed, u_target)
            if picked is not None:
                self.target, self.end = picked, t + self.attack_times[picked]
        # 5. Truncation.
        truncated = self.n >= self.horizon and not failed
        hist = self.history
        hist[:-1] = hist[1:]
        hist[-1] = j
        reward = (self.capture_reward if captured else 0.0) - (
            self.failure_penalty if failed else 0.0
        )
        return reward, failed, truncated, captured, failed

    # ------------------------------------------------------------- observation
    def observation(self) -> np.ndarray:
        """The patroller's observation vector (SPEC section 4), float32."""
        if self._fast_obs:
            out = np.empty(self._obs_size, dtype=np.float32)
            m = self.history_length
            out[0] = self.t
            out[1 : 1 + m] = self.history
            np.subtract(self.t, self.last, out=out[1 + m :], casting="same_kind")
            return out
        cfg = self.obs_cfg
        parts: list[Any] = []
        if cfg.include_time:
            parts.append((self.t,))
        if cfg.include_history:
            if cfg.one_hot_history:
                hot = np.zeros((self.history_length, self.k))
                hot[np.arange(self.history_length), self.history] = 1.0
                parts.append(hot.ravel())
            else:
                parts.append(self.history)
        if cfg.include_idleness:
            parts.append(np.where(self.vertex_mask, self.t - self.last, 0.0))
        return np.concatenate([*parts, *self.optional_blocks()]).astype(np.float32)

    def optional_blocks(self) -> list[Any]:
        """The layout's blocks after the patroller's state: last capture, mean idleness."""
        cfg = self.obs_cfg
        parts: list[Any] = []
        if cfg.last_capture:
            hot = np.zeros(self.k)
            if self.v_cap >= 0:
                hot[self.v_cap] = 1.0
            parts.append((self.t - self.t_cap, min(self.captures, cfg.capture_cap)))
            parts.append(hot)
        if cfg.mean_idleness:
            parts.append(np.where(self.vertex_mask, self.avg, 0.0))
        return parts
