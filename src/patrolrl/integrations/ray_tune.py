"""Sweeps on Ray Tune: each trial of a :mod:`patrolrl.experiments.sweep` is a Tune trial.

The same command runs on a laptop (a local Ray, started here) and on a cluster
(``address``). Each trial trains its run directory under ``OUT/trials/NAME/run`` and reports
its metric to Tune at every logged row, then evaluates against the six attackers; an ASHA
scheduler may stop weak trials early. Trials that finished (``result.json``) are not
submitted again, so an interrupted sweep resumes with the unfinished ones, each from its
run's last checkpoint. Ray is an optional extra: ``pip install -e ".[ray]"``.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from pathlib import Path
from typing import Any

from patrolrl.errors import PatrolError
from patrolrl.experiments.sweep import RESULT, Sweep, Trial, expand, run_trial
from patrolrl.progress import progress_bar

INSTALL_HINT = 'patrolrl sweep needs Ray Tune: pip install -e ".[ray]" (or pip install "ray[tune]")'


def require_ray() -> None:
    """Raise a one-line error with the install command when Ray Tune is missing."""
    try:
        import ray  # noqa: F401
        from ray import tune  # noqa: F401
    except ImportError:
        raise PatrolError(INSTALL_HINT) from None


def start_ray(address: str | None, num_cpus: int | None = None) -> None:
    """Connect to the Ray cluster at ``address``, or start a local one with ``num_cpus``
    (default: every core), unless Ray is running already."""
    import ray

    if ray.is_initialized():
        return
    # A local Ray runs its workers at niceness 15; trials are this command's main work,
    # and niced they lose their cores to anything else running (twice the wall time).
    os.environ.setdefault("RAY_worker_niceness", "0")
    ray.init(
        address=address,
        num_cpus=None if address else (num_cpus or os.cpu_count()),
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
    )


def prepare_worker() -> None:
    """What a Ray worker does before patrolrl's work: the compilation cache, as the CLI."""
    from patrolrl.cache import cache_enabled_by_default, enable_compile_cache

    if cache_enabled_by_default():
        enable_compile_cache()


def _trainable(config: dict[str, Any], sweep: Sweep, out: str, trials: dict[str, Trial]) -> None:
    """One Tune trial (runs in a Ray worker)."""
    from ray import tune

    prepare_worker()
    trial = trials[config["trial"]]
    run_trial(sweep, trial, Path(out) / "trials" / trial.name, report=tune.report)


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    address: str | None = None,
    workers: int | None = None,
    show_progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every unfinished trial of ``sweep`` on Ray Tune; the results of all trials."""
    out = Path(out).resolve()
    trials = expand(sweep)
    todo = [t for t in trials if not (out / "trials" / t.name / RESULT).exists()]
    if todo:
        _fit(sweep, out, todo, address, workers, show_progress)
    results = []
    for t in trials:
        path = out / "trials" / t.name / RESULT
        if path.exists():
            results.append(json.loads(path.read_text()))
    return results


def _fit(
    sweep: Sweep,
    out: Path,
    todo: list[Trial],
    address: str | None,
    workers: int | None,
    show_progress: bool,
) -> None:
    require_ray()
    import ray
    from ray import tune

    cpus = os.cpu_count() or 1
    concurrent = workers or (None if address else cpus)
    start_ray(address, max(cpus, concurrent or 1))
    scheduler = None
    if sweep.scheduler == "asha":
        from ray.tune.schedulers import ASHAScheduler

        scheduler = ASHAScheduler(
            time_attr="env_steps",
            grace_period=1,
            reduction_factor=2,
            max_t=max(_steps(sweep, t) for t in todo),
        )
    with progress_bar(show_progress) as bar:
        task = bar.add_task("sweep", total=len(todo))

        class Progress(tune.Callback):
            def on_trial_complete(self, iteration, trials, trial, **info):  # noqa: ANN001
                bar.update(task, advance=1)

            def on_trial_error(self, iteration, trials, trial, **info):  # noqa: ANN001
                bar.update(task, advance=1)

        trainable = tune.with_resources(
            tune.with_parameters(
                _trainable, sweep=sweep, out=str(out), trials={t.name: t for t in todo}
            ),
            # The cores a trial may use: Ray caps each worker's threads at its share.
            {"cpu": max(1, cpus // (concurrent or cpus)) if not address else 1},
        )
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search([t.name for t in todo])},
            tune_config=tune.TuneConfig(
                metric="metric",
                mode="max",
                scheduler=scheduler,
                max_concurrent_trials=concurrent,
            ),
            run_config=tune.RunConfig(
                name="tune",
                storage_path=str(out / "ray"),
                verbose=0,
                callbacks=[Progress()],
                failure_config=tune.FailureConfig(max_failures=1),
            ),
        )
        with contextlib.redirect_stdout(sys.stderr):  # Tune's own report; stdout is ours
            grid = tuner.fit()
    ray.shutdown()
    stopped = {r.config["trial"]: r for r in grid if r.config}
    for t in todo:
        path = out / "trials" / t.name / RESULT
        result = stopped.get(t.name)
        if path.exists() or result is None:
            continue
        if result.error is not None:
            raise PatrolError(f"sweep: trial {t.name} ({t.group}) failed: {result.error}")
        # Stopped early by the scheduler: record its last reported metric.
        metric = float((result.metrics or {}).get("metric", float("nan")))
        record = {
            "trial": t.name,
            "settings": t.settings,
            "seed": t.seed,
            "metric": metric,
            "mean": float("nan"),
            "worst": float("nan"),
            "returns": {},
            "wall_seconds": float((result.metrics or {}).get("time_total_s", 0.0)),
            "run_dir": str(out / "trials" / t.name / "run"),
            "status": "stopped",
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(record, indent=1) + "\n")


def _steps(sweep: Sweep, trial: Trial) -> int:
    from patrolrl.experiments.sweep import trial_config

    return trial_config(sweep, trial)[0].total_steps
