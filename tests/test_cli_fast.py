"""The command line answers --help and cheap mistakes without importing JAX; --steps rounds up
to whole updates and says so; plain progress lines where no bar shows; evaluate --episodes
auto; every patroller named in --help and in the error."""

from __future__ import annotations

import io
import json
import re
import subprocess
import sys
import textwrap

import pytest

from patrolrl.cli.common import ATTACKER_MODELS, PATROLLER_NAMES, ZOO_RULES
from patrolrl.cli.main import COMMANDS, load_command, main
from patrolrl.training.logger import Stage, TextProgress

# Runs the CLI on each argv of ARGVS in a fresh interpreter, then reports whether JAX was
# imported. With STUB, the package's own __init__ is skipped (an empty package stands for
# it), which checks the CLI's modules alone.
PROBE = textwrap.dedent(
    """
    import importlib.util, json, sys, types
    if STUB:
        spec = importlib.util.find_spec("patrolrl")
        pkg = types.ModuleType("patrolrl")
        pkg.__path__ = list(spec.submodule_search_locations)
        sys.modules["patrolrl"] = pkg
    from patrolrl.cli.main import main
    codes = []
    for argv in ARGVS:
        try:
            codes.append(main(argv))
        except SystemExit as exc:
            codes.append(exc.code)
    print(json.dumps({"codes": codes, "jax": "jax" in sys.modules}), file=sys.stderr)
    """
)

HELPS = [
    ["--help"],
    ["evaluate", "--help"],
    ["train", "--help"],
    ["reproduce", "table1", "--help"],
    ["reproduce", "ablation", "--help"],
    ["plot", "--help"],
]
CHEAP_ERRORS = [
    (["evaluate", "--attacker", "XYZ"], "--attacker"),
    (["evaluate", "--patroller", "nobody"], "--patroller"),
    (["evaluate", "--instance", "missing.json"], "--instance: missing.json: no such file"),
    (["evaluate", "--instance", "atlantis"], "--instance: atlantis"),
    (["evaluate", "--episodes", "abc"], "--episodes"),
    (["evaluate", "--deadlines", "late"], "--deadlines"),
    (["train", "--vertices", "4", "--attacker", "FOO", "--out", "x"], "--attacker"),
    (["train", "--resume", "/nonexistent/run"], "--resume: /nonexistent/run: not a run"),
    (["train", "--attacker", "MIA+FOO", "--out", "x"], "'FOO'"),
    (["train", "--dr-mode", "fast", "--out", "x"], "--dr-mode"),
    (["train", "--policy", "cnn", "--out", "x"], "--policy"),
    (["train", "--instance", "missing.json", "--out", "x"], "--instance: missing.json"),
    (["train", "--steps", "0", "--out", "x"], "--steps"),
    (["train", "--progress-every", "0", "--out", "x"], "--progress-every"),
]


def _probe(argvs, stub):
    code = f"STUB = {stub!r}\nARGVS = {argvs!r}\n" + PROBE
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    *lines, last = done.stderr.strip().splitlines()
    return json.loads(last), lines, done.stdout


def test_the_cli_modules_answer_help_and_cheap_errors_without_jax():
    report, lines, out = _probe(HELPS + [argv for argv, _ in CHEAP_ERRORS], stub=True)
    assert not report["jax"]
    assert report["codes"] == [0] * len(HELPS) + [2] * len(CHEAP_ERRORS)
    assert "Usage: patrolrl evaluate" in out and "Usage: patrolrl train" in out
    assert len(lines) == len(CHEAP_ERRORS)  # one line each, no traceback
    for line, (_, needle) in zip(lines, CHEAP_ERRORS, strict=True):
        assert line.startswith("patrolrl: error: ") and needle in line, line


def test_help_and_cheap_errors_import_no_jax():
    report, _, _ = _probe(HELPS + [argv for argv, _ in CHEAP_ERRORS[:3]], stub=False)
    assert report["codes"] == [0] * len(HELPS) + [2] * 3
    assert not report["jax"]


def test_the_light_lists_are_the_real_ones():
    from patrolrl.game.attackers import attacker_names
    from patrolrl.patrollers import DISPLAY_NAMES, get_patroller

    assert tuple(attacker_names()[: len(ATTACKER_MODELS)]) == ATTACKER_MODELS
    from patrolrl.adversaries.zoo import ZOO

    assert ZOO_RULES == tuple(n for n, (_, fn) in ZOO.items() if fn is not None)
    assert set(PATROLLER_NAMES) == {*DISPLAY_NAMES, "pretrained"}
    for name in PATROLLER_NAMES:
        assert get_patroller(name).name
    # `patrolrl --help` lists each command with its own line of help.
    for name, (_, short) in COMMANDS.items():
        real = load_command(name)
        assert " ".join((real.short_help or real.help).split("\n\n")[0].split()) == short, name


def test_evaluate_names_every_patroller(capsys):
    assert main(["evaluate", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.replace("│", " ").split())
    for name in PATROLLER_NAMES:
        assert name in out
    assert main(["evaluate", "--patroller", "nobody"]) == 2
    err = capsys.readouterr().err
    assert all(name in err for name in PATROLLER_NAMES) and "run directory" in err


TINY = {"num_envs": 8, "num_steps": 16, "num_minibatches": 2, "update_epochs": 1, "horizon": 40}


@pytest.mark.slow
def test_steps_round_up_to_whole_updates_and_progress_lines(tmp_path, capsys):
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps(TINY))
    run_dir = tmp_path / "run"
    argv = ["train", "--vertices", "4", "--attacker", "MIA", "--steps", "500"]
    argv += ["--config", str(cfg), "--out", str(run_dir), "--progress-every", "0.001"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "--steps 500 rounds up to 512, a whole number of updates of 128 steps" in err
    assert json.loads((run_dir / "config.json").read_text())["config"]["total_steps"] == 512
    assert (run_dir / "metrics.csv").read_text().splitlines()[-1].split(",")[0] == "512.0"
    # stderr is not a terminal here: plain lines instead of the bar.
    lines = [ln for ln in err.splitlines() if ln.startswith("training run:")]
    assert lines, err
    assert re.match(
        r"training run: [\d,]+ of 512 steps \(\d+%\), [\d,]+ steps/s, return ", lines[0]
    )
    assert "ETA" in lines[0]


def test_text_progress_stages_and_eta(tmp_path):
    now = [0.0]
    out = io.StringIO()
    lines = TextProgress(every=10.0, stream=out, clock=lambda: now[0])
    a, b, c = (tmp_path / n for n in "abc")
    lines.plan(
        [
            Stage("training the specialists", frozenset({a.resolve(), b.resolve()}), 2000),
            Stage("training c", frozenset({c.resolve()}), 1000),
            Stage("evaluation", evaluation=True),
        ]
    )
    lines.start_run(a, 1000)
    lines.start_run(b, 1000)
    assert out.getvalue() == "stage 1 of 3: training the specialists; trainings left: 3,000 steps\n"
    for t, steps in ((1.0, 100), (11.0, 200), (12.0, 300), (22.0, 400)):
        now[0] = t
        lines.update_run(a, steps, 1.5)
        lines.update_run(b, steps, 2.5)
    got = out.getvalue().splitlines()[1:]
    # From the first update: (800 - 200) steps in 21 s; 1,200 of 2,000 left; 1,000 after.
    assert got[-1] == (
        "stage 1 of 3, training 2 runs: 800 of 2,000 steps (40%), 29 steps/s, lowest return "
        "1.50, ETA 42s; all trainings 1m17s"
    )
    lines.end_run(a)
    lines.end_run(b)
    lines.start_run(c, 1000)
    assert (
        out.getvalue()
        .splitlines()[-1]
        .startswith("stage 2 of 3: training c; trainings left: 1,000 steps, about 35s")
    )
    lines.end_run(c)
    now[0] = 40.0
    lines.task("evaluating x vs MIA", 10, 40, "games", started=30.0)
    assert out.getvalue().splitlines()[-2:] == [
        "stage 3 of 3: evaluation; no training left",
        "stage 3 of 3, evaluating x vs MIA: 10 of 40 games, 10s, ETA 30s",
    ]


def _evaluate(capsys, *extra):
    argv = ["evaluate", "--vertices", "5", "--instance-seed", "1", "--attacker", "MIA,PA"]
    assert main([*argv, "--json", "--no-progress", *extra]) == 0
    out, err = capsys.readouterr()
    return json.loads(out), err


def test_evaluate_auto_batches_until_the_tolerance_the_cap_or_the_time(capsys):
    fixed, _ = _evaluate(capsys, "--episodes", "16", "--seed", "3")
    # A cell's first batch is the fixed evaluation of as many games.
    one, _ = _evaluate(capsys, "--batch", "16", "--max-episodes", "16", "--seed", "3")
    assert one == fixed
    capped, err = _evaluate(capsys, "--batch", "16", "--max-episodes", "48", "--tolerance", "0")
    for cell in capped:
        assert cell["episodes"] == 48 or cell["stderr"] == 0
    assert "stopped at the time budget" not in err
    # The time budget stops every cell after its first batch.
    quick, err = _evaluate(capsys, "--batch", "16", "--tolerance", "0", "--time-budget", "1e-9")
    assert [c["episodes"] for c in quick] == [16, 16]
    assert "stopped at the time budget" in err


def test_run_options_name_each_run_once_unless_a_name_may_repeat(tmp_path):
    from patrolrl.cli.common import parse_runs
    from patrolrl.errors import PatrolError

    a, b = tmp_path / "a", tmp_path / "b"
    for run in (a, b):
        run.mkdir()
        (run / "config.json").write_text("{}")
    assert parse_runs([f"x={a}", f"y={b}"]) == {"x": a, "y": b}
    with pytest.raises(PatrolError, match="'x' is given twice"):
        parse_runs([f"x={a}", f"x={b}"])  # one name, one row: the second would hide the first
    assert parse_runs([f"x={a}", f"x={b}"], repeat=True) == {"x": [a, b]}
    with pytest.raises(PatrolError, match="not a run directory"):
        parse_runs([f"x={tmp_path / 'nowhere'}"])
