"""The suite's hooks and fixtures: the compilation cache, the order of the files, the
per-test JAX report, Ctrl-C handling and the run's cost at its end (``cpu_clock``). The game
kit the tests import is ``support.py``; this module imports no JAX at its top, so xdist's
controller starts the workers at once."""

from __future__ import annotations

import json
import os
import shutil
import signal
import tempfile
from collections import Counter
from pathlib import Path

import cpu_clock
import pytest
import xla_flags

from patrolrl.cache import cache_enabled_by_default, enable_compile_cache


@pytest.fixture
def load_trace():
    def _load(path):
        return json.loads(Path(path).read_text())

    return _load


# Commands run in-process here, without the watchdog; tests/test_watchdog.py turns it on.
os.environ.setdefault("PATROLRL_WATCHDOG", "0")

# A suite started in the background by a script (``pytest &``, nohup) ignores SIGINT, and a
# command it starts inherits that, so the tests that press Ctrl-C on one would wait on it
# forever. Handled (not ignored) here, it is back to its default in every command started.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
_CACHE_ROOT = pytest.StashKey[str]()
_START = pytest.StashKey[cpu_clock.Reading]()
_RAY_ROOT = pytest.StashKey[str]()


def pytest_configure(config):
    """One compilation cache for the whole run: both workers, every in-process command and
    every subprocess share it, so a program that several tests build (a tiny training, an
    evaluation) compiles once. It starts empty and goes at the end, as does the folder of the
    Ray sessions the tests start (``RAY_TMPDIR``, unless set), so the suite stays hermetic
    (tests/test_cache.py checks the cache itself in folders of its own);
    ``PATROLRL_NO_CACHE=1`` runs the suite without the cache.

    xdist's controller runs no test, so it does not load JAX (which takes seconds before it
    can start the workers): only the processes that run tests do."""
    if not hasattr(config, "workerinput"):
        config.stash[_START] = cpu_clock.Reading.now()
        if "RAY_TMPDIR" not in os.environ:
            # The Ray clusters the tests start keep their sessions (logs, sockets) in a folder
            # of the run's, removed at its end. Short: a Unix socket's path has at most 107
            # bytes, and Ray's go five levels below it.
            short = "/tmp" if os.path.isdir("/tmp") else None
            config.stash[_RAY_ROOT] = os.environ["RAY_TMPDIR"] = tempfile.mkdtemp(
                prefix="patrolrl-ray-", dir=short
            )
    xla_flags.set_flags(lambda key, ask: _remembered(config, key, ask))  # before any JAX
    runs_tests = hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", 0)
    if runs_tests and config.getoption("jax_report"):
        import jax

        jax.monitoring.register_event_duration_secs_listener(_on_jax_event)
    if not cache_enabled_by_default():
        return
    if not hasattr(config, "workerinput"):  # the controller (or the only process) makes it
        folder = tempfile.mkdtemp(prefix="patrolrl-test-cache-")
        os.environ["PATROLRL_CACHE_DIR"] = os.path.join(folder, "jax")
        os.environ["PATROLRL_NO_EXPORT"] = "1"  # most programs here are built once
        config.stash[_CACHE_ROOT] = folder
    if runs_tests:
        enable_compile_cache(os.environ["PATROLRL_CACHE_DIR"])


def _remembered(config: pytest.Config, key: str, ask) -> bool:
    """``ask()``, kept in pytest's cache under ``key`` (none with ``-p no:cacheprovider``)."""
    cache = getattr(config, "cache", None)
    name = f"patrolrl/xla_flags/{key}"
    known = None if cache is None else cache.get(name, None)
    if known is None:
        known = bool(ask())
        if cache is not None:
            cache.set(name, known)
    return known


# Each test file's seconds in a whole run (``pytest --store-durations`` writes them): the
# order in which the two workers take the files, the longest first.
DURATIONS = Path(__file__).resolve().parent / "durations.json"
UNKNOWN_SLOW_SECONDS = 10.0  # a file not in it: this much per slow test


def _durations() -> dict[str, float]:
    return json.loads(DURATIONS.read_text()) if DURATIONS.exists() else {}


def pytest_addoption(parser):
    parser.addoption(
        "--store-durations",
        action="store_true",
        help=f"write each test file's seconds to {DURATIONS.name} (the order of the files)",
    )
    parser.addoption(
        "--jax-report",
        metavar="FILE",
        help="write each test's seconds of JAX tracing, lowering and XLA compiling to FILE (JSON)",
    )


# JAX's own timers (jax.monitoring), summed per test for --jax-report, in each worker.
JAX_EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
    "/jax/core/compile/backend_compile_duration": "compile",
    "/jax/compilation_cache/compile_time_saved_sec": "compile_saved_by_cache",
}
_JAX_NOW: dict[str, Counter] = {}  # the running test's sums, under its node id
_CPU_START: dict[str, float] = {}  # the CPU seconds at its setup
_COMPILED_NOW: dict[str, dict[str, list]] = {}  # its XLA compiles, by function: [seconds, n]


def _on_jax_event(event: str, seconds: float, fun_name: str = "?", **_: object) -> None:
    if event not in JAX_EVENTS:
        return
    for sums in _JAX_NOW.values():
        sums[JAX_EVENTS[event]] += seconds
        sums["programs"] += JAX_EVENTS[event] == "compile"  # each XLA compile, a program
    if JAX_EVENTS[event] == "compile":
        for by_name in _COMPILED_NOW.values():
            entry = by_name.setdefault(fun_name, [0.0, 0])
            entry[0] += seconds
            entry[1] += 1


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """With --jax-report: time JAX's work from the test's setup to its teardown, and count the
    CPU seconds spent meanwhile (by the worker and the processes it started that ended): on
    two busy cores a test's wall time is partly its neighbour's, its CPU time is its own."""
    report = item.config.getoption("jax_report")
    if report:
        _JAX_NOW.clear()
        _JAX_NOW[item.nodeid] = Counter()
        _COMPILED_NOW.clear()
        _COMPILED_NOW[item.nodeid] = {}
        _CPU_START[item.nodeid] = cpu_clock.cpu_seconds()
    yield
    _CPU_START.clear()
    _JAX_NOW.clear()
    _COMPILED_NOW.clear()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """The sums ride on the teardown's report, which xdist hands to the controller."""
    outcome = yield
    if call.when == "teardown" and item.nodeid in _JAX_NOW:
        _JAX_NOW[item.nodeid]["cpu"] = cpu_clock.cpu_seconds() - _CPU_START[item.nodeid]
        properties = outcome.get_result().user_properties
        properties.append(("jax", dict(_JAX_NOW[item.nodeid])))
        properties.append(("compiled", dict(_COMPILED_NOW.get(item.nodeid, {}))))


def pytest_collection_modifyitems(config, items):
    """The longest files first (by :data:`DURATIONS`): the two workers take whole files, so a
    long file left for last would run alone at the end. ``--no-loadscope-reorder`` (the
    options in pyproject.toml) keeps this order; xdist's own puts the files with most tests
    first."""
    known = _durations()
    slow = Counter(item.path for item in items if item.get_closest_marker("slow"))

    def seconds(item):
        name = item.path.name
        return known[name] if name in known else UNKNOWN_SLOW_SECONDS * slow[item.path]

    items.sort(key=lambda item: -seconds(item))  # stable: a file's tests stay in order


_TESTS: dict[str, Counter] = {}  # the controller's seconds per test (and JAX's part)
_TEST_COMPILED: dict[str, dict[str, list]] = {}  # each test's compiles: {function: [s, n]}
_COMPILED: dict[str, list[float]] = {}  # each function's compiles: [seconds, programs, tests]


def pytest_runtest_logreport(report):
    """Each test's seconds (setup, call and teardown), as reported, with JAX's part of them:
    for --store-durations (summed per file) and --jax-report."""
    test = _TESTS.setdefault(report.nodeid, Counter())
    test["seconds"] += report.duration
    for name, sums in report.user_properties:
        if name == "jax":
            test.update(sums)
        elif name == "compiled":
            _TEST_COMPILED[report.nodeid] = sums
            for fun, (seconds, programs) in sums.items():
                entry = _COMPILED.setdefault(fun, [0.0, 0, 0])
                entry[0] += seconds
                entry[1] += programs
                entry[2] += 1


def pytest_sessionfinish(session):
    config = session.config
    if config.getoption("store_durations") and not hasattr(config, "workerinput"):
        known = _durations()
        files: Counter = Counter()
        for nodeid, test in _TESTS.items():
            files[Path(nodeid.split("::")[0]).name] += test["seconds"]
        known.update({name: round(t, 1) for name, t in files.items()})  # a subset: merged
        ordered = dict(sorted(known.items(), key=lambda kv: -kv[1]))
        DURATIONS.write_text(json.dumps(ordered, indent=1) + "\n")
    report = config.getoption("jax_report")
    if report and not hasattr(config, "workerinput"):
        _write_jax_report(Path(report))


def _write_jax_report(path: Path) -> None:
    """Totals, then each test (the most compiling first), in seconds, with the functions it
    compiled (``functions``: [seconds, programs], the most compiling first), then each
    compiled function's name with its compiles' seconds, programs and tests (the most
    compiling first): a function compiled in many tests is a program the tests could share."""
    keys = ["seconds", "cpu", *JAX_EVENTS.values(), "programs"]
    tests = {
        name: {k: round(sums[k], 3) for k in keys}
        for name, sums in sorted(_TESTS.items(), key=lambda kv: -kv[1]["compile"])
    }
    total = {k: round(sum(t[k] for t in tests.values()), 3) for k in keys}
    for name, test in tests.items():
        compiled = sorted(_TEST_COMPILED.get(name, {}).items(), key=lambda kv: -kv[1][0])
        test["functions"] = {fun: [round(s, 3), n] for fun, (s, n) in compiled}
    functions = {
        name: {"compile": round(seconds, 3), "programs": programs, "tests": count}
        for name, (seconds, programs, count) in sorted(_COMPILED.items(), key=lambda kv: -kv[1][0])
    }
    report = {"total": total, "tests": tests, "functions": functions}
    path.write_text(json.dumps(report, indent=1) + "\n")


def pytest_terminal_summary(terminalreporter, config):
    """The run's wall time, CPU seconds and the host's steal (``cpu_clock``), in one line."""
    start = config.stash.get(_START, None)
    if start is not None:
        terminalreporter.write_line(cpu_clock.summary(start))


def pytest_unconfigure(config):
    for key in (_CACHE_ROOT, _RAY_ROOT):
        folder = config.stash.get(key, None)
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
