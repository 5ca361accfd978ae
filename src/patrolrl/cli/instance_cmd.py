"""`patrolrl instance ...`: generate, convert, show and list instances."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from patrolrl.cli.common import output_path, print_json, stderr
from patrolrl.errors import PatrolError
from patrolrl.instances import (
    example_maps,
    generate_instance,
    load_graph_map,
    load_instance,
    map_path,
)

app = typer.Typer(help="Create, convert and inspect instances.", no_args_is_help=True)


@app.command("new")
def new(
    vertices: int = typer.Option(10, "--vertices", "-k", help="Number of vertices K."),
    seed: int = typer.Option(0, "--seed", help="Seed of the instance."),
    topology: str = typer.Option("delaunay", "--topology", help="delaunay or complete."),
    out: Path = typer.Option(..., "--out", help="Where to write the JSON instance."),
) -> None:
    """Generate a random instance (SPEC section 1) and write it as JSON."""
    inst = generate_instance(vertices, seed, topology)  # type: ignore[arg-type]
    inst.save(output_path(out, "--out"))
    stderr(f"wrote {out} ({inst.num_vertices} vertices, {inst.edges.shape[0]} edges)")


@app.command("convert")
def convert(
    graph: str = typer.Argument(..., help="A patrolling_sim .graph file or a bundled map name."),
    seed: int = typer.Option(
        0, "--seed", help="Seed for values, attack times, subset, preference."
    ),
    out: Path = typer.Option(..., "--out", help="Where to write the JSON instance."),
) -> None:
    """Turn a patrolling_sim .graph map into a JSON instance, drawing its attributes."""
    if Path(graph).suffix == ".graph" or Path(graph).exists():
        inst = load_graph_map(graph, seed=seed)
    elif graph in example_maps():
        inst = load_graph_map(map_path(graph), seed=seed, name=f"{graph}-seed{seed}")
    else:
        raise PatrolError(f"{graph}: no such file, and not an example map")
    inst.save(output_path(out, "--out"))
    stderr(f"wrote {out} ({inst.num_vertices} vertices, {inst.edges.shape[0]} edges)")


@app.command("show")
def show(
    instance: str = typer.Argument(..., help="A .json instance, a .graph map or a map name."),
    seed: int = typer.Option(0, "--seed", help="Seed for a .graph map's attributes."),
    plot: Path | None = typer.Option(None, "--plot", help="Also draw the graph to this PNG."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Summarize an instance, and optionally draw it."""
    inst = load_instance(instance, seed=seed)
    summary = inst.summary()
    if as_json:
        print_json(summary)
    else:
        table = Table(title=f"instance {inst.name}", show_header=False)
        for key, value in summary.items():
            if isinstance(value, float):
                value = f"{value:.3f}"
            elif isinstance(value, list):
                value = ", ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in value)
            table.add_row(key, str(value))
        Console().print(table)
    if plot is not None:
        from patrolrl.game.viewer import plot_instance

        plot_instance(inst, str(output_path(plot, "--plot")))
        stderr(f"wrote {plot}")


@app.command("maps")
def maps() -> None:
    """List the bundled example maps (patrolling_sim, BSD licence)."""
    for name in example_maps():
        inst = load_graph_map(map_path(name))
        typer.echo(f"{name:18s} {inst.num_vertices:3d} vertices  {inst.edges.shape[0]:3d} edges")
