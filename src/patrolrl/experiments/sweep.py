"""Sweeps: a YAML of settings becomes a list of trials; each trial trains and evaluates.

This module knows nothing of Ray (the scheduler is :mod:`patrolrl.integrations.ray_tune`):

- :func:`load_sweep` reads ``SWEEP.yaml`` with a safe loader and checks every key: ``base``
  (train settings as in a run's ``config.json``, plus the instance options and ``steps``),
  ``grid`` (every combination), ``random`` (``samples`` draws of ``loguniform``,
  ``uniform``, ``randint`` or ``choice`` settings), ``seeds``, ``metric``, and the optional
  ``episodes``, ``scheduler`` (``asha``), ``reference`` (a ``table1.csv``, for
  ``normalized/min``) and ``sample_seed``. An unknown key is an error that names it.
- :func:`expand` turns it into :class:`Trial` s with stable names (the random draws come
  from ``sample_seed``), so an interrupted sweep resumes the same trials.
- :func:`run_trial` trains one trial's run directory (resuming it if it exists), reporting
  every logged row through a callback, then evaluates it against the six attackers and
  writes ``result.json``.
- :func:`write_summary` writes ``sweep.csv``, ``sweep.md`` and ``sweep.png``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.fileio import atomic_write_text
from patrolrl.game.attackers import attacker_names
from patrolrl.training.config import DR_DEFAULTS, TrainConfig, reference_from_table

TOP_KEYS = {
    "base",
    "grid",
    "random",
    "seeds",
    "metric",
    "episodes",
    "scheduler",
    "reference",
    "sample_seed",
}
INSTANCE_KEYS = {"vertices", "instance_seed", "instance", "deadlines", "topology"}
ALIASES = {"steps": "total_steps"}
DISTRIBUTIONS = {"loguniform", "uniform", "randint", "choice"}
SCHEDULERS = {"none", "asha"}
RESULT = "result.json"


def _setting_names() -> set[str]:
    import dataclasses

    return {f.name for f in dataclasses.fields(TrainConfig)} | INSTANCE_KEYS | set(ALIASES)


def metric_names() -> list[str]:
    return ["return/worst", "return/mean", "normalized/min"] + [
        f"return/{m}" for m in attacker_names()
    ]


@dataclass(frozen=True)
class Sweep:
    base: dict[str, Any]
    grid: dict[str, list[Any]]
    random: dict[str, dict[str, Any]]
    samples: int
    seeds: list[int]
    metric: str
    episodes: int = 1000
    scheduler: str = "none"
    reference: tuple[float, ...] | None = None
    sample_seed: int = 0
    source: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Trial:
    name: str
    settings: dict[str, Any]  # the swept settings (grid and random), not the base
    seed: int

    @property
    def group(self) -> str:
        """The settings without the seed, as text (trials of one group differ in seed)."""
        return ", ".join(f"{k}={_fmt(v)}" for k, v in self.settings.items()) or "base"


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _check_setting(key: str, where: str) -> None:
    if key not in _setting_names():
        raise PatrolError(f"{where}: unknown setting {key!r}")


def load_sweep(path: str | Path) -> Sweep:
    """Parse and check ``SWEEP.yaml``; every problem is one :class:`PatrolError` line."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise PatrolError(f"{path}: no such file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise PatrolError(f"{path}: not valid YAML{where}") from None
    return parse_sweep(data, str(path))


def parse_sweep(data: Any, source: str = "sweep") -> Sweep:
    if not isinstance(data, dict):
        raise PatrolError(f"{source}: expected a mapping of sweep keys")
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise PatrolError(
            f"{source}: unknown key {unknown[0]!r} (known: {', '.join(sorted(TOP_KEYS))})"
        )
    base = data.get("base") or {}
    if not isinstance(base, dict):
        raise PatrolError(f"{source}: base: expected a mapping of settings")
    for key in base:
        _check_setting(key, f"{source}: base")
    grid = data.get("grid") or {}
    if not isinstance(grid, dict):
        raise PatrolError(f"{source}: grid: expected a mapping of setting: [values]")
    for key, values in grid.items():
        _check_setting(key, f"{source}: grid")
        if not isinstance(values, list) or not values:
            raise PatrolError(f"{source}: grid: {key} needs a non-empty list of values")
    random = dict(data.get("random") or {})
    if not isinstance(data.get("random") or {}, dict):
        raise PatrolError(f"{source}: random: expected a mapping")
    samples = random.pop("samples", 1 if random else 0)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < (1 if random else 0):
        raise PatrolError(f"{source}: random: samples must be a positive integer")
    for key, dist in random.items():
        _check_setting(key, f"{source}: random")
        if key in grid:
            raise PatrolError(f"{source}: random: {key} is also in grid")
        if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
            raise PatrolError(
                f"{source}: random: {key} must be {{KIND: ARGS}}, KIND one of "
                f"{', '.join(sorted(DISTRIBUTIONS))}"
            )
        kind, args = next(iter(dist.items()))
        if kind != "choice" and not (
            isinstance(args, list)
            and len(args) == 2
            and all(isinstance(a, int | float) for a in args)
        ):
            raise PatrolError(f"{source}: random: {key}: {kind} takes [low, high]")
        if kind == "loguniform" and not 0 < args[0] < args[1]:
            raise PatrolError(f"{source}: random: {key}: loguniform needs 0 < low < high")
        if kind == "choice" and (not isinstance(args, list) or not args):
            raise PatrolError(f"{source}: random: {key}: choice takes a non-empty list")
    seeds = data.get("seeds", [0])
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise PatrolError(f"{source}: seeds: expected a non-empty list of integers")
    metric = data.get("metric", "return/worst")
    if metric not in metric_names():
        raise PatrolError(f"{source}: metric: {metric!r} is not one of {', '.join(metric_names())}")
    episodes = data.get("episodes", 1000)
    if not isinstance(episodes, int) or episodes < 1:
        raise PatrolError(f"{source}: episodes: must be a positive integer")
    scheduler = str(data.get("scheduler", "none")).lower()
    if scheduler not in SCHEDULERS:
        raise PatrolError(f"{source}: scheduler: {scheduler!r} is not one of none, asha")
    reference = None
    if "reference" in data:
        reference = reference_from_table(data["reference"], option=f"{source}: reference")
    elif metric == "normalized/min":
        raise PatrolError(f"{source}: metric normalized/min needs reference: a table1.csv")
    sweep = Sweep(
        base=dict(base),
        grid={k: list(v) for k, v in grid.items()},
        random=random,
        samples=samples if random else 0,
        seeds=list(seeds),
        metric=metric,
        episodes=episodes,
        scheduler=scheduler,
        reference=reference,
        sample_seed=int(data.get("sample_seed", 0)),
        source=data,
    )
    # Every trial's settings must make a valid config: check them now, not mid-sweep.
    for trial in expand(sweep):
        trial_config(sweep, trial, source)
    return sweep


def _draw(kind: str, args: Any, rng: np.random.Generator) -> Any:
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
    if kind == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if kind == "randint":
        return int(rng.integers(int(args[0]), int(args[1])))
    return args[int(rng.integers(len(args)))]


def expand(sweep: Sweep) -> list[Trial]:
    """Every trial: the grid's combinations, times the random samples, times the seeds."""
    keys = list(sweep.grid)
    combos = [
        dict(zip(keys, vals, strict=True)) for vals in itertools.product(*sweep.grid.values())
    ]
    rng = np.random.default_rng(sweep.sample_seed)
    draws = [
        {k: _draw(*next(iter(d.items())), rng) for k, d in sweep.random.items()}
        for _ in range(max(sweep.samples, 1))
    ]
    trials = []
    for combo in combos:
        for draw in draws:
            settings = {**combo, **draw}
            for seed in sweep.seeds:
                text = json.dumps({"settings": settings, "seed": seed}, sort_keys=True)
                digest = hashlib.sha1(text.encode()).hexdigest()[:8]
                trials.append(Trial(f"t{len(trials):03d}-{digest}", settings, seed))
    return trials


def trial_config(sweep: Sweep, trial: Trial, source: str = "sweep") -> tuple[TrainConfig, dict]:
    """``(train config, instance options)`` of a trial."""
    merged = {**sweep.base, **trial.settings}
    settings = {ALIASES.get(k, k): v for k, v in merged.items() if k not in INSTANCE_KEYS}
    instance = {k: v for k, v in merged.items() if k in INSTANCE_KEYS}
    if str(settings.get("attacker", "dr")).lower() in ("dr", "all"):
        settings = {**DR_DEFAULTS, **settings}  # as `patrolrl train --attacker dr` does
    settings["seed"] = trial.seed
    return TrainConfig.from_dict(settings, source=f"{source}: {trial.group}"), instance


def metric_value(metric: str, returns: dict[str, float], reference: tuple | None) -> float:
    """The sweep's metric from per-model returns (the models a run plays)."""
    if not returns:
        return float("nan")
    vals = list(returns.values())
    if metric == "return/worst":
        return float(min(vals))
    if metric == "return/mean":
        return float(np.mean(vals))
    if metric == "normalized/min":
        names = attacker_names()
        assert reference is not None
        return float(min(r / reference[names.index(m)] for m, r in returns.items()))
    return float(returns.get(metric.split("/", 1)[1], float("nan")))


def run_trial(
    sweep: Sweep,
    trial: Trial,
    trial_dir: Path,
    report: Callable[[dict[str, float]], None] | None = None,
    show_progress: bool = False,
) -> dict[str, Any]:
    """Train (or resume) and evaluate one trial in ``trial_dir``; writes ``result.json``."""
    from patrolrl.cli.common import resolve_instance
    from patrolrl.experiments.evaluate import evaluate
    from patrolrl.patrollers import get_patroller
    from patrolrl.training.ppo import env_params_for
    from patrolrl.training.run import train_run

    done = trial_dir / RESULT
    if done.exists():
        return json.loads(done.read_text())
    t0 = time.perf_counter()
    config, inst_opts = trial_config(sweep, trial)
    inst = resolve_instance(
        inst_opts.get("instance"),
        inst_opts.get("vertices"),
        int(inst_opts.get("instance_seed", 0)),
        inst_opts.get("topology", "delaunay"),
        inst_opts.get("deadlines", "scaled"),
    )
    run_dir = trial_dir / "run"
    status = run_dir / "status.json"
    finished = status.exists() and json.loads(status.read_text()).get("finished")
    if not finished:

        def on_log(row: dict[str, float]) -> None:
            if report is not None:
                returns = {
                    m: row[f"return/{m}"]
                    for m in attacker_names()
                    if f"return/{m}" in row and not math.isnan(row[f"return/{m}"])
                }
                value = metric_value(sweep.metric, returns, sweep.reference)
                report({"metric": value, "env_steps": row["env_steps"], "final": False})

        train_run(
            config,
            inst,
            run_dir,
            resume=(run_dir / "config.json").exists(),
            show_progress=show_progress,
            command=f"patrolrl sweep ({trial.name})",
            on_log=on_log,
        )
    spec = get_patroller(run_dir)
    params = env_params_for(config, inst)
    models = [m for m, w in zip(attacker_names(), _weights(config), strict=True) if w > 0]
    cells = evaluate(
        spec, params, models, sweep.episodes, trial.seed, name=trial.name, show_progress=False
    )
    returns = {c.attacker: c.mean_return for c in cells}
    result = {
        "trial": trial.name,
        "settings": trial.settings,
        "seed": trial.seed,
        "metric": metric_value(sweep.metric, returns, sweep.reference),
        "mean": float(np.mean(list(returns.values()))),
        "worst": float(min(returns.values())),
        "returns": returns,
        "wall_seconds": time.perf_counter() - t0,
        "run_dir": str(run_dir),
        "status": "finished",
    }
    atomic_write_text(done, json.dumps(result, indent=1) + "\n")
    if report is not None:
        report({"metric": result["metric"], "env_steps": float(config.total_steps), "final": True})
    return result


def _weights(config: TrainConfig) -> np.ndarray:
    from patrolrl.training.ppo import DRSetting

    return np.asarray(DRSetting.from_config(config).base_weights)


def write_summary(out: Path, sweep: Sweep, results: list[dict[str, Any]]) -> None:
    """``sweep.csv`` (a row per trial), ``sweep.md`` (best settings first, mean ± sd over
    seeds) and ``sweep.png``."""
    keys = list(sweep.grid) + list(sweep.random)
    models = attacker_names()
    head = ["trial", *keys, "seed", "metric", "mean", "worst"]
    head += [f"return/{m}" for m in models] + ["wall_seconds", "status", "run_dir"]
    lines = [",".join(head)]
    for r in results:
        vals = [r["trial"], *[_fmt(r["settings"].get(k, "")) for k in keys], str(r["seed"])]
        vals += [f"{r[k]:.6g}" for k in ("metric", "mean", "worst")]
        vals += [f"{r['returns'].get(m, float('nan')):.6g}" for m in models]
        vals += [f"{r['wall_seconds']:.1f}", r["status"], r["run_dir"]]
        lines.append(",".join(vals))
    atomic_write_text(out / "sweep.csv", "\n".join(lines) + "\n")

    groups: dict[str, list[dict[str, Any]]] = {}
    for r in results:
        text = ", ".join(f"{k}={_fmt(r['settings'][k])}" for k in keys) or "base"
        groups.setdefault(text, []).append(r)

    def stats(rs: list[dict[str, Any]], key: str) -> tuple[float, float]:
        v = np.array([r[key] for r in rs], float)
        return float(np.nanmean(v)), float(np.nanstd(v, ddof=1)) if len(v) > 1 else 0.0

    ranked = sorted(
        groups.items(), key=lambda kv: -np.nan_to_num(stats(kv[1], "metric")[0], nan=-1e18)
    )
    md = [
        f"Sweep of {len(results)} trials; metric `{sweep.metric}` (mean ± sd over seeds), "
        "best first.",
        "",
        f"| settings | seeds | {sweep.metric} | mean | worst |",
        "|---|---|---|---|---|",
    ]
    for text, rs in ranked:
        cells = [
            f"{m:.2f} ± {s:.2f}" for m, s in (stats(rs, k) for k in ("metric", "mean", "worst"))
        ]
        md.append(f"| {text} | {len(rs)} | " + " | ".join(cells) + " |")
    atomic_write_text(out / "sweep.md", "\n".join(md) + "\n")

    from patrolrl.experiments.plots import plot_sweep

    plot_sweep(
        [t for t, _ in ranked],
        [stats(rs, "metric") for _, rs in ranked],
        sweep.metric,
        out / "sweep.png",
    )
