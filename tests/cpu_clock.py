"""What a whole test run cost the machine, for the line conftest prints at its end: the wall
time, the CPU seconds of the run's processes (pytest, its workers and every process they
started and waited for: not Ray's workers, whose parent does not wait for them), and the
core-seconds the host took from this machine meanwhile.

On a shared virtual machine the host may run other guests on this machine's cores ("steal"
in ``/proc/stat``); a suite's wall time then grows with it, and its CPU seconds grow too,
though less (a busy host slows every core), so a run's time is comparable with another's
only when both stole about nothing. Where ``/proc/stat`` is missing or unreadable (not
Linux), the steal is not reported. The clock starts at ``pytest_configure``: the
interpreter's start and pytest's own imports (a few seconds) are not in the line.
"""

from __future__ import annotations

import os
import resource
import time
from dataclasses import dataclass
from pathlib import Path

STAT = Path("/proc/stat")


def _stolen_seconds() -> float | None:
    """The core-seconds stolen from this machine since it booted (``/proc/stat``'s steal)."""
    try:
        fields = STAT.read_text().splitlines()[0].split()
        if fields[0] != "cpu" or len(fields) < 9:
            return None
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def cpu_seconds() -> float:
    """CPU seconds (user and system) of this process and of its children that have ended."""
    own, ended = map(resource.getrusage, (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + ended.ru_utime + ended.ru_stime


@dataclass(frozen=True)
class Reading:
    """The monotonic clock, the CPU seconds so far and the steal so far (None: unknown)."""

    wall: float
    cpu: float
    stolen: float | None

    @classmethod
    def now(cls) -> Reading:
        return cls(time.monotonic(), cpu_seconds(), _stolen_seconds())


def summary(start: Reading, end: Reading | None = None) -> str:
    """One line: the run's wall time, its CPU seconds, and the host's steal meanwhile."""
    end = end or Reading.now()
    wall, cpu = max(end.wall - start.wall, 1e-9), end.cpu - start.cpu
    cores = os.cpu_count() or 1
    line = f"this run: {wall:.1f} s wall, {cpu:.1f} CPU s ({cpu / wall:.2f} of {cores} cores)"
    if start.stolen is not None and end.stolen is not None:
        stolen = end.stolen - start.stolen
        line += f", {stolen:.1f} core-s stolen by the host ({stolen / wall:.2f} of {cores} cores)"
    return line
