"""State, parameters and per-step random draws of the patrolling game, as frozen pytrees.

``EnvParams`` holds one instance (its arrays padded to a common size ``K`` with
``vertex_mask``), the attacker setting and the game options. Array fields are pytree leaves,
so params vmap (different attackers or instances per game); the observation layout is a
static field, since it fixes shapes. ``EnvState`` is one game's state (SPEC section 2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import jax
from flax import struct

from patrolrl.choices import BELIEF_MODES as BELIEF_MODES  # re-exported for the game's callers
from patrolrl.choices import LAYOUTS as LAYOUTS
from patrolrl.choices import ORACLE_MODES as ORACLE_MODES

TEAM_BLOCKS = 5  # the per-vertex blocks of a team's observation (game.team)
HIDDEN_STATE_EXTRA = 5  # the critic's block after the model's one-hot (game.hidden_state)


@dataclass(frozen=True)
class ObsConfig:
    """Layout of the patroller's observation (SPEC section 4); static, as it fixes shapes.

    The vector is ``[t] + history + idleness``; ``history_length`` (M) defaults to K.
    ``one_hot_history`` encodes each history entry as a K-vector instead of an index.

    Optional blocks, off by default, appended in this order when on:

    - ``last_capture`` (SPEC section 4, length ``K + 2``): ``t - t_cap``, the number of
      captures so far capped at ``capture_cap``, and the one-hot of the last capture's vertex;
    - ``mean_idleness`` (SPEC section 4, length ``K``): ``avg``;
    - ``belief`` (beyond the SPEC, length ``A + K``): the posterior over the ``A`` known
      attacker models given everything the patroller has seen, and the posterior probability
      that an attack is under way at each vertex (:mod:`patrolrl.game.belief`). It is
      *model-aware*: it assumes the attacker is one of the known models. With
      ``belief_mode="particles"`` the filter also weighs a catch-all, a fixed target per
      vertex and ``particles`` members of the scoring family (and, with
      ``pair_hypotheses``, every intruder of fixed priorities), and the block (length
      ``3K + 2``) no longer depends on the number of hypotheses
      (:mod:`patrolrl.game.belief`).

    ``known`` names the models the model-aware blocks (``belief``, ``targets``) weigh, in
    order; None means the models the game draws from (``EnvParams.models``). A trained
    policy's layout names them, so its observation keeps its length and meaning whatever
    the game plays or the registry holds later.

    ``layout="graph"`` (beyond the SPEC, for graph networks) replaces the vector by per-vertex
    features and the graph's weights (:mod:`patrolrl.game.graph_obs`); the blocks above then
    become per-vertex features, and ``t`` and the history are left out. Its weights are the
    ``K x K`` matrix, or with ``graph_degree`` D a table of each vertex's edges in ``D``
    slots (neighbour and weight), whose length grows with ``K D``, not ``K^2``. A team's
    graph layout has ``teammates``: three more features per vertex, the decider's view of
    the others (:mod:`patrolrl.game.graph_obs`). ``targets`` (graph
    layout only, model-aware like ``belief``) adds, per vertex, the odds that each registered
    model would attack it if an attack started now: a function of what the patroller knows.

    None of them holds the model, the deadline or an attack under way, except:

    - ``oracle_model`` (an upper bound for ablations, never a default; length ``A``): the
      one-hot of the game's attacker model, ``"always"`` or from the game's first capture on
      (``"after-first-capture"``, zeros before). Evaluation, replays and the Gymnasium env
      refuse a policy that reads it.

    ``critic_state`` (length ``A + 5``, last of all, after a graph layout's weights too)
    is the game's hidden state for a critic that trains with it
    (:mod:`patrolrl.game.hidden_state`); the networks keep it from the actor.
    """

    include_time: bool = True
    include_history: bool = True
    include_idleness: bool = True
    one_hot_history: bool = False
    history_length: int | None = None
    last_capture: bool = False
    mean_idleness: bool = False
    belief: bool = False
    capture_cap: int = 50
    oracle_model: str = "none"  # none, always, after-first-capture
    layout: str = "flat"  # flat (SPEC section 4's vector) or graph (graph_obs)
    targets: bool = False  # graph layout: each known model's odds of attacking each vertex now
    known: tuple[str, ...] | None = None  # the model-aware blocks' models; None: the game's
    belief_mode: str = "models"  # models (A + K: the posterior) or particles (3K + 2)
    particles: int = 64  # particles mode: members of the scoring family the filter weighs
    pair_hypotheses: bool = False  # particles mode: also every pair of fixed priorities
    belief_switch: float = 0.0  # the belief's odds that the attacker redraws its rule at a capture
    belief_hesitation: float = 0.0  # > 0: the belief also weighs each known model, hesitant
    graph_degree: int = 0  # graph layout: 0, the K x K weights; D, each vertex's edges in D slots
    teammates: bool = False  # graph layout: a team's per-vertex features (graph_obs)
    critic_state: bool = False  # the hidden state at the end, for the critic (hidden_state)

    def __post_init__(self) -> None:
        from patrolrl.errors import PatrolError

        if self.known is not None:
            object.__setattr__(self, "known", tuple(str(m).upper() for m in self.known))
        if self.layout not in LAYOUTS:
            raise PatrolError(f"layout: {self.layout!r} is not one of {', '.join(LAYOUTS)}")
        if self.targets and self.layout != "graph":
            raise PatrolError("targets: a block of the graph layout (layout='graph')")
        if self.teammates and self.layout != "graph":
            raise PatrolError("teammates: features of the graph layout (layout='graph')")
        if self.graph_degree < 0 or (self.graph_degree and self.layout != "graph"):
            raise PatrolError(
                f"graph_degree: {self.graph_degree} edge slots per vertex; a table of the "
                "graph layout (layout='graph') has at least 1, and 0 is the K x K weights"
            )
        if self.belief_mode not in BELIEF_MODES:
            raise PatrolError(
                f"belief_mode: {self.belief_mode!r} is not one of {', '.join(BELIEF_MODES)}"
            )
        if self.particles < 0:
            raise PatrolError(f"particles: must be >= 0, got {self.particles}")
        if not (0.0 <= self.belief_switch <= 1.0 and 0.0 <= self.belief_hesitation < 1.0):
            raise PatrolError(
                f"belief_switch must be in [0, 1] and belief_hesitation in [0, 1), got "
                f"{self.belief_switch} and {self.belief_hesitation}"
            )
        if self.pair_hypotheses and self.belief_mode != "particles":
            raise PatrolError(
                "pair_hypotheses: hypotheses of the particles belief (belief_mode='particles')"
            )
        if self.oracle_model not in ORACLE_MODES:
            raise PatrolError(
                f"oracle_model: {self.oracle_model!r} is not one of {', '.join(ORACLE_MODES)}"
            )

    def size(self, num_vertices: int, num_models: int) -> int:
        """The observation's length on ``num_vertices`` (padded) vertices, in a game of
        ``num_models`` attacker models."""
        if self.layout == "graph":
            features = graph_feature_names(self, [str(i) for i in range(num_models)])
            edges = 2 * self.graph_degree if self.graph_degree else num_vertices
            return num_vertices * (len(features) + edges) + self.critic_size(num_models)
        m = self.history_length or num_vertices
        hist = m * (num_vertices if self.one_hot_history else 1)
        return (
            int(self.include_time)
            + (hist if self.include_history else 0)
            + (num_vertices if self.include_idleness else 0)
            + self.blocks_size(num_vertices, num_models)
            + self.critic_size(num_models)
        )

    def played(self) -> ObsConfig:
        """The layout a trained policy plays with: this one without the critic's block."""
        return replace(self, critic_state=False)

    def critic_size(self, num_models: int) -> int:
        """The length of the critic's block (``critic_state``), 0 without it."""
        return num_models + HIDDEN_STATE_EXTRA if self.critic_state else 0

    def blocks_size(self, num_vertices: int, num_models: int) -> int:
        """The length of the optional blocks (last capture, mean idleness, belief, oracle),
        which follow the paper's state, or a team's own (:mod:`patrolrl.game.team`)."""
        known = len(self.known) if self.known is not None else num_models
        block = 3 * num_vertices + 2 if self.belief_mode == "particles" else known + num_vertices
        return (
            (num_vertices + 2 if self.last_capture else 0)
            + (num_vertices if self.mean_idleness else 0)
            + (block if self.belief else 0)
            + (num_models if self.oracle_model != "none" else 0)
        )


# The graph layout's features (patrolrl.game.graph_obs) that every observation has.
BASE_FEATURES = (
    "real",
    "current",
    "distance",
    "idleness",
    "value",
    "attack_time",
    "subset",
    "preference",
)


# A team's graph features (ObsConfig.teammates): how many other patrollers stand at the
# vertex, how many head to it, and when the first of them arrives (0 if none).
TEAMMATE_FEATURES = ("teammates_at", "teammates_heading", "teammate_arrival")


def graph_feature_names(cfg: ObsConfig, models: Sequence[str]) -> tuple[str, ...]:
    """The names of the graph layout's per-vertex features, in order, in a game of
    ``models``; the model-aware blocks name the layout's ``known`` models."""
    known = list(cfg.known) if cfg.known is not None else list(models)
    names = list(BASE_FEATURES)
    if cfg.mean_idleness:
        names.append("mean_idleness")
    if cfg.last_capture:
        names += ["last_capture", "since_capture", "captures"]
    if cfg.belief and cfg.belief_mode == "particles":
        names += ["threat", "time_left", "predicted_target", "catch_all", "entropy"]
    elif cfg.belief:
        names += ["threat"] + [f"posterior/{m}" for m in known]
    if cfg.targets:
        names += [f"target/{m}" for m in known]
    if cfg.oracle_model != "none":
        names += [f"model/{m}" for m in models]
    if cfg.teammates:
        names += list(TEAMMATE_FEATURES)
    return tuple(names)


@struct.dataclass
class EnvParams:
    """Everything fixed for a game: instance arrays, attacker setting, options.

    Attributes:
        dist: ``(K, K)`` shortest-path distances; the cost of a move.
        weights: ``(K, K)`` weights of the original graph, 0 without an edge (for stays).
        values, attack_times, preference: ``(K,)``.
        subset_mask: ``(K,)`` True on MISA's vertices.
        vertex_mask: ``(K,)`` True on real vertices; padding vertices come last.
        deadlines: ``(D,)`` the deadline set, padded; ``num_deadlines`` real entries.
        attacker_weights: ``(A,)`` probabilities of each of the ``A`` models at reset.
        models: the attacker models games draw from, in index order (static, an
            :class:`~patrolrl.game.attackers.AttackerSet`): data of the game, not the
            registry's, so a game plays the models it was made with.
        known: the models the observation's model-aware blocks weigh (static; the
            layout's ``known``, else ``models``).
        pass_offsets: ``(K, K, K)`` time at which a move i->j passes vertex v, or -1
            (used only when ``pass_through`` is set).
        capture_reward, failure_penalty: reward per capture, cost of a successful attack.
        stay_scale: a stay takes ``stay_scale * x * w(pos, u)``, x ~ U(0, 1) (SPEC: 2).
        horizon: H, the number of transitions after which a game is truncated.
        obs: the observation layout (static).
        pass_through: whether vertices on a shortest path count as visited (static).
        neighbours: ``(K, D)`` each vertex's neighbours in index order, then non-edges, for
            a graph layout of ``graph_degree`` D (:mod:`patrolrl.game.graph_obs`); None
            otherwise.
        priority_weights: ``(K,)`` the odds of each vertex as an intruder of fixed
            priorities' favourite (a curriculum's, :mod:`patrolrl.training.curriculum`);
            None: uniform over the real vertices.
        particles: ``(P, THETA_SIZE + 1)`` the members of the scoring family (and their
            hesitations) a ``particles`` belief weighs (:mod:`patrolrl.game.belief`); None
            otherwise.
        attacker_policy_params: the parameters of the learned attackers (SPEC section 3),
            stacked along a leading axis, one per learned slot; None without any.
        patrollers: N, the size of the team (static; SPEC section 7, :mod:`patrolrl.game.team`).
        team_size: ``()`` int32, how many of the N play, the first ones (games of several team
            sizes stacked pad them to one N: :func:`patrolrl.game.indices.playing`); None: all.
        attacker_policy: the learned attackers' shared ``logits(policy, obs, allowed)``
            (static; see :mod:`patrolrl.game.attackers`), or None. A game whose model index
            is ``A + l`` (past the ``A`` models) faces learned attacker ``l``;
            without a policy such a game never starts an attack by itself, and a driver
            starts them (:func:`patrolrl.game.env.start_attack`).
    """

    dist: jax.Array
    weights: jax.Array
    values: jax.Array
    attack_times: jax.Array
    preference: jax.Array
    subset_mask: jax.Array
    vertex_mask: jax.Array
    deadlines: jax.Array
    num_deadlines: jax.Array
    attacker_weights: jax.Array
    pass_offsets: jax.Array
    capture_reward: jax.Array
    failure_penalty: jax.Array
    stay_scale: jax.Array
    horizon: jax.Array
    attacker_policy_params: Any = None
    particles: Any = None  # (P, PARTICLE_SIZE) the belief's family members (game.belief)
    neighbours: Any = None  # (K, D) the graph layout's table of edges (graph_degree D)
    priority_weights: Any = None  # (K,) a curriculum's odds of each favourite; None: uniform
    team_size: Any = None  # () how many of the N patrollers play; None: all of them
    obs: ObsConfig = struct.field(pytree_node=False, default=ObsConfig())
    pass_through: bool = struct.field(pytree_node=False, default=False)
    attacker_policy: Any = struct.field(pytree_node=False, default=None)
    models: Any = struct.field(pytree_node=False, default=None)
    known: Any = struct.field(pytree_node=False, default=None)
    patrollers: int = struct.field(pytree_node=False, default=1)

    @property
    def num_models(self) -> int:
        """A, the number of models games draw from (static)."""
        return len(self.models)

    @property
    def num_vertices(self) -> int:
        """K, the padded number of vertices (static)."""
        return self.values.shape[-1]

    @property
    def history_length(self) -> int:
        return self.obs.history_length or self.num_vertices

    @property
    def observation_size(self) -> int:
        if self.patrollers > 1 and self.obs.layout == "flat":  # the team's (game.team), blocks
            k = self.num_vertices
            blocks = self.obs.blocks_size(k, self.num_models) + self.obs.critic_size(
                self.num_models
            )
            return 1 + TEAM_BLOCKS * k + blocks
        return self.obs.size(self.num_vertices, self.num_models)


@struct.dataclass
class EnvState:
    """One game's state (SPEC section 2). ``target == -1`` means no attack is under way.

    ``t_cap`` and ``v_cap`` are the time and vertex of the last capture (0 and -1 before the
    first, SPEC section 4). ``coin`` is a U[0, 1) number fixed for the whole game, the
    patroller's own (a mixture of policies draws its member with it, once per game); the
    game never reads it. ``belief`` is the patroller's Bayes filter over the attacker
    models when the observation has the belief block, else None. ``theta`` is the member of
    the scoring family drawn at reset (:mod:`patrolrl.game.family`) when the game's models
    include the family under its prior, else None.
    """

    t: jax.Array
    pos: jax.Array
    last: jax.Array
    avg: jax.Array
    n: jax.Array
    deadline: jax.Array
    target: jax.Array
    end: jax.Array
    attacker: jax.Array
    history: jax.Array
    captures: jax.Array
    t_cap: jax.Array
    v_cap: jax.Array
    coin: jax.Array
    belief: Any = None
    theta: Any = None

    @property
    def idleness(self) -> jax.Array:
        return self.t[..., None] - self.last


@struct.dataclass
class StepDraws:
    """The random numbers one transition uses, each ~ U[0, 1).

    ``neighbour`` and ``stay`` pick the edge and the fraction of a stay, ``deadline`` the
    re-spawn deadline after a capture, ``target`` PA's target.
    """

    neighbour: jax.Array
    stay: jax.Array
    deadline: jax.Array
    target: jax.Array

    @staticmethod
    def sample(key: jax.Array) -> StepDraws:
        u = jax.random.uniform(key, (4,))
        return StepDraws(u[0], u[1], u[2], u[3])


@struct.dataclass
class ResetDraws:
    """The random numbers a reset uses: start vertex, first deadline, attacker model, and
    ``family`` (``(9,)``, or None for all 0.5) for a member of the scoring family drawn from
    its prior. ``family`` comes from a key of its own, so the other draws are the same with
    or without it; so does ``others`` (``(N - 1,)``), the start vertices of a team's other
    patrollers (:mod:`patrolrl.game.team`)."""

    pos: jax.Array
    deadline: jax.Array
    attacker: jax.Array
    family: Any = None
    others: Any = None

    @staticmethod
    def sample(key: jax.Array) -> ResetDraws:
        u = jax.random.uniform(key, (3,))
        return ResetDraws(u[0], u[1], u[2], family_draws(key))


def family_draws(key: jax.Array) -> jax.Array:
    """The uniforms a reset's member of the scoring family takes, from ``key`` folded."""
    return jax.random.uniform(jax.random.fold_in(key, 1), (9,))
