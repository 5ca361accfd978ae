"""Training metrics: one CSV row per update, mirrored to TensorBoard event files; and plain
progress lines where no progress bar shows.

Per-model metrics are arrays over attacker models; they become columns such as
``return/MIA``. On resume, rows past the checkpoint are dropped so the CSV stays consistent.

:class:`TextProgress` prints a line every few seconds (steps, steps/s, return, ETA) for the
runs being logged and the evaluations being played, for logs without a terminal (nohup, CI,
a batch job), where the rich bar is silent. The command line turns it on
(:func:`text_progress_lines`); a library user who wants it does the same.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

# PPO's losses and statistics of an update (ppo.ppo_objective's), in every trainer's columns
LOSSES = ("loss", "actor_loss", "value_loss", "entropy", "approx_kl", "clip_frac")
SCALARS = (
    "env_steps",
    "wall_time",
    "sps",
    "mean_return",
    "episodes",
    *LOSSES,
    "distill_loss",
    "distill_share",
)
# the worst-case curriculum within priority's (training.curriculum.favourite_statistics)
FAVOURITES = ("priority_worst_first_catch", "priority_top_weight")
PER_MODEL = {
    "model_return": "return",
    "model_captures": "captures",
    "model_first_catch": "first_catch",
    "model_length": "length",
    "model_episodes": "episodes",
    "model_step_share": "step_share",
    "model_weight": "weight",
}


def columns(models: list[str]) -> list[str]:
    cols = list(SCALARS)
    for prefix in PER_MODEL.values():
        cols += [f"{prefix}/{m}" for m in models]
    return cols


def flatten(metrics: dict[str, Any], models: list[str], present: np.ndarray) -> dict[str, float]:
    """A CSV row from an update's metrics; models the run never plays are left out."""
    row: dict[str, float] = {}
    for key in (*SCALARS, *FAVOURITES):
        if key in metrics:
            row[key] = float(metrics[key])
    for key, prefix in PER_MODEL.items():
        values = np.asarray(metrics[key])
        for i, m in enumerate(models):
            if present[i]:
                v = float(values[i])
                if (
                    key in ("model_return", "model_captures", "model_first_catch", "model_length")
                    and metrics["model_episodes"][i] == 0
                ):
                    v = math.nan
                row[f"{prefix}/{m}"] = v
    return row


def per_model(row: dict[str, float], key: str, played: list[str]) -> dict[str, float]:
    """``key/<MODEL>`` of a :func:`flatten` row for each model of ``played`` that a game of
    this update finished against (the others hold NaN, or nothing)."""
    values = {m: row.get(f"{key}/{m}", math.nan) for m in played}
    return {m: v for m, v in values.items() if not math.isnan(v)}


def lowest_first_catch(row: dict[str, float], played: list[str]) -> str:
    """The progress line's note of the model whose first attack this update's finished games
    caught least often (``first_catch/<MODEL>`` of a :func:`flatten` row), so a model the
    curriculum starves shows while the run trains; empty with one model or none finished."""
    shares = per_model(row, "first_catch", played)
    if len(played) < 2 or not shares:
        return ""
    worst = min(shares, key=shares.__getitem__)
    return f"  first catch {shares[worst]:.2f} ({worst}, the lowest)"


def _summary_writer_class():
    """tensorboardX's ``SummaryWriter``, imported without torch.

    tensorboardX imports torch when it is installed (as the ``bench`` extra installs it),
    only to accept torch tensors, which patrolrl never passes; that import costs about 1.5 s
    of every run's start. Unless torch is loaded already, it is hidden for the duration of
    the import (and importable again afterwards).
    """
    if "torch" in sys.modules:
        from tensorboardX import SummaryWriter

        return SummaryWriter
    sys.modules["torch"] = None  # type: ignore[assignment]
    try:
        from tensorboardX import SummaryWriter
    finally:
        del sys.modules["torch"]
    return SummaryWriter


def duration(seconds: float) -> str:
    """``seconds`` as ``1h05m``, ``3m20s`` or ``42s``."""
    s = max(0, int(round(seconds)))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


@dataclass
class Stage:
    """One stage of an experiment's plan (:meth:`TextProgress.plan`): a training of the runs
    ``runs`` (their directories) of ``steps`` env steps in all, or (``evaluation``) games."""

    label: str
    runs: frozenset[Path] = frozenset()
    steps: int = 0
    evaluation: bool = False

    def left(self) -> int:
        """Its steps, or 0 once every run of it has finished (written its policy)."""
        if self.runs and all((r / "policy.msgpack").exists() for r in self.runs):
            return 0
        return self.steps


@dataclass
class _Run:
    label: str
    total: int
    steps: int
    mean_return: float = math.nan
    first: tuple[float, int] | None = None  # (time, steps) of its first update, compiled

    def rate(self, now: float) -> float:
        if self.first is None or now <= self.first[0]:
            return 0.0
        return (self.steps - self.first[1]) / (now - self.first[0])


@dataclass
class TextProgress:
    """Plain progress lines on ``stream`` (default: the current stderr), at most one every
    ``every`` seconds: for the runs being trained (:meth:`start_run`, :meth:`update_run`,
    :meth:`end_run`; a group of runs trained together is one line) and for evaluations
    (:meth:`task`). With a :meth:`plan` of stages, the lines say which stage of how many and
    the time left for the trainings of the stages to come."""

    every: float = 30.0
    stream: TextIO | None = None
    clock: Callable[[], float] = time.monotonic
    runs: dict[Path, _Run] = field(default_factory=dict)
    stages: list[Stage] = field(default_factory=list)
    stage: int = -1
    _last: float = field(default=0.0)
    _rate: float | None = None  # the last measured training rate, steps/s, for later stages

    def __post_init__(self) -> None:
        self._last = self.clock()

    def emit(self, line: str) -> None:
        print(line, file=self.stream if self.stream is not None else sys.stderr, flush=True)

    # ------------------------------------------------------------------ stages
    def plan(self, stages: Sequence[Stage]) -> None:
        """The stages an experiment will run, in order; runs and evaluations move it on."""
        self.stages, self.stage = list(stages), -1

    def _enter(self, index: int) -> None:
        if index <= self.stage:
            return
        self.stage = index
        s = self.stages[index]
        left = sum(st.left() for st in self.stages[index:])
        if left and self._rate:
            eta = f"; trainings left: {left:,} steps, about {duration(left / self._rate)}"
        elif left:
            eta = f"; trainings left: {left:,} steps"
        else:
            eta = "; no training left"
        self.emit(f"stage {index + 1} of {len(self.stages)}: {s.label}{eta}")

    def _prefix(self) -> str:
        if 0 <= self.stage < len(self.stages):
            return f"stage {self.stage + 1} of {len(self.stages)}, "
        return ""

    # ------------------------------------------------------------------ training runs
    def start_run(self, run_dir: Path, total: int, done: int = 0) -> None:
        key = Path(run_dir).resolve()
        for i, s in enumerate(self.stages):
            if key in s.runs and i > self.stage:
                self._enter(i)
                break
        self.runs[key] = _Run(Path(run_dir).name, total, done)

    def update_run(self, run_dir: Path, steps: int, mean_return: float) -> None:
        key = Path(run_dir).resolve()
        run = self.runs.get(key)
        if run is None:
            return
        now = self.clock()
        run.steps, run.mean_return = steps, mean_return
        if run.first is None:  # its rate counts from here, after the compilation
            run.first = (now, steps)
        # Runs trained together log one after the other: a line once the last has logged.
        if key != next(reversed(self.runs)) or now - self._last < self.every:
            return
        rate = sum(r.rate(now) for r in self.runs.values())
        if rate <= 0:  # no update yet since the compilation: nothing to measure
            return
        self._last, self._rate = now, rate
        done = sum(r.steps for r in self.runs.values())
        total = sum(r.total for r in self.runs.values())
        returns = [r.mean_return for r in self.runs.values() if not math.isnan(r.mean_return)]
        if len(self.runs) == 1:
            label = run.label
            ret = f"return {returns[0]:.2f}" if returns else "return -"
        else:
            label = f"{len(self.runs)} runs"
            ret = f"lowest return {min(returns):.2f}" if returns else "return -"
        eta = f"ETA {duration((total - done) / rate)}"
        line = (
            f"{self._prefix()}training {label}: {done:,} of {total:,} steps "
            f"({100 * done / max(total, 1):.0f}%), {rate:,.0f} steps/s, {ret}, {eta}"
        )
        if 0 <= self.stage < len(self.stages):
            later = sum(s.left() for s in self.stages[self.stage + 1 :])
            if later:
                line += f"; all trainings {duration((total - done + later) / rate)}"
        self.emit(line)

    def end_run(self, run_dir: Path) -> None:
        self.runs.pop(Path(run_dir).resolve(), None)

    # ------------------------------------------------------------------ other work
    def task(self, label: str, done: int, total: int, unit: str, started: float) -> None:
        """``done`` of ``total`` ``unit`` of the work ``label`` begun at ``started``
        (:attr:`clock` time); an evaluation also moves the plan to its next evaluation."""
        if self.stages and not (
            0 <= self.stage < len(self.stages) and self.stages[self.stage].evaluation
        ):
            for i in range(self.stage + 1, len(self.stages)):
                if self.stages[i].evaluation:
                    self._enter(i)
                    break
        now = self.clock()
        if now - self._last < self.every:
            return
        self._last = now
        elapsed = now - started
        line = f"{self._prefix()}{label}: {done:,} of {total:,} {unit}, {duration(elapsed)}"
        if 0 < done < total:
            line += f", ETA {duration(elapsed * (total - done) / done)}"
        self.emit(line)


_ACTIVE: list[TextProgress] = []


def active_progress() -> TextProgress | None:
    """The :class:`TextProgress` turned on by :func:`text_progress_lines`, if any."""
    return _ACTIVE[-1] if _ACTIVE else None


@contextmanager
def text_progress_lines(
    every: float = 30.0, stream: TextIO | None = None
) -> Iterator[TextProgress]:
    """Turn on plain progress lines (:class:`TextProgress`) for the trainings and evaluations
    run inside."""
    reporter = TextProgress(every, stream)
    _ACTIVE.append(reporter)
    try:
        yield reporter
    finally:
        _ACTIVE.remove(reporter)


def _run_total(run_dir: Path) -> int | None:
    """The env steps the run in ``run_dir`` trains (per its ``config.json``), if it says."""
    from patrolrl.training.config import TrainConfig

    try:
        cfg = json.loads((run_dir / "config.json").read_text())["config"]
        keys = ("total_steps", "num_envs", "num_steps")
        c = TrainConfig(**{k: int(cfg[k]) for k in keys})
        return int(c.num_updates * c.batch_size)
    except (OSError, KeyError, ValueError, TypeError):
        return None


def model_columns(models: list[str], present: np.ndarray, favourites: bool = False) -> list[str]:
    """A patroller's run's columns: the scalars, and the per-model ones of the models that
    it plays (``present``); with ``favourites``, the curriculum's within ``priority``."""
    cols = [c for c in columns(models) if "/" not in c or present[models.index(c.split("/")[1])]]
    return cols + list(FAVOURITES) if favourites else cols


class MetricsLogger:
    """A training's ``metrics.csv``, a row of the columns ``fields`` per logged update, and
    TensorBoard events under ``tb/``; the column ``step`` counts the steps. On resume, the
    rows up to ``resume_steps`` are kept. Where plain progress lines are on, it reports to
    them, out of ``total`` steps (by default, the run's ``config.json`` says)."""

    def __init__(
        self,
        run_dir: Path,
        fields: Sequence[str],
        resume_steps: int | None,
        step: str = "env_steps",
        total: int | None = None,
    ):
        self.run_dir = run_dir
        self.path = run_dir / "metrics.csv"
        self.fields, self.step = list(fields), step
        rows: list[dict[str, str]] = []
        if resume_steps is not None and self.path.exists():
            with self.path.open() as fh:
                rows = [r for r in csv.DictReader(fh) if float(r[step]) <= resume_steps]
        self.fh = self.path.open("w", newline="")
        self.writer = csv.DictWriter(self.fh, fieldnames=self.fields, extrasaction="ignore")
        self.writer.writeheader()
        self.writer.writerows(rows)
        self.fh.flush()
        try:
            SummaryWriter = _summary_writer_class()

            self.tb = SummaryWriter(str(run_dir / "tb"))
        except ImportError:  # pragma: no cover - tensorboardX is a dependency
            self.tb = None
        self.progress = active_progress()
        if self.progress is not None:
            total = total if total is not None else _run_total(run_dir)
            if total is None:
                self.progress = None
            else:
                done = int(float(rows[-1][step])) if rows else 0
                self.progress.start_run(run_dir, total, done)

    def log(self, row: dict[str, float]) -> None:
        if self.progress is not None:
            self.progress.update_run(
                self.run_dir, int(row[self.step]), float(row.get("mean_return", math.nan))
            )
        self.writer.writerow(row)
        if self.tb is not None:
            step = int(row[self.step])
            for k, v in row.items():
                if k != self.step and not math.isnan(v):
                    self.tb.add_scalar(k, v, step)

    def flush(self) -> None:
        self.fh.flush()
        if self.tb is not None:
            self.tb.flush()

    def close(self) -> None:
        if self.progress is not None:
            self.progress.end_run(self.run_dir)
            self.progress = None
        self.flush()
        self.fh.close()
        if self.tb is not None:
            self.tb.close()


def read_metrics(path: str | Path) -> dict[str, np.ndarray]:
    """The CSV as columns of floats."""
    with Path(path).open() as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) if r[k] != "" else math.nan for r in rows]) for k in rows[0]}
