"""
Fleet analysis on a Dask cluster: hand the bags out, gather the rows, keep the table.

Each bag is one Dask task (:func:`.fleet.summarise_bag`); Dask's scheduler places the
tasks, and runs again on another worker the tasks of a worker that dies (a task whose
workers die :data:`ALLOWED_FAILURES` + 1 times gives an error row). The table is rewritten
(Parquet and CSV, each replaced atomically) after every row, so an interrupted run keeps
every bag it finished and a second run replays only the rest.

``cluster`` values: None (worker processes on this machine, one per core), ``'local-dask'``
(the same, with the scheduler's address and dashboard printed), or the address of a running
Dask scheduler (``tcp://HOST:PORT``).
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import math
import os
from pathlib import Path
import time
from typing import Any, Callable

from .fleet import COLUMNS, FleetJob, NAMES, summarise_bag
from ..progress import Progress

TABLE = 'fleet.parquet'
"""Name of the Parquet table in the output folder."""

CSV_TABLE = 'fleet.csv'
"""Name of the CSV table in the output folder."""

ALLOWED_FAILURES = 3
"""Worker deaths a task survives (Dask's ``distributed.scheduler.allowed-failures``)."""


DASK_CONFIG = {'distributed.scheduler.allowed-failures': ALLOWED_FAILURES,
               'distributed.worker.profile.enabled': False,
               'distributed.admin.tick.interval': '1s',
               'distributed.admin.system-monitor.interval': '5s',
               'distributed.worker.memory.monitor-interval': '1s'}
"""Dask settings of a fleet run (passed on to the workers of a local cluster).

- Dask's statistical profiler samples every thread of a worker each 10 ms: with it a bag
  took about 45 % more wall time on a worker.
- The event loops' periodic work: the tick that measures a blocked loop (20 ms by default),
  the system monitor that feeds the dashboard (0.5 s) and the memory monitor of each worker
  and nanny (0.1 s). A local cluster's scheduler and nannies share the cores with the
  workers; at these intervals their loop took 0.19-0.28 s of CPU over a fleet of 20 bags
  against 0.54-0.68 s at Dask's defaults. A worker over its memory limit is paused or
  restarted within 1 s.

docs/performance.md, "Fleet"."""


class ClusterError(RuntimeError):
    """Dask is not installed, or the cluster cannot be reached."""


# ----------------------------------------------------------------------------------------
# The table
# ----------------------------------------------------------------------------------------
def _schema() -> Any:
    import pyarrow as pa
    kinds = {'str': pa.string(), 'float': pa.float64(), 'int': pa.int64()}
    return pa.schema([pa.field(name, kinds[kind]) for name, kind, _, _ in COLUMNS])


def _typed(row: dict[str, Any]) -> dict[str, Any]:
    """Return a row with every column, each of its type (missing: NaN, 0, '')."""
    out = {}
    for name, kind, _, _ in COLUMNS:
        v = row.get(name)
        if kind == 'float':
            out[name] = float(v) if v is not None and v != '' else math.nan
        elif kind == 'int':
            out[name] = int(v) if v is not None and v != '' else 0
        else:
            out[name] = '' if v is None else str(v)
    return out


def write_table(out_dir: str | Path, rows: list[dict[str, Any]]) -> tuple[Path, Path]:
    """Write the rows (sorted by path) as Parquet and CSV in ``out_dir``; each atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    out_dir = Path(out_dir)
    rows = sorted((_typed(r) for r in rows), key=lambda r: r['path'])
    table = pa.Table.from_pylist(rows, schema=_schema())
    parquet, text = out_dir / TABLE, out_dir / CSV_TABLE
    tmp = parquet.with_name(parquet.name + '.tmp')
    pq.write_table(table, tmp)
    os.replace(tmp, parquet)
    tmp = text.with_name(text.name + '.tmp')
    with open(tmp, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow([f'{name} ({unit})' if unit != '-' else name for name, _, unit, _ in COLUMNS])
        for r in rows:
            w.writerow([repr(r[n]) if isinstance(r[n], float) else r[n] for n in NAMES])
    os.replace(tmp, text)
    return parquet, text


def read_table(out_dir: str | Path) -> list[dict[str, Any]]:
    """Return the rows of the Parquet table in ``out_dir`` ([] if there is none)."""
    path = Path(out_dir) / TABLE
    if not path.is_file():
        return []
    import pyarrow.parquet as pq
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise ValueError(f'cannot read the fleet table {path}: {exc} (remove it to start '
                         'again)') from None
    return [_typed(r) for r in table.to_pylist()]


# ----------------------------------------------------------------------------------------
# The cluster
# ----------------------------------------------------------------------------------------
def default_workers() -> int:
    """Return the number of usable cores."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _configure_dask() -> None:
    """Set :data:`DASK_CONFIG`; :class:`ClusterError` if Dask is not installed."""
    try:
        import dask
        import dask.distributed  # noqa: F401 - the cluster's half of Dask
    except ImportError:
        raise ClusterError("Dask is not installed: pip install 'dask[distributed]==2026.8.0'"
                           ) from None
    dask.config.set(DASK_CONFIG)


def local_cluster(n: int, pin: bool = True,
                  dashboard: str | None = None) -> tuple[Any, Any, bool]:
    """
    Return (Client, LocalCluster, pinned) for ``n`` worker processes of one thread each.

    With ``pin`` and at most one worker per usable core, worker ``k`` keeps all its threads
    on a core of its own (:mod:`.worker_pinning`); ``pinned`` says whether they were.
    Raises :class:`ClusterError` if Dask is not installed; closes the cluster if the client
    cannot be made.
    """
    _configure_dask()
    from dask.distributed import Client, LocalCluster
    lc = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                      dashboard_address=dashboard, silence_logs=40)
    client = None
    try:
        client = Client(lc)
        pinned = False
        if pin:
            from .worker_pinning import PinToCore, spread_cores
            cores = spread_cores()
            if n <= len(cores):
                client.register_plugin(PinToCore(cores[:n]))
                pinned = True
        return client, lc, pinned
    except BaseException:
        if client is not None:
            client.close()
        lc.close()
        raise


def connect(cluster: str | None, workers: int | None,
            say: Callable[[str], None] = lambda line: None,
            pin: bool = True) -> tuple[Any, Any]:
    """
    Return (Client, LocalCluster or None) for a ``cluster`` value (module docstring).

    ``pin``: a local cluster's workers each on a core of their own (:func:`local_cluster`).
    """
    _configure_dask()
    from dask.distributed import Client
    if cluster in (None, 'local', 'local-dask'):
        n = workers or default_workers()
        dashboard = None
        if cluster == 'local-dask' and importlib.util.find_spec('bokeh') is not None:
            dashboard = ':0'  # the dashboard needs bokeh
        client, lc, pinned = local_cluster(n, pin, dashboard)
        if pin and not pinned:
            say(f'{n} workers on {default_workers()} cores: the workers are not pinned')
        if cluster == 'local-dask':
            link = f', dashboard {client.dashboard_link}' if dashboard else \
                ' (no dashboard: bokeh is not installed)'
            say(f'local Dask cluster: scheduler {lc.scheduler_address}, {n} worker '
                f'process(es){link}')
        return client, lc
    if not cluster.startswith(('tcp://', 'tls://', 'dask://')):
        raise ClusterError(f'unknown cluster {cluster!r}: give local, local-dask or the '
                           'address of a Dask scheduler (tcp://HOST:8786)')
    address = cluster.replace('dask://', 'tcp://', 1)
    try:
        client = Client(address, timeout=20)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f'cannot reach the Dask scheduler at {address}: {exc}') from None
    return client, None


# ----------------------------------------------------------------------------------------
# The run
# ----------------------------------------------------------------------------------------
@dataclasses.dataclass
class FleetResult:
    """
    What a fleet run did.

    Fields:
        rows: the rows replayed by this run (skipped bags not included).
        skipped: bags already summarised with the same content and model hashes.
        failed: rows of this run with an error.
        failed_total: bags of this run whose row has an error, skipped ones included.
        table: the Parquet table; csv: the CSV table.
        wall_s: wall time of the run (cluster start included), s.
        model_s: model time replayed, s.
        workers: workers of the cluster when the run started.

    """

    rows: list[dict[str, Any]]
    skipped: int
    failed: int
    table: Path
    csv: Path
    wall_s: float
    model_s: float
    workers: int
    failed_total: int = 0


def _failed_task(path: str, digest: str, exc: BaseException) -> dict[str, Any]:
    from .fleet import empty_row
    row = empty_row(path)
    row['worker'] = ''
    row['model_params_hash'] = digest
    text = ' '.join(str(exc).split()) or type(exc).__name__
    row['error'] = f'{type(exc).__name__}: {text}'[:500]
    return row


def run_fleet(bags: list[Path], job: FleetJob, cluster: str | None = None,
              workers: int | None = None, retry_failed: bool = False,
              on_row: Callable[[dict, Any], None] | None = None,
              say: Callable[[str], None] = lambda line: None,
              client: Any = None, pin: bool = True) -> FleetResult:
    """
    Summarise every bag on a cluster into the table of ``job.out_dir``; see the module doc.

    A bag whose row in the table has the same model and parameters hash and content hash is
    skipped (a failed one too, unless ``retry_failed``); the rows of bags not in ``bags``
    stay in the table. ``on_row(row, client)``
    is called in this process after each row is written. ``client``: use this Dask client
    (not closed here) instead of connecting to ``cluster``. ``pin``: see :func:`connect`.
    """
    wall0 = time.perf_counter()
    out_dir = Path(job.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = job.digest()
    table = {r['path']: r for r in read_table(out_dir)}
    done_hash = {p: r['content_hash'] for p, r in table.items()
                 if r['model_params_hash'] == digest and (not r['error'] or not retry_failed)}
    own = client is None
    lc = None
    if own:
        client, lc = connect(cluster, workers, say, pin)
    rows: list[dict[str, Any]] = []
    skipped = failed = 0
    model_s = 0.0
    try:
        from dask.distributed import as_completed
        n_workers = len(client.scheduler_info().get('workers', {}))
        futures = {}
        for k, bag in enumerate(bags):
            fut = client.submit(summarise_bag, str(bag), job, digest,
                                done_hash.get(str(bag), ''), pure=False,
                                key=f'fleet-bag-{k}-{digest[:8]}-{os.getpid()}-{time.time_ns()}')
            futures[fut.key] = (fut, str(bag))
        with Progress('fleet', len(bags), unit='bags') as bar:
            done = 0
            for fut in as_completed([f for f, _ in futures.values()]):
                path = futures[fut.key][1]
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: B902 - KilledWorker, lost data: a row
                    row = _failed_task(path, digest, exc)
                fut.release()
                done += 1
                if row.get('skipped'):
                    skipped += 1
                else:
                    rows.append(row)
                    table[path] = row
                    failed += bool(row['error'])
                    model_s += row['model_s'] if math.isfinite(row['model_s']) else 0.0
                    write_table(out_dir, list(table.values()))
                    if on_row is not None:
                        on_row(row, client)
                bar.update(done, note=f'{failed} failed, {skipped} skipped, '
                           f'{model_s:.4g} s model time')
    finally:
        if own:
            client.close()
            if lc is not None:
                lc.close()
    parquet, text = write_table(out_dir, list(table.values()))
    total = sum(bool(table[str(b)]['error']) for b in bags if str(b) in table)
    return FleetResult(rows, skipped, failed, parquet, text, time.perf_counter() - wall0,
                       model_s, n_workers, total)
