"""`patrolrl replay`: record games and write them as an HTML player, a GIF, an MP4 or JSON."""

from __future__ import annotations

from pathlib import Path

import typer

from patrolrl.cli.common import (
    DEADLINES_HELP,
    INSTANCE_HELP,
    INSTANCE_SEED_HELP,
    PATROLLERS_HELP,
    VERTICES_HELP,
    check_positive,
    output_path,
    resolve_game,
    stderr,
    team_label,
)
from patrolrl.errors import PatrolError

FORMATS = (".html", ".gif", ".mp4", ".json")


def replay(
    patroller: str = typer.Option(
        "mip",
        "--patroller",
        help="mip, random, hcr, cyclic, pretrained, or a training run directory.",
    ),
    patrollers: int | None = typer.Option(None, "--patrollers", help=PATROLLERS_HELP),
    attacker: str = typer.Option(
        "dr", "--attacker", help="MIA, AIA, MISA, SIA, MVA, PA, a comma list, or dr (all six)."
    ),
    instance: str | None = typer.Option(None, "--instance", help=INSTANCE_HELP),
    vertices: int | None = typer.Option(None, "--vertices", help=VERTICES_HELP),
    instance_seed: int = typer.Option(0, "--instance-seed", help=INSTANCE_SEED_HELP),
    deadlines: str = typer.Option("scaled", "--deadlines", help=DEADLINES_HELP),
    seed: int = typer.Option(0, "--seed", help="Seed of the games."),
    games: int = typer.Option(1, "--games", help="Number of games to record."),
    greedy: bool = typer.Option(
        False, "--greedy", help="Learned patrollers: play the most likely action."
    ),
    horizon: int = typer.Option(1000, "--horizon", help="H, transitions before truncation."),
    fps: int = typer.Option(12, "--fps", help="GIF/MP4: frames per second."),
    seconds: float = typer.Option(
        12.0, "--seconds-per-game", help="GIF/MP4: length of each game on screen."
    ),
    out: Path = typer.Option(
        ..., "--out", help="FILE.html (player), FILE.gif, FILE.mp4, or FILE.json (the recording)."
    ),
) -> None:
    """Record games of a patroller and write a self-contained HTML player (or GIF/MP4/JSON)."""
    from patrolrl.experiments.record import record_games
    from patrolrl.fileio import atomic_write_text
    from patrolrl.game.env import attacker_weights

    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise PatrolError(f"--out: {out}: give a file ending in {', '.join(FORMATS)}")
    check_positive(games, "--games")
    check_positive(horizon, "--horizon")
    check_positive(fps, "--fps")
    if not seconds > 0:
        raise PatrolError(f"--seconds-per-game: must be > 0, got {seconds}")
    try:
        attacker_weights(attacker)
    except PatrolError as exc:
        raise PatrolError(f"--attacker: {exc}") from None
    output_path(out, "--out")
    spec, inst, params = resolve_game(
        patroller,
        greedy,
        instance,
        vertices,
        instance_seed,
        deadlines,
        attacker,
        horizon=horizon,
        patrollers=patrollers,
    )
    name = team_label(spec.name, params.patrollers)
    recording = record_games(
        spec.act, params, inst, games, seed, patroller_name=name, attacker=attacker
    )
    if suffix == ".html":
        from patrolrl.game.replay import write_html

        write_html(recording, out)
    elif suffix == ".json":
        import json

        atomic_write_text(out, json.dumps(recording) + "\n")
    else:
        from patrolrl.game.animation import write_animation

        write_animation(recording, out, fps=fps, seconds_per_game=seconds)
    caps = [g["captures"] for g in recording["games"]]
    stderr(
        f"wrote {out}: {games} game(s) of {name} on {inst.name}, "
        f"captures {', '.join(map(str, caps))}"
    )


def register(app: typer.Typer) -> None:
    app.command("replay")(replay)
