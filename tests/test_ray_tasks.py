"""The reproduction's Ray tasks: results in order, and a task whose worker dies is retried."""

from __future__ import annotations

import os

import pytest

from patrolrl.cli.main import main
from patrolrl.integrations.ray_tasks import map_tasks


def _square_or_die(x: int, marker: str) -> int:
    """Kill the worker (as a lost machine would) the first time it is called with 2."""
    if x == 2 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return x * x


@pytest.mark.slow
def test_tasks_return_in_order_and_a_lost_worker_is_retried(tmp_path):
    import sys

    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # not importable there
    marker = str(tmp_path / "died-once")
    assert map_tasks(_square_or_die, [(1, marker), (2, marker), (3, marker)]) == [1, 4, 9]
    assert os.path.exists(marker)  # the second task's first worker did die


def test_address_needs_ray(tmp_path, capsys):
    assert main(["reproduce", "table1", "--out", str(tmp_path), "--address", "x:1"]) == 2
    assert "--address" in capsys.readouterr().err
