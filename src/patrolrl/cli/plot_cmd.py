"""`patrolrl plot curves`: learning curves of training runs."""

from __future__ import annotations

from pathlib import Path

import typer

from patrolrl.cli.common import output_path, stderr

app = typer.Typer(help="Figures from training runs.", no_args_is_help=True)


@app.command("curves")
def curves(
    run_dirs: list[Path] = typer.Argument(..., help="Run directories."),
    out: Path = typer.Option(..., "--out", help="PNG file to write."),
    smoothing: float = typer.Option(0.9, "--smoothing", help="EMA weight in [0, 1)."),
    per_model: bool = typer.Option(
        True, "--per-model/--no-per-model", help="Per-model lines for DR runs."
    ),
) -> None:
    """Return against env steps and wall time, one line per run (per-model lines for DR runs)."""
    from patrolrl.errors import PatrolError
    from patrolrl.experiments.plots import plot_curves

    if not 0 <= smoothing < 1:
        raise PatrolError(f"--smoothing: must be in [0, 1), got {smoothing}")
    plot_curves(run_dirs, output_path(out, "--out"), per_model=per_model, smoothing=smoothing)
    stderr(f"wrote {out}")


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="plot")
