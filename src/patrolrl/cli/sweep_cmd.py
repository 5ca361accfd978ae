"""`patrolrl sweep`: a grid or random search of training settings, on Ray Tune."""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer
from rich.console import Console

from patrolrl.cli.common import print_json, stderr
from patrolrl.errors import PatrolError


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
    from patrolrl.experiments.sweep import load_sweep, write_summary
    from patrolrl.integrations.ray_tune import require_ray, run_sweep

    if workers is not None and workers < 1:
        raise PatrolError(f"--workers: must be >= 1, got {workers}")
    sw = load_sweep(spec)
    saved = out / "sweep.json"
    if saved.exists():
        if not resume:
            raise PatrolError(f"--out: {out} already holds a sweep; use --resume")
        if json.loads(saved.read_text())["spec"] != sw.source:
            raise PatrolError(f"--resume: {spec} differs from the sweep in {out}")
    elif resume and out.exists() and any(out.iterdir()):
        raise PatrolError(f"--resume: {out} holds no sweep")
    if out.exists() and not out.is_dir():
        raise PatrolError(f"--out: {out} is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    saved.write_text(json.dumps({"spec": sw.source, "file": str(spec)}, indent=1) + "\n")
    t0 = time.perf_counter()
    from patrolrl.experiments.sweep import RESULT, expand

    if any(not (out / "trials" / t.name / RESULT).exists() for t in expand(sw)):
        require_ray()
    results = run_sweep(sw, out, address=address, workers=workers, show_progress=progress)
    write_summary(out, sw, results)
    wall = time.perf_counter() - t0
    if as_json:
        print_json(results)
        return
    Console().print((out / "sweep.md").read_text())
    stderr(f"{len(results)} trials in {out} ({wall:.0f} s)")


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep)
