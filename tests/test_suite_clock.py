"""The line the suite ends with (``cpu_clock``): its figures are the differences of two
readings, and a machine without ``/proc/stat`` reports no steal."""

from __future__ import annotations

import os

import cpu_clock
from cpu_clock import Reading, summary


def test_the_line_reports_the_differences_of_two_readings():
    cores = os.cpu_count()
    line = summary(Reading(100.0, 4.0, 50.0), Reading(110.0, 19.0, 51.5))
    assert line == (
        f"this run: 10.0 s wall, 15.0 CPU s (1.50 of {cores} cores), "
        f"1.5 core-s stolen by the host (0.15 of {cores} cores)"
    )
    assert "stolen" not in summary(Reading(0.0, 0.0, None), Reading(4.0, 2.0, 1.0))


def test_a_machine_without_proc_stat_reports_no_steal(tmp_path, monkeypatch):
    monkeypatch.setattr(cpu_clock, "STAT", tmp_path / "missing")
    reading = Reading.now()
    assert reading.stolen is None and reading.cpu > 0
    assert "stolen" not in summary(reading)
    (tmp_path / "empty").write_text("")
    monkeypatch.setattr(cpu_clock, "STAT", tmp_path / "empty")
    assert Reading.now().stolen is None
