"""Ray tasks for the reproduction: each instance's Table I as one retried, resumable task.

``patrolrl reproduce table1 --instance-seeds 0,1,2 --ray`` runs each instance's pipeline
(:func:`patrolrl.experiments.reproduce.reproduce_one`) as a Ray task, on a local Ray started
here or on a cluster (``--address``). Every stage of the pipeline is checkpointed on disk: a
finished training or evaluation is read back, an unfinished training resumes from its last
checkpoint. A task lost with its worker is retried, and the retry picks up at the stage it
lost, so a lost worker costs one stage, not the run. The output directory must be shared by
the workers (it is, on one machine).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from patrolrl.integrations.ray_tune import prepare_worker, require_ray, start_ray


def map_tasks(
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    *,
    address: str | None = None,
    retries: int = 3,
) -> list[Any]:
    """``[fn(*args) for args in calls]``, each call a Ray task retried up to ``retries``
    times when its worker dies (or it raises), in order."""
    require_ray()
    import ray

    start_ray(address)

    def task(*args: Any) -> Any:
        prepare_worker()
        return fn(*args)

    remote = ray.remote(max_retries=retries, retry_exceptions=True, num_cpus=1)(task)
    return ray.get([remote.remote(*args) for args in calls])
