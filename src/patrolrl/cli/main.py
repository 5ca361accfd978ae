"""The `patrolrl` command line: entry point, command tree and one-line error handling.

The commands' modules are imported when their command runs, not before: ``patrolrl --help``
lists them from :data:`COMMANDS` without importing any, and a command's ``--help`` imports
only its own module, which imports nothing heavy at its top (see :mod:`.common`).
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable
from typing import Any

import typer
from typer.core import TyperCommand, TyperGroup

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

# Every command, in the order of `patrolrl --help`: its module and its line of help (the
# first line of its docstring or its group's help; tests/test_cli_fast.py keeps them equal).
COMMANDS: dict[str, tuple[str, str]] = {
    "evaluate": (
        "patrolrl.cli.evaluate_cmd",
        "Mean return (with standard error) of a patroller or a team against each attacker model.",
    ),
    "train": (
        "patrolrl.cli.train_cmd",
        "Train a patroller with Clipped PPO; Ctrl-C saves a checkpoint, --resume continues.",
    ),
    "replay": (
        "patrolrl.cli.replay_cmd",
        "Record games of a patroller and write a self-contained HTML player (or GIF/MP4/JSON).",
    ),
    "exploit": (
        "patrolrl.cli.exploit_cmd",
        "Train a best-response attacker against PATROLLER and compare it with the six models.",
    ),
    "robust": (
        "patrolrl.cli.robust_cmd",
        "PSRO (double oracle): train a patroller that is hard to exploit.",
    ),
    "sweep": (
        "patrolrl.cli.sweep_cmd",
        "Train and evaluate every trial of SWEEP.yaml on Ray Tune.",
    ),
    "generalize": (
        "patrolrl.cli.generalize_cmd",
        "Train one GNN patroller on --train and evaluate it zero-shot on every --test instance.",
    ),
    "instance": ("patrolrl.cli.instance_cmd", "Create, convert and inspect instances."),
    "plot": ("patrolrl.cli.plot_cmd", "Figures from training runs."),
    "reproduce": ("patrolrl.cli.reproduce_cmd", "Reproduce the paper's tables and figures."),
}


def load_command(name: str) -> Any:
    """The click command of ``name``, its module imported now."""
    module = importlib.import_module(COMMANDS[name][0])
    sub = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    if name == "evaluate":
        sub.command("evaluate")(module.evaluate)
    elif name == "instance":
        sub.add_typer(module.app, name="instance")
    else:
        module.register(sub)
    return typer.main.get_group(sub).commands[name]


class _LazyCommand(TyperCommand):
    """A command listed by its name and help; its module is imported when it runs (or shows
    its own help), and the real command parses its arguments."""

    def __init__(self, name: str, short_help: str, load: Callable[[str], Any]) -> None:
        super().__init__(name=name, help=short_help, short_help=short_help)
        self._load = load
        self._real: Any = None

    def real(self) -> Any:
        if self._real is None:
            self._real = self._load(self.name)
        return self._real

    def make_context(self, info_name: Any, args: Any, parent: Any = None, **extra: Any) -> Any:
        return self.real().make_context(info_name, args, parent=parent, **extra)


class LazyGroup(TyperGroup):
    """The root group: the commands of :data:`COMMANDS`, each loaded when it runs."""

    def __init__(self, **attrs: Any) -> None:
        super().__init__(**attrs)
        for name, (_, short_help) in COMMANDS.items():
            if name not in self.commands:
                self.commands[name] = _LazyCommand(name, short_help, load_command)

    def list_commands(self, ctx: Any) -> list[str]:
        return list(self.commands)


app = typer.Typer(
    name="patrolrl",
    help="Adversarial graph patrolling with deep reinforcement learning.",
    cls=LazyGroup,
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
    from patrolrl.cache import cache_enabled_by_default

    if not no_cache and cache_enabled_by_default():
        _compile_cache()


def _compile_cache() -> None:
    """Turn on JAX's persistent compilation cache (:mod:`patrolrl.cache`) without importing
    JAX: before JAX is imported, through the variables it reads its settings from."""
    from patrolrl.cache import cache_dir, enable_compile_cache

    if "jax" in sys.modules:
        enable_compile_cache()
        return
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # the cache stays off, as enable_compile_cache leaves it
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(folder)
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; bad input gives one line on stderr and exit status 2."""
    set_argv(sys.argv[1:] if argv is None else argv)
    try:
        return _run(argv)
    finally:
        from patrolrl import watchdog

        watchdog.stop()  # a command's watchdog ends with it


def _run(argv: list[str] | None) -> int:
    """:func:`main`'s command and its exit status."""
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
