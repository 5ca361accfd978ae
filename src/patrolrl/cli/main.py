"""The `patrolrl` command line: entry point, command tree and one-line error handling."""

from __future__ import annotations

import sys

import typer

from patrolrl.cli import (
    evaluate_cmd,
    exploit_cmd,
    generalize_cmd,
    instance_cmd,
    plot_cmd,
    replay_cmd,
    reproduce_cmd,
    robust_cmd,
    sweep_cmd,
    train_cmd,
)
from patrolrl.cli.common import set_argv
from patrolrl.errors import PatrolError


def _click_exceptions(name: str) -> tuple[type[BaseException], ...]:
    """The exception class ``name`` from Typer's bundled click and from click, where present."""
    found = []
    for module in ("typer._click.exceptions", "click.exceptions"):
        try:
            mod = __import__(module, fromlist=[name])
        except ImportError:
            continue
        if hasattr(mod, name):
            found.append(getattr(mod, name))
    return tuple(found)


_NO_ARGS = _click_exceptions("NoArgsIsHelpError")
_USAGE = _click_exceptions("UsageError")
_ABORT = _click_exceptions("Abort")
_EXIT = _click_exceptions("Exit")

app = typer.Typer(
    name="patrolrl",
    help="Adversarial graph patrolling with deep reinforcement learning.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _options(
    no_cache: bool = typer.Option(
        False,
        "--no-cache",
        help="Do not use the compilation cache (PATROLRL_CACHE_DIR, default "
        "~/.cache/patrolrl/jax); PATROLRL_NO_CACHE=1 does the same.",
    ),
) -> None:
    """Adversarial graph patrolling with deep reinforcement learning."""
    from patrolrl.cache import cache_enabled_by_default, enable_compile_cache

    if not no_cache and cache_enabled_by_default():
        enable_compile_cache()


app.add_typer(instance_cmd.app, name="instance")
app.command("evaluate")(evaluate_cmd.evaluate)


for _module in (
    train_cmd,
    plot_cmd,
    reproduce_cmd,
    replay_cmd,
    exploit_cmd,
    robust_cmd,
    sweep_cmd,
    generalize_cmd,
):
    _module.register(app)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; bad input gives one line on stderr and exit status 2."""
    set_argv(sys.argv[1:] if argv is None else argv)
    try:
        # Without standalone mode, click returns the code of a typer.Exit instead of raising.
        code = app(args=argv, prog_name="patrolrl", standalone_mode=False)
    except _NO_ARGS as exc:
        exc.show()  # type: ignore[attr-defined]
        return 0
    except _USAGE as exc:
        message = " ".join(exc.format_message().split())  # type: ignore[attr-defined]
        print(f"patrolrl: error: {message}", file=sys.stderr)
        return 2
    except PatrolError as exc:
        print(f"patrolrl: error: {exc}", file=sys.stderr)
        return 2
    except (*_ABORT, KeyboardInterrupt):
        print("patrolrl: interrupted", file=sys.stderr)
        return 130
    except _EXIT as exc:
        return int(getattr(exc, "exit_code", 0))
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
