"""Game parameters: the attacker models a game faces and their weights, and
:func:`make_params`, which turns an :class:`~patrolrl.instances.Instance` and options into
:class:`~patrolrl.game.types.EnvParams` (optionally padded to more vertices, for batching
mixed sizes)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from scipy.sparse.csgraph import shortest_path

from patrolrl.choices import split_attackers as split_attackers  # re-exported
from patrolrl.errors import PatrolError
from patrolrl.game.attackers import AttackerSet, attacker_set, canonical_name
from patrolrl.game.belief import draw_particles
from patrolrl.game.family import FAMILY, PRIORITY, is_member_name
from patrolrl.game.graph_obs import edge_table
from patrolrl.game.types import EnvParams, ObsConfig
from patrolrl.instances import Instance

AttackerSpec = str | Sequence[str] | Mapping[str, float] | np.ndarray
ModelsSpec = Sequence[str] | AttackerSet | None


def _named(spec: AttackerSpec) -> list[str]:
    """The model names an attacker spec names (``dr`` and ``all`` name none)."""
    if isinstance(spec, np.ndarray):
        return []
    if isinstance(spec, str):
        parts = [p for q in spec.split("+") for p in split_attackers(q)]
        return [p for p in parts if p.lower() not in ("dr", "all")]
    return [str(p) for p in spec]


def game_models(spec: AttackerSpec, models: ModelsSpec = None) -> AttackerSet:
    """The models of a game facing ``spec``: ``models``, or by default the default models
    (:func:`~patrolrl.game.attackers.attacker_names`) and whatever else ``spec`` names:
    members of the scoring family (``family``, ``score:...``) and held-out models."""
    if models is not None:
        return attacker_set(models)
    base = attacker_set().names
    extra = [canonical_name(n) for n in _named(spec)]
    return attacker_set([*base, *(n for n in dict.fromkeys(extra) if n not in base)])


def attacker_weights(spec: AttackerSpec, models: ModelsSpec = None) -> np.ndarray:
    """Weights over ``models`` (by default those of :func:`game_models`) for a model name,
    ``"dr"`` (every model but the family's members, uniform), a comma list of names
    (uniform over them), parts joined by ``+`` (each part an equal share: ``dr+family`` is
    half the models, half the family) or a ``{name: weight}`` mapping."""
    models = game_models(spec, models)
    names = models.names
    w = np.zeros(len(names))
    if isinstance(spec, np.ndarray):
        if spec.shape != w.shape or np.any(spec < 0) or spec.sum() <= 0:
            raise PatrolError(
                f"attacker weights must be {len(names)} non-negative numbers, not all 0"
            )
        return spec / spec.sum()
    if isinstance(spec, str):
        if "+" in spec:
            shares = [attacker_weights(part, models) for part in spec.split("+") if part.strip()]
            if not shares:
                raise PatrolError("no attacker model given")
            return np.mean(shares, axis=0)
        if spec.strip().lower() in ("dr", "all"):  # the models, not the family's members
            w[:] = [not is_member_name(n) for n in names]
            w[:] = w if w.sum() > 0 else 1.0
            return w / w.sum()
        parts: Sequence[str] | Mapping[str, float] = split_attackers(spec)
    else:
        parts = spec
    items = parts.items() if isinstance(parts, Mapping) else ((p, 1.0) for p in parts)
    for name, weight in items:
        if not weight >= 0:
            raise PatrolError(f"attacker weight for {name} must be >= 0, got {weight}")
        w[models.index(name)] += float(weight)
    if w.sum() <= 0:
        raise PatrolError("no attacker model given")
    return w / w.sum()


def _pass_offsets(inst: Instance) -> np.ndarray:
    """``off[i, j, v]``: time after leaving i at which the shortest path i->j passes v (else -1)."""
    k = inst.num_vertices
    dist, pred = shortest_path(inst.weights, method="D", directed=False, return_predecessors=True)
    off = -np.ones((k, k, k))
    for i in range(k):
        for j in range(k):
            v = pred[i, j]
            while i != j and v >= 0 and v != i:
                off[i, j, v] = dist[i, v]
                v = pred[i, v]
    return off


def make_params(
    instance: Instance,
    attacker: AttackerSpec = "dr",
    *,
    capture_reward: float = 5.0,
    failure_penalty: float = 0.0,
    horizon: int = 1000,
    stay_scale: float = 2.0,
    obs: ObsConfig = ObsConfig(),
    pass_through: bool = False,
    pad_to: int | None = None,
    pad_deadlines_to: int | None = None,
    models: ModelsSpec = None,
    patrollers: int = 1,
    team_size: int | None = None,
) -> EnvParams:
    """Game parameters for ``instance``.

    ``models`` are the attacker models games draw from (names, or an
    :class:`~patrolrl.game.attackers.AttackerSet`; by default every registered model), and
    ``attacker`` weights them: a model name, ``"dr"`` (domain randomization over all of
    them), a list or a ``{name: weight}`` mapping. The observation's model-aware blocks weigh
    ``obs.known`` (by default ``models``). ``pad_to`` pads the vertex arrays to a larger size
    so that instances of different sizes batch together; padding vertices are masked out
    everywhere. ``patrollers`` is the size of the team (SPEC section 7,
    :mod:`patrolrl.game.team`); a team observes the team layout, not ``obs``'s blocks.
    ``team_size`` pads a team: only the first ``team_size`` of the ``patrollers`` play, so
    games of several team sizes stack (:func:`stack_params`) and train together.
    """
    k = instance.num_vertices
    size = pad_to or k
    if size < k:
        raise PatrolError(f"pad_to={size} is smaller than the instance's {k} vertices")
    if horizon < 1:
        raise PatrolError(f"horizon must be >= 1, got {horizon}")
    if patrollers < 1:
        raise PatrolError(f"patrollers: a team of at least 1, got {patrollers}")
    if patrollers > 1 and obs.layout != "flat" and not obs.teammates:
        raise PatrolError(
            "patrollers: a team observes the team layout (game.team), or the graph layout "
            "with its teammates' features (teammates=True)"
        )
    if team_size is not None and not 1 <= team_size <= patrollers:
        raise PatrolError(f"team_size: 1 to patrollers ({patrollers}), got {team_size}")
    nd = instance.deadlines.shape[0]
    dsize = pad_deadlines_to or nd

    def pad(a: np.ndarray, fill: float = 0.0) -> np.ndarray:
        widths = [(0, size - s) for s in a.shape]
        return np.pad(a, widths, constant_values=fill)

    subset = np.zeros(k, dtype=bool)
    subset[instance.subset] = True
    offsets = _pass_offsets(instance) if pass_through else -np.ones((1, 1, 1))
    if pass_through:
        offsets = pad(offsets, -1.0)
    fdt = jnp.zeros(()).dtype
    models = game_models(attacker, models)
    known = attacker_set(obs.known) if obs.known is not None else models
    if (obs.belief or obs.targets) and known.draws_members:
        rest = [n for n in known.names if n not in (FAMILY, PRIORITY)]
        if obs.known is not None or not rest:
            raise PatrolError(
                "the belief weighs models whose rules it knows: the family under its prior "
                "(family) and the intruders of fixed priorities (priority) are none (name "
                "members, score:...; the particles belief weighs every priority pair with "
                "pair_hypotheses)"
            )
        known = attacker_set(rest)
    return EnvParams(
        dist=jnp.asarray(pad(instance.dist), fdt),
        weights=jnp.asarray(pad(instance.weights), fdt),
        values=jnp.asarray(pad(instance.values), fdt),
        attack_times=jnp.asarray(pad(instance.attack_times, 1.0), fdt),
        preference=jnp.asarray(pad(instance.preference), fdt),
        subset_mask=jnp.asarray(pad(subset)),
        vertex_mask=jnp.asarray(pad(np.ones(k, dtype=bool))),
        deadlines=jnp.asarray(np.pad(instance.deadlines, (0, dsize - nd)), fdt),
        num_deadlines=jnp.asarray(nd, jnp.int32),
        attacker_weights=jnp.asarray(attacker_weights(attacker, models), fdt),
        pass_offsets=jnp.asarray(offsets, fdt),
        capture_reward=jnp.asarray(capture_reward, fdt),
        failure_penalty=jnp.asarray(failure_penalty, fdt),
        stay_scale=jnp.asarray(stay_scale, fdt),
        horizon=jnp.asarray(horizon, jnp.int32),
        obs=obs,
        pass_through=pass_through,
        patrollers=int(patrollers),
        team_size=None if team_size is None else jnp.asarray(team_size, jnp.int32),
        models=models,
        known=known,
        particles=draw_particles(obs.particles)
        if obs.belief and obs.belief_mode == "particles"
        else None,
        neighbours=_neighbours(pad(instance.weights), obs.graph_degree),
    )


def _neighbours(weights: np.ndarray, degree: int) -> jax.Array | None:
    """The graph layout's table of edges (:func:`~patrolrl.game.graph_obs.edge_table`), or
    None without one; a vertex with more edges than the table's slots is refused."""
    if not degree:
        return None
    edges = np.sum(weights > 0, axis=1)
    if edges.max() > degree:
        v = int(np.argmax(edges))
        raise PatrolError(
            f"graph_degree: vertex {v} has {int(edges[v])} edges, more than the table's "
            f"{degree} slots (train with a gnn_degree of at least {int(edges.max())})"
        )
    return edge_table(jnp.asarray(weights), degree)


def stack_params(params: Sequence[EnvParams]) -> EnvParams:
    """Stack params of equal shapes along a new leading axis, for ``vmap`` over params."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *params)


def with_attacker(params: EnvParams, attacker: AttackerSpec) -> EnvParams:
    """The same params facing another attacker setting (over the same models)."""
    weights = attacker_weights(attacker, params.models)
    return params.replace(attacker_weights=jnp.asarray(weights, params.attacker_weights.dtype))
