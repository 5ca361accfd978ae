"""Sweeps: a sweep's settings, its trials, and what one trial does; the tables at the end.

This module knows nothing of Ray (the search and the scheduling are Tune's, in
:mod:`patrolrl.integrations.ray_tune`) nor of the sweep file (its schema is
:mod:`patrolrl.experiments.sweep_schema`):

- :class:`Sweep` is a checked ``SWEEP.yaml``: ``base`` settings, ``grid`` values, ``random``
  distributions (``loguniform``, ``uniform``, ``randint``, ``choice``), ``seeds``, the
  ``search`` (``basic`` or ``optuna``), the ``scheduler`` (``none``, ``asha`` or ``pbt``)
  and the ``metric``.
- A :class:`Trial` is one configuration the search drew: its swept settings and seed.
- :func:`run_trial` trains one trial's run directory (resuming it if it exists), reporting
  every logged row through a callback, then evaluates it against the attackers it trained
  on and writes ``result.json``. Under PBT it trains in pieces and hands over each piece's
  end (:func:`snapshot_run`); a trial that continues another's state takes it with
  :func:`adopt_run`.
- :func:`write_summary` writes ``sweep.csv``, ``sweep.md`` and ``sweep.png``.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from patrolrl.errors import PatrolError
from patrolrl.fileio import atomic_write_text
from patrolrl.game.attackers import attacker_names
from patrolrl.instances import Instance, check_deadline_mode, generate_instance, load_instance
from patrolrl.training.config import TrainConfig

INSTANCE_KEYS = {"vertices", "instance_seed", "instance", "deadlines", "topology"}
ALIASES = {"steps": "total_steps"}
RESULT = "result.json"
# What a PBT snapshot of a run keeps: enough to continue it (not its TensorBoard events).
SNAPSHOT_FILES = ("config.json", "instance.json", "status.json", "checkpoint.msgpack")


def metric_names() -> list[str]:
    return ["return/worst", "return/mean", "normalized/min"] + [
        f"return/{m}" for m in attacker_names()
    ]


@dataclass(frozen=True)
class Sweep:
    base: dict[str, Any]
    grid: dict[str, list[Any]]
    random: dict[str, dict[str, Any]]  # setting -> {KIND: ARGS}
    samples: int
    seeds: list[int]
    metric: str
    episodes: int = 1000
    search: str = "basic"
    scheduler: str = "none"
    pbt: dict[str, Any] = field(default_factory=dict)  # interval, quantile, resample, synch
    reference: tuple[float, ...] | None = None
    sample_seed: int = 0
    source: dict[str, Any] = field(default_factory=dict)

    @property
    def swept(self) -> list[str]:
        """The settings the search sets: the grid's, then the random ones."""
        return list(self.grid) + list(self.random)

    def trial_count(self) -> int:
        """How many trials the search runs."""
        if self.search == "optuna":
            return self.samples
        return (
            math.prod(len(v) for v in self.grid.values()) * max(self.samples, 1) * len(self.seeds)
        )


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


def _plain(v: Any) -> Any:
    """A drawn value as plain Python (a search may give NumPy scalars)."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    return v


def trial_from_config(sweep: Sweep, name: str, config: dict[str, Any]) -> Trial:
    """The trial of a configuration the search drew (the swept settings and ``seed``)."""
    return Trial(name, {k: _plain(config[k]) for k in sweep.swept}, int(config["seed"]))


def candidates(sweep: Sweep) -> dict[str, list[Any]]:
    """The values of each swept setting that stand for all it may take: the grid's, the
    choices, and the bounds of a range."""
    out = {k: list(v) for k, v in sweep.grid.items()}
    for key, dist in sweep.random.items():
        kind, args = next(iter(dist.items()))
        out[key] = list(args) if kind == "choice" else [args[0], args[1] - (kind == "randint")]
    return out


def max_steps(sweep: Sweep) -> int:
    """The largest training budget (env steps) among the sweep's trials."""
    values = candidates(sweep)
    settings = [{}] + [{k: v} for k in ("steps", "total_steps") for v in values.get(k, [])]
    trials = [Trial("budget", s, sweep.seeds[0]) for s in settings]
    return max(trial_config(sweep, t)[0].total_steps for t in trials)


def trial_config(sweep: Sweep, trial: Trial, source: str = "sweep") -> tuple[TrainConfig, dict]:
    """``(train config, instance options)`` of a trial."""
    merged = {**sweep.base, **trial.settings}
    settings = {ALIASES.get(k, k): v for k, v in merged.items() if k not in INSTANCE_KEYS}
    instance = {k: v for k, v in merged.items() if k in INSTANCE_KEYS}
    settings["seed"] = trial.seed
    return TrainConfig.from_dict(settings, source=f"{source}: {trial.group}"), instance


def trial_instance(options: dict[str, Any], source: str = "sweep") -> Instance:
    """The instance of a trial's instance options: ``instance`` (a file or map name) or
    ``vertices`` (generated), with ``instance_seed``, ``deadlines`` and ``topology``."""
    key = "instance" if "instance" in options else "vertices"
    try:
        seed = int(options.get("instance_seed", 0))
        if "instance" in options:
            mode = check_deadline_mode(options.get("deadlines", "scaled"), "deadlines")
            return load_instance(options["instance"], seed=seed, deadlines=mode)
        topology = options.get("topology", "delaunay")
        return generate_instance(int(options.get("vertices", 10)), seed, topology)
    except PatrolError as exc:
        raise PatrolError(f"{source}: {key}: {exc}") from None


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


def row_metric(sweep: Sweep, row: dict[str, float]) -> float:
    """The sweep's metric from a logged training row (its per-model returns)."""
    returns = {
        m: row[f"return/{m}"]
        for m in attacker_names()
        if f"return/{m}" in row and not math.isnan(row[f"return/{m}"])
    }
    return metric_value(sweep.metric, returns, sweep.reference)


Report = Callable[[dict[str, float]], None]


def run_trial(
    sweep: Sweep,
    trial: Trial,
    trial_dir: Path,
    report: Report | None = None,
    show_progress: bool = False,
    pause_every: int | None = None,
    on_pause: Callable[[dict[str, float], Path], None] | None = None,
) -> dict[str, Any]:
    """Train (or resume) and evaluate one trial in ``trial_dir``; writes ``result.json``.

    With ``pause_every`` (env steps), training stops that often with a checkpoint, and the
    row it stopped at goes to ``on_pause`` with the run directory instead of ``report``."""
    from patrolrl.experiments.evaluate import evaluate
    from patrolrl.patrollers import get_patroller
    from patrolrl.training.factories import env_params_for
    from patrolrl.training.run import train_run

    done = trial_dir / RESULT
    if done.exists():
        return json.loads(done.read_text())
    t0 = time.perf_counter()
    config, inst_opts = trial_config(sweep, trial)
    inst = trial_instance(inst_opts)
    run_dir = trial_dir / "run"
    while not _finished(run_dir):
        stop = _steps_done(run_dir) + pause_every if pause_every else None
        # the row a pause stops at goes to on_pause (with the run), not to report
        held = stop if stop is not None and stop < config.total_steps else math.inf

        def on_log(row: dict[str, float], held: float = held) -> None:
            if report is not None and row["env_steps"] < held:
                metric = row_metric(sweep, row)
                report({"metric": metric, "env_steps": row["env_steps"], "final": False})

        part = train_run(
            config,
            inst,
            run_dir,
            resume=(run_dir / "config.json").exists(),
            show_progress=show_progress,
            command=f"patrolrl sweep ({trial.name})",
            stop_after_steps=stop,
            on_log=on_log,
        )
        if not part.finished and on_pause is not None:
            metric = row_metric(sweep, part.last_metrics) if part.last_metrics else float("nan")
            on_pause(
                {"metric": metric, "env_steps": float(part.env_steps), "final": False}, run_dir
            )
    spec = get_patroller(run_dir)
    params = env_params_for(config, inst)
    models = [m for m, w in zip(attacker_names(), model_weights(config), strict=True) if w > 0]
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


def _status(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "status.json"
    return json.loads(path.read_text()) if path.exists() else {}


def _finished(run_dir: Path) -> bool:
    return bool(_status(run_dir).get("finished"))


def _steps_done(run_dir: Path) -> int:
    """The env steps a resume of ``run_dir`` starts from (its checkpoint's)."""
    if not (run_dir / "checkpoint.msgpack").exists():
        return 0
    return int(_status(run_dir).get("env_steps", 0))


def snapshot_run(run_dir: Path, dest: Path, trial: str) -> None:
    """Copy what continues ``run_dir`` (config, instance, status, checkpoint, metrics) to
    ``dest/run``, and which trial's run it is to ``dest/origin.json``."""
    target = dest / "run"
    target.mkdir(parents=True, exist_ok=True)
    for name in (*SNAPSHOT_FILES, "metrics.csv"):
        if (run_dir / name).exists():
            shutil.copy2(run_dir / name, target / name)
    origin = {"trial": trial, "env_steps": _steps_done(target)}
    atomic_write_text(dest / "origin.json", json.dumps(origin) + "\n")


def snapshot_origin(snapshot: Path) -> dict[str, Any]:
    """``{"trial", "env_steps"}`` of a snapshot: whose run it holds, and how far it got."""
    return json.loads((snapshot / "origin.json").read_text())


def adopt_run(
    run_dir: Path, snapshot: Path, config: TrainConfig, command: str | None = None
) -> None:
    """Make ``run_dir`` the run saved in ``snapshot`` (by :func:`snapshot_run`), going on
    under ``config`` (and ``command``, else the run's own): how a PBT trial continues the
    state it was given with its new settings. The settings that shape the networks or the
    game must not differ."""
    source = snapshot / "run"
    if not all((source / name).exists() for name in SNAPSHOT_FILES):
        raise PatrolError(f"{snapshot}: not a snapshot of a run")
    if run_dir.exists():
        shutil.rmtree(run_dir)
    shutil.copytree(source, run_dir)
    saved = json.loads((run_dir / "config.json").read_text())
    saved.update(config=config.to_dict(), command=command or saved.get("command"))
    atomic_write_text(run_dir / "config.json", json.dumps(saved, indent=1) + "\n")


def stopped_record(sweep: Sweep, trial: Trial, trial_dir: Path, last: dict[str, Any]) -> None:
    """Write ``result.json`` for a trial the scheduler stopped early: its last reported metric
    (nothing when the trial wrote its own)."""
    path = trial_dir / RESULT
    if path.exists():
        return
    record = {
        "trial": trial.name,
        "settings": trial.settings,
        "seed": trial.seed,
        "metric": float(last.get("metric", float("nan"))),
        "mean": float("nan"),
        "worst": float("nan"),
        "returns": {},
        "wall_seconds": float(last.get("time_total_s", 0.0)),
        "run_dir": str(trial_dir / "run"),
        "status": "stopped",
    }
    atomic_write_text(path, json.dumps(record, indent=1) + "\n")


def read_results(out: Path, names: list[str]) -> list[dict[str, Any]]:
    """The ``result.json`` of each named trial under ``out/trials`` that has one."""
    paths = [out / "trials" / n / RESULT for n in names]
    return [json.loads(p.read_text()) for p in paths if p.exists()]


def model_weights(config: TrainConfig) -> np.ndarray:
    """The weight of each attacker model in a config's games, as the trainer reads them."""
    from patrolrl.training.curriculum import DRSetting

    return np.asarray(DRSetting.from_config(config).base_weights)


def write_summary(out: Path, sweep: Sweep, results: list[dict[str, Any]]) -> None:
    """``sweep.csv`` (a row per trial), ``sweep.md`` (best settings first, mean ± sd over
    seeds) and ``sweep.png``."""
    keys = sweep.swept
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
