"""`patrolrl sweep`: a search of training settings on Ray Tune (grid, random, Optuna; ASHA, PBT).

``OUT/sweep.json`` holds the sweep as given, and once it has ended the trials it ran. A
folder whose sweep started a trial takes only ``--resume`` with the same YAML; one whose
sweep never started a trial (it failed first) takes any new sweep.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

import typer
from rich.console import Console

from patrolrl.cli.common import print_json, stderr
from patrolrl.errors import PatrolError


def _previous(out: Path) -> dict[str, Any] | None:
    """The sweep recorded in ``out`` if it started a trial (``None`` if none did)."""
    saved = out / "sweep.json"
    if not saved.exists():
        return None
    trials = out / "trials"
    if not (trials.is_dir() and any(trials.iterdir())):
        return None
    return json.loads(saved.read_text())


def sweep(
    spec: Path = typer.Argument(..., help="SWEEP.yaml: base, grid, random, seeds, metric."),
    out: Path = typer.Option(..., "--out", help="Directory for the trials and sweep.csv."),
    address: str | None = typer.Option(
        None, "--address", help="An existing Ray cluster (e.g. ray://head:10001); default: local."
    ),
    workers: int | None = typer.Option(
        None, "--workers", help="Trials at once (default: one per core of a local Ray)."
    ),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted sweep."),
    as_json: bool = typer.Option(False, "--json", help="Print the trials' results as JSON."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
) -> None:
    """Train and evaluate every trial of SWEEP.yaml on Ray Tune.

    Writes sweep.csv (a row per trial), sweep.md (best settings first, mean ± sd over seeds)
    and sweep.png; see docs/sweeps.md for the YAML."""
    try:
        from patrolrl.experiments.sweep_schema import load_sweep
    except ImportError:  # pydantic comes with Ray Tune
        from patrolrl.integrations.ray_tune import INSTALL_HINT

        raise PatrolError(INSTALL_HINT) from None
    from patrolrl.experiments.sweep import read_results, write_summary
    from patrolrl.integrations.ray_tune import require_ray, run_sweep

    if workers is not None and workers < 1:
        raise PatrolError(f"--workers: must be >= 1, got {workers}")
    sw = load_sweep(spec)
    if out.exists() and not out.is_dir():
        raise PatrolError(f"--out: {out} is not a directory")
    saved = out / "sweep.json"
    before = _previous(out)
    if before is not None:
        if not resume:
            raise PatrolError(
                f"--out: {out} already holds a sweep that started; use --resume to continue "
                "it, or another --out"
            )
        if before["spec"] != sw.source:
            raise PatrolError(f"--resume: {spec} differs from the sweep in {out}")
    elif resume and out.exists() and any(out.iterdir()) and not saved.exists():
        raise PatrolError(f"--resume: {out} holds no sweep")
    finished = before is not None and "trials" in before
    if not finished:
        require_ray(sw)
    if before is None:  # nothing started here: what an earlier failed start left goes
        shutil.rmtree(out / "ray", ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    record = {"spec": sw.source, "file": str(spec)}
    saved.write_text(json.dumps(record, indent=1) + "\n")
    t0 = time.perf_counter()
    if finished:
        assert before is not None
        results = read_results(out, before["trials"])
    else:
        try:
            results = run_sweep(
                sw,
                out,
                address=address,
                workers=workers,
                show_progress=progress,
                resume=before is not None,
            )
        except KeyboardInterrupt:
            stderr(f"sweep interrupted: patrolrl sweep {spec} --out {out} --resume goes on")
            raise
    record["trials"] = [r["trial"] for r in results]
    saved.write_text(json.dumps(record, indent=1) + "\n")
    write_summary(out, sw, results)
    wall = time.perf_counter() - t0
    if as_json:
        print_json(results)
        return
    Console().print((out / "sweep.md").read_text())
    stderr(f"{len(results)} trials in {out} ({wall:.0f} s)")


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep)
