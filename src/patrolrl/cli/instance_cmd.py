"""`patrolrl instance ...`: generate, convert, show and list instances."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from patrolrl.cli.common import DEADLINES_HELP, output_path, print_json, stderr
from patrolrl.errors import PatrolError
from patrolrl.instances import (
    check_deadline_mode,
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
    deadlines: str = typer.Option("scaled", "--deadlines", help=DEADLINES_HELP),
    out: Path = typer.Option(..., "--out", help="Where to write the JSON instance."),
) -> None:
    """Turn a patrolling_sim .graph map into a JSON instance, drawing its attributes."""
    mode = check_deadline_mode(deadlines)
    if Path(graph).suffix == ".graph" or Path(graph).exists():
        inst = load_graph_map(graph, seed=seed, deadlines=mode)
    elif graph in example_maps():
        inst = load_graph_map(
            map_path(graph), seed=seed, name=f"{graph}-seed{seed}", deadlines=mode
        )
    else:
        raise PatrolError(f"{graph}: no such file, and not an example map")
    inst.save(output_path(out, "--out"))
    stderr(
        f"wrote {out} ({inst.num_vertices} vertices, {inst.edges.shape[0]} edges, "
        f"m = {inst.mean_distance:.1f}, deadlines {_numbers(inst.deadlines.tolist())})"
    )


def _numbers(values: list) -> str:
    return ", ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in values)


LABELS = {
    "mean_distance": "m (mean distance)",
    "sure_win_vertices": "share of vertices where a watching attacker surely wins",
}


@app.command("show")
def show(
    instance: str = typer.Argument(..., help="A .json instance, a .graph map or a map name."),
    seed: int = typer.Option(0, "--seed", help="Seed for a .graph map's attributes."),
    deadlines: str = typer.Option("scaled", "--deadlines", help=DEADLINES_HELP),
    plot: Path | None = typer.Option(None, "--plot", help="Also draw the graph to this PNG."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Summarize an instance (m, deadlines, attack times, ...), and optionally draw it."""
    inst = load_instance(instance, seed=seed, deadlines=check_deadline_mode(deadlines))
    summary = inst.summary()
    if as_json:
        print_json(summary)
    else:
        table = Table(title=f"instance {inst.name}", show_header=False)
        for key, value in summary.items():
            if isinstance(value, float):
                value = f"{value:.3f}"
            elif isinstance(value, list):
                value = _numbers(value)
            table.add_row(LABELS.get(key, key), str(value))
        Console().print(table)
    if plot is not None:
        from patrolrl.game.viewer import plot_instance

        plot_instance(inst, str(output_path(plot, "--plot")))
        stderr(f"wrote {plot}")


app.command("info", help="The same as `show`: m, deadlines, attack times and more.")(show)


@app.command("maps")
def maps(
    deadlines: str = typer.Option("scaled", "--deadlines", help=DEADLINES_HELP),
) -> None:
    """List the bundled example maps (patrolling_sim, BSD licence), with m and the deadlines."""
    mode = check_deadline_mode(deadlines)
    table = Table(title="bundled maps (attributes of seed 0)")
    for col in ("map", "vertices", "edges", "m", "deadlines", "attack times"):
        table.add_column(col, justify="left" if col == "map" else "right")
    for name in example_maps():
        inst = load_graph_map(map_path(name), deadlines=mode)
        a = inst.attack_times
        table.add_row(
            name,
            str(inst.num_vertices),
            str(inst.edges.shape[0]),
            f"{inst.mean_distance:.1f}",
            _numbers(inst.deadlines.tolist()),
            f"{a.min():.4g}-{a.max():.4g}",
        )
    Console(width=120).print(table)
