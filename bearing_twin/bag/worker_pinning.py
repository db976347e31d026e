"""
A Dask worker plugin that keeps every thread of a local worker process on one core.

A Dask worker runs its task in one thread and its event loop (heartbeats, the 20 ms tick,
the memory monitor) in another. Each time the loop thread wakes it takes the GIL from the
task thread; on a VM whose other vCPU is idle, every such hand-over between two cores cost
the model's replay about 9 % (docs/performance.md, "Fleet"), and nothing when both threads
were on one core. A local cluster of the fleet therefore pins worker ``k`` (its name in a
``LocalCluster``) to the ``k``-th usable core; a worker that the nanny starts again gets the
same core. Remote workers are pinned by their own deployment (``taskset``), not here.

This module imports ``dask.distributed``: import it only where Dask is installed.
"""

from __future__ import annotations

import os

from dask.distributed import WorkerPlugin


def pin_threads(core: int) -> int:
    """Put every thread of this process on ``core``; return how many threads were moved."""
    moved = 0
    for tid in os.listdir('/proc/self/task'):
        try:
            os.sched_setaffinity(int(tid), {core})
            moved += 1
        except (OSError, ValueError):  # a thread that has ended meanwhile
            pass
    return moved


class PinToCore(WorkerPlugin):
    """Pin the worker named ``k`` (0, 1, ...) to ``cores[k]`` when it starts."""

    name = 'bearing-twin-pin-to-core'

    def __init__(self, cores: list[int]) -> None:
        self.cores = list(cores)

    def setup(self, worker) -> None:  # noqa: ANN001 - a distributed.Worker
        try:
            k = int(worker.name)
        except (TypeError, ValueError):
            return  # not a LocalCluster's worker: left where the system puts it
        if 0 <= k < len(self.cores):
            pin_threads(self.cores[k])


def usable_cores() -> list[int]:
    """Return the cores this process may run on, in order."""
    return sorted(os.sched_getaffinity(0))
