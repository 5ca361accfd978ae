"""Training metrics: one CSV row per update, mirrored to TensorBoard event files.

Per-model metrics are arrays over attacker models; they become columns such as
``return/MIA``. On resume, rows past the checkpoint are dropped so the CSV stays consistent.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

SCALARS = (
    "env_steps",
    "wall_time",
    "sps",
    "mean_return",
    "episodes",
    "loss",
    "actor_loss",
    "value_loss",
    "entropy",
    "approx_kl",
    "clip_frac",
    "distill_loss",
    "distill_share",
)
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
    for key in SCALARS:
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


class MetricsLogger:
    def __init__(
        self, run_dir: Path, models: list[str], present: np.ndarray, resume_steps: int | None
    ):
        self.models, self.present = models, present
        self.path = run_dir / "metrics.csv"
        self.fields = [
            c for c in columns(models) if "/" not in c or present[models.index(c.split("/")[1])]
        ]
        rows: list[dict[str, str]] = []
        if resume_steps is not None and self.path.exists():
            with self.path.open() as fh:
                rows = [r for r in csv.DictReader(fh) if float(r["env_steps"]) <= resume_steps]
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

    def log(self, row: dict[str, float]) -> None:
        self.writer.writerow(row)
        if self.tb is not None:
            step = int(row["env_steps"])
            for k, v in row.items():
                if k != "env_steps" and not math.isnan(v):
                    self.tb.add_scalar(k, v, step)

    def flush(self) -> None:
        self.fh.flush()
        if self.tb is not None:
            self.tb.flush()

    def close(self) -> None:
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
