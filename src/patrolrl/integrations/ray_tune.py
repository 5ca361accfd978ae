"""Sweeps on Ray Tune: a :class:`~patrolrl.experiments.sweep.Sweep` in Tune's own terms.

The search space is Tune's (:func:`search_space`: ``tune.grid_search`` for the grid and the
seeds, ``tune.loguniform``, ``tune.uniform``, ``tune.randint`` and ``tune.choice`` for the
random settings), searched by Tune's basic variant generator (every grid combination times
``samples`` draws, the draws shared by the grid and the seeds) or by Optuna
(``search: optuna``), and scheduled by ASHA or by population-based training
(``scheduler: asha`` or ``pbt``).

The same command runs on a laptop (a local Ray, started here) and on a cluster
(``address``). Each Tune trial trains its run directory under ``OUT/trials/TRIAL_ID/run``
and reports its metric at every logged row, then evaluates against the attackers it trained
on. Under PBT it also hands Tune a snapshot of its run at every ``pbt.interval`` steps, and
a trial PBT restarts from another's snapshot goes on from that run under its new settings.
An interrupted sweep resumes with Tune's restore (``Tuner.restore``): the searcher's state
and the unfinished trials, each from its run's last checkpoint. A trial runs in the Ray
worker of one that ended (Tune's ``reuse_actors``), so only the first trials pay for a
worker's start and JAX's import. Ray is an optional extra: ``pip install -e ".[ray]"``.
"""

from __future__ import annotations

import contextlib
import functools
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from patrolrl.errors import PatrolError
from patrolrl.experiments.sweep import (
    RESULT,
    Sweep,
    adopt_run,
    max_steps,
    read_results,
    run_trial,
    snapshot_origin,
    snapshot_run,
    trial_config,
    trial_from_config,
)
from patrolrl.progress import progress_bar

INSTALL_HINT = 'patrolrl sweep needs Ray Tune: pip install -e ".[ray]" (or pip install "ray[tune]")'
OPTUNA_HINT = 'search optuna needs Optuna: pip install -e ".[ray]" (or pip install optuna)'
EXPERIMENT = "tune"  # Tune's records: OUT/ray/tune


def require_ray(sweep: Sweep | None = None) -> None:
    """Raise a one-line error with the install command when Ray Tune (or the search that
    ``sweep`` asks for) is missing."""
    try:
        import ray  # noqa: F401
        from ray import tune  # noqa: F401
    except ImportError:
        raise PatrolError(INSTALL_HINT) from None
    if sweep is not None and sweep.search == "optuna":
        try:
            import optuna  # noqa: F401
        except ImportError:
            raise PatrolError(OPTUNA_HINT) from None


def start_ray(address: str | None, num_cpus: int | None = None) -> bool:
    """Connect to the Ray cluster at ``address``, or start a local one with ``num_cpus``
    (default: every core), unless Ray is running already. Whether it connected (a caller
    that did shuts Ray down after its work; one that found Ray running leaves it be)."""
    import ray

    if ray.is_initialized():
        return False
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
    return True


def prepare_worker() -> None:
    """What a Ray worker does before patrolrl's work: the compilation cache, as the CLI."""
    from patrolrl.cache import cache_enabled_by_default, enable_compile_cache

    if cache_enabled_by_default():
        enable_compile_cache()


def search_space(sweep: Sweep) -> dict[str, Any]:
    """The sweep's ``param_space`` for Tune: a grid search per grid setting and over the
    seeds, a Tune distribution per random setting (the one seed, under Optuna)."""
    from ray import tune

    space: dict[str, Any] = {k: tune.grid_search(list(v)) for k, v in sweep.grid.items()}
    space.update({k: _domain(*next(iter(d.items()))) for k, d in sweep.random.items()})
    space["seed"] = sweep.seeds[0] if sweep.search == "optuna" else tune.grid_search(sweep.seeds)
    return space


def _domain(kind: str, args: list[Any]) -> Any:
    """The Tune distribution of a random setting."""
    from ray import tune

    make = {"loguniform": tune.loguniform, "uniform": tune.uniform, "randint": tune.randint}
    return tune.choice(list(args)) if kind == "choice" else make[kind](*args)


def clip_to_bounds(bounds: dict[str, tuple[float, float]], config: dict) -> dict:
    """PBT's new settings, kept within their ranges (its perturbations multiply by 0.8 or
    1.2, which could leave them)."""
    for key, (low, high) in bounds.items():
        if key in config:
            value = min(max(config[key], low), high)
            config[key] = int(round(value)) if isinstance(config[key], int) else float(value)
    return config


def _scheduler(sweep: Sweep, max_t: int) -> Any:
    if sweep.scheduler == "asha":
        from ray.tune.schedulers import ASHAScheduler

        return ASHAScheduler(time_attr="env_steps", grace_period=1, reduction_factor=2, max_t=max_t)
    if sweep.scheduler == "pbt":
        from ray.tune.schedulers import PopulationBasedTraining

        mutations: dict[str, Any] = {}
        bounds: dict[str, tuple[float, float]] = {}
        for key, dist in sweep.random.items():
            kind, args = next(iter(dist.items()))
            if kind == "choice":
                mutations[key] = list(args)  # PBT moves to a neighbouring choice
                continue
            mutations[key] = _domain(kind, args)
            bounds[key] = (args[0], args[1] - 1) if kind == "randint" else (args[0], args[1])
        return PopulationBasedTraining(
            time_attr="env_steps",
            perturbation_interval=pbt_interval(sweep, max_t),
            hyperparam_mutations=mutations,
            quantile_fraction=sweep.pbt["quantile"],
            resample_probability=sweep.pbt["resample"],
            synch=sweep.pbt.get("synch", False),
            custom_explore_fn=functools.partial(clip_to_bounds, bounds),
        )
    return None


def pbt_interval(sweep: Sweep, max_t: int) -> int:
    """Env steps between PBT's decisions: ``pbt.interval``, or a quarter of the budget."""
    return int(sweep.pbt.get("interval") or max(1, max_t // 4))


def _trainable(config: dict[str, Any], sweep: Sweep, out: str, pause_every: int) -> None:
    """One Tune trial (runs in a Ray worker)."""
    from ray import tune

    prepare_worker()
    name = tune.get_context().get_trial_id()
    trial = trial_from_config(sweep, name, config)
    trial_dir = Path(out) / "trials" / name
    if sweep.scheduler != "pbt":
        run_trial(sweep, trial, trial_dir, report=tune.report)
        return
    checkpoint = tune.get_checkpoint()
    if checkpoint is not None and not (trial_dir / RESULT).exists():
        # PBT's: this trial's own or a better one's, to go on from
        with checkpoint.as_directory() as folder:
            origin = snapshot_origin(Path(folder))
            command = None  # its own snapshot: the run's command stays
            if origin["trial"] != name:
                command = (
                    f"patrolrl sweep ({name}, continued by PBT from {origin['trial']} at "
                    f"{origin['env_steps']} steps)"
                )
            train_config, _ = trial_config(sweep, trial)
            adopt_run(trial_dir / "run", Path(folder), train_config, command)

    def hand_over(metrics: dict[str, float], run_dir: Path) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            snapshot_run(run_dir, Path(tmp), name)
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(tmp))

    run_trial(
        sweep, trial, trial_dir, report=tune.report, pause_every=pause_every, on_pause=hand_over
    )


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    address: str | None = None,
    workers: int | None = None,
    show_progress: bool = True,
    resume: bool = False,
) -> list[dict[str, Any]]:
    """Run ``sweep`` on Ray Tune (``resume``: restore the interrupted one in ``out``); the
    results of its trials, in Tune's order."""
    require_ray(sweep)
    import ray
    from ray import tune

    from patrolrl.integrations import ray_tune_callback as callback

    out = Path(out).resolve()
    # PBT's snapshots make Tune save its state often, and warn that it does, every time
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    cpus = os.cpu_count() or 1
    concurrent = workers or (None if address else cpus)
    started = start_ray(address, max(cpus, concurrent or 1))
    max_t = max_steps(sweep)
    trainable = tune.with_resources(
        tune.with_parameters(
            _trainable, sweep=sweep, out=str(out), pause_every=pbt_interval(sweep, max_t)
        ),
        # The cores a trial may use: Ray caps each worker's threads at its share.
        {"cpu": max(1, cpus // (concurrent or cpus)) if not address else 1},
    )
    path = out / "ray" / EXPERIMENT
    if resume and tune.Tuner.can_restore(str(path)):
        tuner = tune.Tuner.restore(
            str(path),
            trainable,
            resume_unfinished=True,
            resume_errored=True,
            param_space=search_space(sweep),
        )
    else:
        shutil.rmtree(path, ignore_errors=True)  # an earlier start that Tune cannot restore
        tuner = _new_tuner(sweep, out, trainable, concurrent, max_t)
    with progress_bar(show_progress) as bar:
        done = len(list((out / "trials").glob("*/result.json")))
        callback.LIVE[str(out)] = (
            bar,
            bar.add_task("sweep", total=sweep.trial_count(), completed=done),
        )
        try:
            with contextlib.redirect_stdout(sys.stderr):  # Tune's own report; stdout is ours
                grid = tuner.fit()
        finally:
            callback.LIVE.pop(str(out), None)
            if started:  # a Ray the caller had started (a notebook's, a cluster) stays up
                ray.shutdown()
    # the trials' ids, in Tune's order (a result's metrics may be another trial's, that PBT
    # cloned, so the ids come from Tune's records of the trials)
    trials = sorted(tune.ExperimentAnalysis(str(path)).trials, key=_created)
    names = [t.trial_id for t in trials]
    for r in grid:
        if r.error is not None:
            name = next((n for n in names if Path(r.path).name.startswith(f"_trainable_{n}_")), "")
            raise PatrolError(f"sweep: trial {name} failed: {_last_line(r.error)}")
    results = read_results(out, names)
    if len(results) < sweep.trial_count():
        raise KeyboardInterrupt  # Tune stopped before every trial ended: --resume goes on
    return results


def _new_tuner(sweep: Sweep, out: Path, trainable: Any, concurrent: int | None, max_t: int) -> Any:
    from ray import tune

    from patrolrl.integrations.ray_tune_callback import SweepCallback

    if sweep.search == "optuna":
        from ray.tune.search.optuna import OptunaSearch

        search: Any = OptunaSearch(seed=sweep.sample_seed)
    else:
        from ray.tune.search.basic_variant import BasicVariantGenerator

        # each draw is crossed with the grid and the seeds (as trials of one setting)
        search = BasicVariantGenerator(constant_grid_search=True, random_state=sweep.sample_seed)
    return tune.Tuner(
        trainable,
        param_space=search_space(sweep),
        tune_config=tune.TuneConfig(
            metric="metric",
            mode="max",
            search_alg=search,
            scheduler=_scheduler(sweep, max_t),
            num_samples=max(sweep.samples, 1),
            max_concurrent_trials=concurrent,
            reuse_actors=True,
        ),
        run_config=tune.RunConfig(
            name=EXPERIMENT,
            storage_path=str(out / "ray"),
            verbose=0,
            callbacks=[SweepCallback(sweep, str(out))],
            failure_config=tune.FailureConfig(max_failures=1),
            checkpoint_config=tune.CheckpointConfig(num_to_keep=3),
        ),
    )


def _created(trial: Any) -> int:
    """Where Tune created a trial in the sweep: its tag's number (``3_lr=0.001,...``)."""
    head = str(trial.experiment_tag).split("_", 1)[0]
    return int(head) if head.isdigit() else 0


def _last_line(error: BaseException) -> str:
    """An error from a worker as one line: its last (Ray prints the traceback above it)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__
