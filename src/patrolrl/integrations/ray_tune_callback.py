"""The sweep's Tune callback: the driver's progress bar, and the records of stopped trials.

Tune pickles its run config, callbacks included (``OUT/ray/tune/tuner.pkl``, read back by a
restore), so the callback holds nothing that cannot be pickled: it finds the live progress
bar by the sweep's folder in :data:`LIVE`, which the driver fills while Tune runs. Where
Tune runs elsewhere (a Ray client), the callback finds no bar and only keeps the records.
This module imports Ray: import it only where Ray Tune is installed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ray import tune

from patrolrl.experiments.sweep import Sweep, stopped_record, trial_from_config

LIVE: dict[str, tuple[Any, Any]] = {}  # sweep folder -> (progress bar, its task)


class SweepCallback(tune.Callback):
    """Advances the bar as trials end; writes ``result.json`` for a trial stopped early."""

    def __init__(self, sweep: Sweep, out: str) -> None:
        self.sweep, self.out = sweep, out

    def _advance(self) -> None:
        live = LIVE.get(self.out)
        if live is not None:
            bar, task = live
            bar.update(task, advance=1)

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        name = trial.trial_id
        record = trial_from_config(self.sweep, name, trial.config)
        stopped_record(self.sweep, record, Path(self.out) / "trials" / name, trial.last_result)
        self._advance()

    def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._advance()
