"""The :class:`Instance`: a patrolling graph with its values, attack times and attacker preferences.

An instance is everything that stays fixed for a graph (SPEC section 1). It is stored as the
original undirected weighted graph; the metric closure (all-pairs shortest paths) is computed
from it on construction. This module also reads and writes the JSON instance format
(``patrolrl-instance/1``) with full validation: every problem in a file is reported as an
:class:`~patrolrl.errors.InstanceError` that names the file and the problem.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.sparse.csgraph import connected_components, shortest_path

from patrolrl.errors import InstanceError
from patrolrl.fileio import atomic_write_text

FORMAT = "patrolrl-instance/1"
DEFAULT_DEADLINES: tuple[float, ...] = (100.0, 150.0, 200.0, 300.0)
PREFERENCE_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class Instance:
    """A validated patrolling instance.

    Attributes:
        name: a label for tables and plots.
        edges: ``(E, 3)`` float array of ``[i, j, w]`` rows, the original undirected graph.
        values: ``(K,)`` vertex values.
        attack_times: ``(K,)`` time an attack on each vertex takes to complete.
        deadlines: the set ``D`` of waiting times before an attack.
        subset: sorted vertex indices that the MISA attacker may target.
        preference: ``(K,)`` PA's target distribution (sums to 1).
        coords: optional ``(K, 2)`` coordinates, used only for plots.
    """

    name: str
    edges: np.ndarray
    values: np.ndarray
    attack_times: np.ndarray
    deadlines: np.ndarray
    subset: np.ndarray
    preference: np.ndarray
    coords: np.ndarray | None = None
    source: str = field(default="<instance>", compare=False)

    def __post_init__(self) -> None:
        _validate(self, self.source)
        weights = _weight_matrix(self.num_vertices, self.edges)
        object.__setattr__(self, "_weights", weights)
        object.__setattr__(self, "_dist", _closure(weights))

    # ------------------------------------------------------------------ views
    @property
    def num_vertices(self) -> int:
        return int(self.values.shape[0])

    @property
    def weights(self) -> np.ndarray:
        """``(K, K)`` weights of the original graph, 0 where there is no edge."""
        return self._weights  # type: ignore[attr-defined]

    @property
    def adjacency(self) -> np.ndarray:
        """``(K, K)`` boolean adjacency of the original graph."""
        return self.weights > 0

    @property
    def dist(self) -> np.ndarray:
        """``(K, K)`` shortest-path distances (the closure the patroller moves on)."""
        return self._dist  # type: ignore[attr-defined]

    @property
    def mean_distance(self) -> float:
        """``m``: the mean of ``d[i][j]`` over unordered pairs ``i < j``."""
        return mean_pairwise_distance(self.dist)

    @property
    def sure_wins(self) -> np.ndarray:
        """``(K, K)`` bool: ``sure_wins[i, j]`` when an attack on ``j`` started while the
        patroller stands on ``i`` cannot be caught, as ``d[i][j] > a[j]``: no move reaches
        ``j`` before the attack ends. An attacker that sees the patroller's vertex (SPEC
        section 3) wins every game where each vertex has such a ``j``."""
        k = self.num_vertices
        return (self.dist > self.attack_times[None, :]) & ~np.eye(k, dtype=bool)

    @property
    def watched_value(self) -> float:
        """Share of vertices from which a watching attacker has a sure win (1.0: it wins
        every game, whatever the patroller does)."""
        return float(self.sure_wins.any(axis=1).mean())

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Instance):
            return NotImplemented
        if self.name != other.name or (self.coords is None) != (other.coords is None):
            return False
        pairs = [
            (self.edges, other.edges),
            (self.values, other.values),
            (self.attack_times, other.attack_times),
            (self.deadlines, other.deadlines),
            (self.subset, other.subset),
            (self.preference, other.preference),
        ]
        if self.coords is not None:
            pairs.append((self.coords, other.coords))
        return all(a.shape == b.shape and np.array_equal(a, b) for a, b in pairs)

    __hash__ = None  # type: ignore[assignment]

    # ------------------------------------------------------------- JSON form
    def to_dict(self) -> dict[str, Any]:
        """The instance as a JSON-ready dict in the ``patrolrl-instance/1`` format."""
        d: dict[str, Any] = {"format": FORMAT, "name": self.name}
        if self.coords is not None:
            d["coords"] = [[_num(x), _num(y)] for x, y in self.coords.tolist()]
        d["edges"] = [[int(i), int(j), float(w)] for i, j, w in self.edges.tolist()]
        d["values"] = [float(v) for v in self.values]
        d["attack_times"] = [float(v) for v in self.attack_times]
        d["deadlines"] = [float(v) for v in self.deadlines]
        d["subset"] = [int(v) for v in self.subset]
        d["preference"] = [float(v) for v in self.preference]
        return d

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the instance as JSON, atomically (temporary file, then rename)."""
        path = Path(path)
        text = json.dumps(self.to_dict(), indent=1)
        atomic_write_text(path, text + "\n")
        return path

    def summary(self) -> dict[str, Any]:
        """Figures a user wants at a glance."""
        deg = self.adjacency.sum(axis=1)
        return {
            "name": self.name,
            "vertices": self.num_vertices,
            "edges": int(self.edges.shape[0]),
            "degree_min": int(deg.min()),
            "degree_max": int(deg.max()),
            "mean_distance": self.mean_distance,
            "diameter": float(self.dist.max()),
            "value_range": [float(self.values.min()), float(self.values.max())],
            "attack_time_range": [float(self.attack_times.min()), float(self.attack_times.max())],
            "attack_times": [float(v) for v in self.attack_times],
            "deadlines": [float(v) for v in self.deadlines],
            "subset": [int(v) for v in self.subset],
            "preferred_vertex": int(np.argmax(self.preference)),
            "preferred_probability": float(self.preference.max()),
            "sure_win_vertices": float(self.watched_value),
        }


def _num(x: float) -> float | int:
    return int(x) if float(x).is_integer() else float(x)


# ------------------------------------------------------------------ building
def make_instance(
    *,
    edges: Any,
    values: Any,
    attack_times: Any,
    deadlines: Any = DEFAULT_DEADLINES,
    subset: Any,
    preference: Any,
    coords: Any = None,
    name: str = "instance",
    source: str = "<instance>",
) -> Instance:
    """Build and validate an :class:`Instance` from plain Python or numpy data."""
    edges_arr = _as_array(edges, source, "edges", ndim=2, width=3)
    coords_arr = None if coords is None else _as_array(coords, source, "coords", ndim=2, width=2)
    subset_arr = _as_array(subset, source, "subset", ndim=1)
    if subset_arr.size and not np.all(np.equal(np.mod(subset_arr, 1), 0)):
        raise InstanceError(source, "subset: vertex indices must be integers")
    return Instance(
        name=str(name),
        edges=edges_arr,
        values=_as_array(values, source, "values", ndim=1),
        attack_times=_as_array(attack_times, source, "attack_times", ndim=1),
        deadlines=_as_array(deadlines, source, "deadlines", ndim=1),
        subset=np.sort(subset_arr.astype(np.int64)),
        preference=_as_array(preference, source, "preference", ndim=1),
        coords=coords_arr,
        source=source,
    )


def _as_array(x: Any, source: str, name: str, ndim: int, width: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InstanceError(source, f"{name}: expected numbers ({exc})") from None
    if ndim == 2 and arr.size == 0:
        arr = arr.reshape(0, width or 0)
    if arr.ndim != ndim or (width is not None and arr.shape[1] != width):
        shape = "a list of numbers" if ndim == 1 else f"a list of [{', '.join(['...'] * width)}]"
        raise InstanceError(source, f"{name}: expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise InstanceError(source, f"{name}: values must be finite numbers")
    return arr


def _validate(inst: Instance, source: str) -> None:
    k = inst.values.shape[0]
    if k < 2:
        raise InstanceError(source, f"an instance needs at least 2 vertices, got {k}")
    for name in ("attack_times", "preference"):
        n = getattr(inst, name).shape[0]
        if n != k:
            raise InstanceError(source, f"{name} has {n} entries but values has {k}")
    if inst.coords is not None and inst.coords.shape[0] != k:
        raise InstanceError(source, f"coords has {inst.coords.shape[0]} entries but values has {k}")
    if np.any(inst.attack_times <= 0):
        raise InstanceError(source, "attack_times must all be > 0")
    if inst.deadlines.shape[0] == 0:
        raise InstanceError(source, "deadlines must not be empty")
    if np.any(inst.deadlines < 0):
        raise InstanceError(source, "deadlines must all be >= 0")
    if np.any(inst.preference < 0):
        raise InstanceError(source, "preference must not have negative entries")
    total = float(inst.preference.sum())
    if abs(total - 1.0) > PREFERENCE_TOLERANCE:
        raise InstanceError(source, f"preference sums to {total:.9g}, not 1")
    if inst.subset.size and (inst.subset.min() < 0 or inst.subset.max() >= k):
        bad = int(inst.subset[(inst.subset < 0) | (inst.subset >= k)][0])
        raise InstanceError(source, f"subset names vertex {bad}, but vertices are 0..{k - 1}")
    if np.unique(inst.subset).size != inst.subset.size:
        raise InstanceError(source, "subset lists a vertex twice")
    check_graph(k, inst.edges, source)


def check_graph(k: int, edges: np.ndarray, source: str) -> None:
    """Check an edge list on ``k`` vertices: known vertices, weights > 0, connected."""
    if edges.shape[0] == 0:
        raise InstanceError(source, "the graph has no edges, so it is not connected")
    ij = edges[:, :2]
    if not np.all(np.equal(np.mod(ij, 1), 0)):
        raise InstanceError(source, "edges: vertex indices must be integers")
    for row, (i, j, w) in enumerate(edges.tolist()):
        for v in (i, j):
            if v < 0 or v >= k:
                raise InstanceError(
                    source,
                    f"edge {row} [{int(i)}, {int(j)}] names unknown vertex {int(v)} "
                    f"(vertices are 0..{k - 1})",
                )
        if i == j:
            raise InstanceError(source, f"edge {row} [{int(i)}, {int(j)}] is a self-loop")
        if not w > 0:
            raise InstanceError(
                source, f"edge {row} [{int(i)}, {int(j)}] has weight {w:g}; weights must be > 0"
            )
    ncomp, _ = connected_components(_weight_matrix(k, edges) > 0, directed=False)
    if ncomp > 1:
        raise InstanceError(source, f"the graph is not connected ({ncomp} components)")


def _weight_matrix(k: int, edges: np.ndarray) -> np.ndarray:
    w = np.zeros((k, k), dtype=np.float64)
    for i, j, wt in edges.tolist():
        i, j = int(i), int(j)
        cur = w[i, j]
        wt = wt if cur == 0 else min(cur, wt)
        w[i, j] = w[j, i] = wt
    return w


def mean_pairwise_distance(dist: np.ndarray) -> float:
    """``m``: the mean of ``d[i][j]`` over unordered pairs ``i < j`` of a closure."""
    iu = np.triu_indices(dist.shape[0], k=1)
    return float(dist[iu].mean())


def _closure(weights: np.ndarray) -> np.ndarray:
    d = shortest_path(weights, method="D", directed=False)
    np.fill_diagonal(d, 0.0)
    return d


# ------------------------------------------------------------------ JSON IO
_REQUIRED = ("edges", "values", "attack_times", "deadlines", "subset", "preference")


def instance_from_dict(data: Any, source: str = "<instance>") -> Instance:
    """Validate a parsed JSON document and build the instance."""
    if not isinstance(data, dict):
        raise InstanceError(source, "expected a JSON object at the top level")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise InstanceError(source, f"unknown format {fmt!r}, expected {FORMAT!r}")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise InstanceError(source, f"missing field {missing[0]!r}")
    return make_instance(
        edges=data["edges"],
        values=data["values"],
        attack_times=data["attack_times"],
        deadlines=data["deadlines"],
        subset=data["subset"],
        preference=data["preference"],
        coords=data.get("coords"),
        name=str(data.get("name", Path(source).stem)),
        source=source,
    )


def load_instance_json(path: str | os.PathLike[str]) -> Instance:
    """Read a ``patrolrl-instance/1`` JSON file."""
    source = str(path)
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise InstanceError(source, "no such file") from None
    except IsADirectoryError:
        raise InstanceError(source, "is a directory, not an instance file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InstanceError(source, f"cannot read ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InstanceError(
            source, f"not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    return instance_from_dict(data, source)
