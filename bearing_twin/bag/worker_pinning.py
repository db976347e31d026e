"""
A Dask worker plugin that keeps every thread of a local worker process on one core.

A Dask worker runs its task in one thread and its event loop (heartbeats, the 20 ms tick,
the memory monitor) in another. Each time the loop thread wakes it takes the GIL from the
task thread; on a VM whose other vCPU is idle, every such hand-over between two cores cost
the model's replay about 9 % (docs/performance.md, "Fleet"), and nothing when both threads
were on one core. A local cluster of the fleet therefore pins worker ``k`` (its name in a
``LocalCluster``) to the ``k``-th core of :func:`spread_cores`; a worker that the nanny
starts again gets the same core. Remote workers are pinned by their own deployment
(``taskset``), not here.

This module imports ``dask.distributed``: import it only where Dask is installed.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from dask.distributed import WorkerPlugin

LOG = logging.getLogger(__name__)


def pin_threads(core: int) -> int:
    """Put every thread of this process on ``core``; return how many threads were moved."""
    moved = 0
    for tid in os.listdir('/proc/self/task'):
        try:
            os.sched_setaffinity(int(tid), {core})
            moved += 1
        except (OSError, ValueError):  # a thread that has ended meanwhile, a core refused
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
        if 0 <= k < len(self.cores) and pin_threads(self.cores[k]) == 0:
            LOG.warning('worker %s: no thread could be pinned to core %d; left unpinned',
                        worker.name, self.cores[k])


def _physical_core(cpu: int) -> tuple[int, int]:
    """Return (package, core) of a logical CPU, or (0, cpu) where /sys does not say."""
    topo = Path(f'/sys/devices/system/cpu/cpu{cpu}/topology')
    try:
        return (int((topo / 'physical_package_id').read_text()),
                int((topo / 'core_id').read_text()))
    except (OSError, ValueError):
        return (0, cpu)


def spread_cores() -> list[int]:
    """
    Return the CPUs this process may run on, one per physical core first.

    On a machine whose logical CPUs are hyperthreads, the first of each physical core comes
    first (in order), then the second ones: two workers get two physical cores.
    """
    cpus = sorted(os.sched_getaffinity(0))
    seen: dict[tuple[int, int], int] = {}
    order = []
    for cpu in cpus:
        core = _physical_core(cpu)
        order.append((seen.get(core, 0), cpu))
        seen[core] = seen.get(core, 0) + 1
    return [cpu for _, cpu in sorted(order)]
