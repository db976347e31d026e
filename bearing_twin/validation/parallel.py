"""
Run independent points in parallel: a process pool, a Dask cluster or a Ray cluster.

Every point is a plain dict of arguments handed to a module-level function, so the same
points give the same results on every backend (each point is a deterministic simulation
with no shared state). Results come back in the order of the points.

``cluster`` values:

- ``None``: :class:`concurrent.futures.ProcessPoolExecutor` with ``workers`` processes
  (all cores by default; ``workers=1`` runs in this process);
- ``'local-dask'``: a ``dask.distributed.LocalCluster`` started for the sweep;
- ``'ray'``: a local Ray instance started for the sweep;
- ``'tcp://HOST:PORT'`` (or ``'dask://HOST:PORT'``): an existing Dask scheduler;
- ``'ray://HOST:PORT'``: an existing Ray cluster (Ray client).

Dask and Ray are optional: they are imported only when asked for.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import os
import time
from typing import Any, Callable


class BackendError(RuntimeError):
    """The requested cluster backend is not installed or cannot be reached."""


def default_workers() -> int:
    """Return the number of usable cores."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def timed_call(fn: Callable[[dict], dict], point: dict) -> dict:
    """Call fn(point) and add its wall time (s) as ``wall_s``."""
    t0 = time.perf_counter()
    result = dict(fn(point))
    result['wall_s'] = time.perf_counter() - t0
    return result


def _timed_star(args: tuple) -> dict:
    fn, point = args
    return timed_call(fn, point)


def backend_name(cluster: str | None, workers: int | None) -> str:
    """Human-readable name of a backend choice."""
    n = workers or default_workers()
    if cluster is None:
        return 'serial' if n == 1 else f'process pool ({n} workers)'
    return f'{cluster} ({n} workers)' if cluster in ('local-dask', 'ray') else cluster


def run_points(fn: Callable[[dict], dict], points: list[dict], workers: int | None = None,
               cluster: str | None = None) -> list[dict]:
    """Evaluate fn on every point and return the results in order (each with ``wall_s``)."""
    points = list(points)
    if not points:
        return []
    n = workers or default_workers()
    if cluster is None:
        from ..progress import points as progress_of_points
        results: list[dict] = []
        with progress_of_points(getattr(fn, '__name__', 'points'), len(points)) as bar:
            if n == 1 or len(points) == 1:
                for p in points:
                    results.append(timed_call(fn, p))
                    bar.update(len(results))
                return results
            with ProcessPoolExecutor(max_workers=min(n, len(points))) as pool:
                for result in pool.map(_timed_star, [(fn, p) for p in points]):
                    results.append(result)
                    bar.update(len(results))
        return results
    if cluster == 'local-dask' or cluster.startswith(('tcp://', 'dask://')):
        return _run_dask(fn, points, n, cluster)
    if cluster == 'ray' or cluster.startswith('ray://'):
        return _run_ray(fn, points, n, cluster)
    raise BackendError(f'unknown cluster {cluster!r}: give local-dask, ray, tcp://HOST:PORT '
                       '(Dask scheduler) or ray://HOST:PORT')


def _run_dask(fn: Callable, points: list[dict], n: int, cluster: str) -> list[dict]:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise BackendError("Dask is not installed: pip install 'dask[distributed]==2026.8.0'"
                           ) from None
    if cluster == 'local-dask':
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                          dashboard_address=None) as lc, Client(lc) as client:
            futures = client.map(timed_call, [fn] * len(points), points, pure=False)
            return client.gather(futures)
    address = cluster.replace('dask://', 'tcp://', 1)
    try:
        client = Client(address, timeout=20)
    except OSError as exc:
        raise BackendError(f'cannot reach the Dask scheduler at {address}: {exc}') from None
    with client:
        futures = client.map(timed_call, [fn] * len(points), points, pure=False)
        return client.gather(futures)


def _run_ray(fn: Callable, points: list[dict], n: int, cluster: str) -> list[dict]:
    try:
        import ray
    except ImportError:
        raise BackendError('Ray is not installed: pip install ray==2.60.0') from None
    started = False
    if not ray.is_initialized():
        if cluster == 'ray':
            ray.init(num_cpus=n, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=cluster, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(timed_call)
        return ray.get([remote.remote(fn, p) for p in points])
    finally:
        if started:
            ray.shutdown()


def describe(results: list[Any]) -> dict[str, float]:
    """Cost summary of a batch: points, total and mean wall time per point (s)."""
    walls = [r['wall_s'] for r in results]
    if not walls:
        return {'points': 0, 'total_s': 0.0, 'mean_s': 0.0, 'max_s': 0.0}
    return {'points': len(walls), 'total_s': float(sum(walls)),
            'mean_s': float(sum(walls) / len(walls)), 'max_s': float(max(walls))}
