"""
Fleet analysis, the pure parts: find bags, identify them, replay one and summarise it.

One bag gives one row (:data:`COLUMNS`) of the fleet table. A row is made by
:func:`summarise_bag`, a plain function of a bag path and a :class:`FleetJob` that a Dask
worker runs (``bearing_twin.bag.fleet_run`` hands it out). It replays the bag with
:func:`~bearing_twin.bag.replay.replay`, exactly as ``bearing-twin replay`` does, and takes
its figures from the replay's results with :func:`~bearing_twin.engine.series.summary`; a
bag that cannot be read or replayed gives a row with its error, never an exception.

A row is identified by the bag's content hash (SHA-256 of the names and bytes of its files)
and the job's model and parameters hash (:meth:`FleetJob.digest`: the sources of the model
and of the engine, this module's (which makes the row), the bearing, the node parameters and
the input options): a bag whose row has both equal is up to date and is not replayed again.
"""

from __future__ import annotations

from array import array
import dataclasses
import datetime
import glob
import hashlib
import json
import math
import os
from pathlib import Path
import shutil
import time
from typing import Any

import numpy as np

from .format import SIDECAR
from .reader import open_bag
from .replay import replay
from .rig import InputOptions
from .. import __version__
from ..engine.damage import minimum_load_N
from ..engine.series import nanstat, Run, run_from_results, summary
from ..model import RPM

STORAGE_SUFFIXES = ('.mcap', '.db3')
"""Storage files that are bags by themselves."""

COLUMNS = (
    ('path', 'str', '-', 'the bag (absolute path)'),
    ('content_hash', 'str', '-', 'SHA-256 of the names and bytes of the bag files'),
    ('start_time_utc', 'str', 'ISO 8601', 'time of the first message (UTC)'),
    ('start_s', 'float', 's', 'time of the first message, s since the Unix epoch'),
    ('duration_s', 'float', 's', 'time from the first to the last message of the bag'),
    ('source', 'str', '-', "'events' (twin recording) or 'inputs' (rig bag)"),
    ('speed_min_rpm', 'float', 'rpm', 'lowest shaft speed of the replayed chunks'),
    ('speed_max_rpm', 'float', 'rpm', 'highest shaft speed of the replayed chunks'),
    ('load_min_N', 'float', 'N', 'lowest radial load of the replayed chunks'),
    ('load_max_N', 'float', 'N', 'highest radial load of the replayed chunks'),
    ('samples_used', 'int', '-', 'accepted speed, load and cage speed samples'),
    ('samples_rejected', 'int', '-', 'rejected speed, load and cage speed samples'),
    ('chunks', 'int', '-', 'replayed chunks (output rows)'),
    ('cage_slip_peak_pct', 'float', '%', 'peak |cage slip ratio S_c|'),
    ('time_in_warn_s', 'float', 's', 'time with the skid alarm at WARN or ERROR'),
    ('time_in_error_s', 'float', 's', 'time with the skid alarm at ERROR'),
    ('alarm_count', 'int', '-', 'skid alarm periods (WARN or ERROR)'),
    ('sliding_energy_J', 'float', 'J', 'sliding energy at the end of the run'),
    ('agreement_rms_rad_s', 'float', 'rad/s', 'RMS of the cage speed agreement residual '
     '(NaN without a cage pickup)'),
    ('p0_peak_Pa', 'float', 'Pa', 'highest peak Hertz pressure p0 of any race contact'),
    ('q_peak_W_m2', 'float', 'W/m^2', 'highest peak frictional power intensity mu p0 |V| '
     'of any race contact (smearing)'),
    ('energy_density_peak_J_m2', 'float', 'J/m^2', 'largest frictional energy per contact '
     'area since a reset (smearing)'),
    ('time_below_min_load_s', 'float', 's', 'time with the radial load below the minimum '
     'load Frm'),
    ('lowest_load_over_min_load', 'float', '-', 'lowest radial load over the minimum load '
     'Frm (below 1: below it)'),
    ('model_params_hash', 'str', '-', 'SHA-256 of the model, engine, figures, bearing and '
     'options'),
    ('software_version', 'str', '-', 'bearing_twin version'),
    ('wall_s', 'float', 's', 'wall time of the bag on its worker (hash, replay, figures)'),
    ('cpu_s', 'float', 's', 'CPU time of the replay on its worker'),
    ('model_s', 'float', 's', 'simulated model time'),
    ('worker', 'str', '-', 'host:pid of the process that replayed the bag'),
    ('worker_rss_MB', 'float', 'MB', 'resident memory of that process after the bag'),
    ('outputs', 'str', '-', 'bag of the replayed outputs (--keep-outputs; else empty)'),
    ('notes', 'str', '-', 'remarks of the replay (ignored messages, skipped files)'),
    ('error', 'str', '-', 'why the bag failed (empty if it did not)'),
)
"""The columns of the fleet table: name, type, unit, meaning."""

NAMES = tuple(c[0] for c in COLUMNS)


@dataclasses.dataclass(frozen=True)
class FleetJob:
    """
    How every bag of a fleet run is replayed (the same for all bags).

    Fields:
        opts: how to find the inputs of a rig bag (as ``replay``).
        bearing: BearingParams for rig bags (None: recorded, or the default preset).
        overrides: node parameters for rig bags (``dt``, ``integrator``, ``bearing``).
        out_dir: the folder of the table; replayed outputs go to ``out_dir/outputs``.
        keep_outputs: write each bag's replayed outputs as a bag.

    """

    opts: InputOptions = dataclasses.field(default_factory=InputOptions)
    bearing: Any = None
    overrides: dict = dataclasses.field(default_factory=dict)
    out_dir: str = ''
    keep_outputs: bool = False

    def digest(self) -> str:
        """Return the model and parameters hash (SHA-256, hex) of this job (module doc)."""
        from ..model.cache import source_digest
        engine = Path(__file__).resolve().parents[1] / 'engine'
        bearing = None
        if self.bearing is not None:
            bearing = (dataclasses.asdict(self.bearing) if dataclasses.is_dataclass(self.bearing)
                       else repr(self.bearing))
        text = json.dumps({'model': source_digest(), 'engine': source_digest(engine),
                           'figures': hashlib.sha256(Path(__file__).read_bytes()).hexdigest(),
                           'bearing': bearing, 'overrides': self.overrides,
                           'inputs': dataclasses.asdict(self.opts)},
                          sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()


# ----------------------------------------------------------------------------------------
# Finding and identifying bags
# ----------------------------------------------------------------------------------------
def _is_bag_dir(path: Path) -> bool:
    """
    Tell whether a directory is one bag.

    A bag directory holds metadata.yaml, a segmented recording holds its sidecar, and a bag
    directory without metadata holds storage files named after it (``NAME_0.mcap``).
    """
    if (path / 'metadata.yaml').is_file() or (path / SIDECAR).is_file():
        return True
    return any(p.suffix in STORAGE_SUFFIXES and p.stem.rsplit('_', 1)[0] == path.name
               and p.is_file() for p in path.iterdir())


def _search(folder: Path) -> list[Path]:
    """Return the bags under a folder: bag directories, and storage files outside them."""
    if _is_bag_dir(folder):
        return [folder]
    found: list[Path] = []
    for sub in sorted(folder.iterdir()):
        if sub.name.startswith('.'):
            continue
        if sub.is_dir():
            found.extend(_search(sub))
        elif sub.suffix in STORAGE_SUFFIXES:
            found.append(sub)
    return found


def find_bags(specs: list[str], exclude: str | Path | None = None) -> tuple[list[Path], list[str]]:
    """
    Return the bags named by ``specs`` (bags, globs, folders searched) and the unmatched specs.

    Each bag appears once (absolute path, in the order found); anything under ``exclude``
    (the output folder, which holds the kept output bags) is left out.
    """
    bags: list[Path] = []
    missing: list[str] = []
    skip = Path(exclude).resolve() if exclude is not None else None
    for spec in specs:
        paths = [Path(p) for p in sorted(glob.glob(spec, recursive=True))] \
            if glob.has_magic(spec) else [Path(spec)]
        got: list[Path] = []
        for p in paths:
            if p.is_dir():
                got.extend(_search(p))
            elif p.is_file() and p.suffix in STORAGE_SUFFIXES:
                got.append(p)
        got = [g.resolve() for g in got]
        if skip is not None:
            got = [g for g in got if skip != g and skip not in g.parents]
        if not got:
            missing.append(spec)
        bags.extend(g for g in got if g not in bags)
    return bags, missing


def content_hash(path: str | Path) -> str:
    """Return the SHA-256 (hex) of the names and bytes of a bag's files (a file: its bytes)."""
    path = Path(path)
    digest = hashlib.sha256()
    files = [path] if path.is_file() else sorted(
        p for p in path.rglob('*') if p.is_file() and not p.name.startswith('.'))
    for f in files:
        digest.update(str(f.relative_to(path) if f != path else f.name).encode())
        digest.update(b'\0')
        with open(f, 'rb') as fh:
            for block in iter(lambda: fh.read(1 << 20), b''):
                digest.update(block)
        digest.update(b'\0')
    return digest.hexdigest()


def output_name(path: str | Path, chash: str) -> str:
    """Return the name of a bag's kept outputs: its name and the start of its content hash."""
    stem = Path(path).name
    for suffix in STORAGE_SUFFIXES:
        stem = stem[:-len(suffix)] if stem.endswith(suffix) else stem
    return f'{stem}_{chash[:12]}'


# ----------------------------------------------------------------------------------------
# One bag
# ----------------------------------------------------------------------------------------
def empty_row(path: str | Path) -> dict[str, Any]:
    """Return a row with every figure unknown (NaN, 0, '')."""
    row: dict[str, Any] = {}
    for name, kind, _, _ in COLUMNS:
        row[name] = math.nan if kind == 'float' else 0 if kind == 'int' else ''
    row['path'] = str(path)
    row['software_version'] = __version__
    row['worker'] = f'{os.uname().nodename}:{os.getpid()}'
    return row


def _range(x: np.ndarray) -> tuple[float, float]:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return (float(np.min(x)), float(np.max(x))) if x.size else (math.nan, math.nan)


class Collector:
    """
    What :func:`~bearing_twin.engine.series.summary` needs of each result, 8 bytes a value.

    Given to ``replay(keep_results=...)``, it takes each StepResult in turn. It holds the
    output arrays of the last :data:`BATCH` chunks, then copies their numbers into flat
    arrays (about 200 bytes per chunk for 8 elements, against about 10 kB for a StepResult),
    so that a worker's memory grows with a bag's length 50 times less. A chunk costs about
    12 us with the damage arrays, the batch copies included (a copy per chunk cost 19 us
    without them; a 6304 chunk's replay about 350 us).
    :meth:`run` builds the same :class:`~bearing_twin.engine.series.Run` as
    :func:`~bearing_twin.engine.series.run_from_results` of the results.
    """

    BATCH = 256
    """Chunks whose output arrays are held before their numbers are copied."""

    FIELDS = ('omega_i', 'W', 'omega_c', 'omega_cr', 'S_c', 'omega_r', 'S_r', 'E_i', 'E_o',
              'E_c', 'P_i', 'P_o', 'P_c', 'p0_i', 'p0_o', 'qp_i', 'qp_o', 'e_i', 'e_o')
    """The Outputs fields held."""
    PEAKS = {'p0': ('p0_i', 'p0_o'), 'q': ('qp_i', 'qp_o'), 'e': ('e_i', 'e_o')}
    """Per row, the largest over the elements and both races (:func:`damage_rows`)."""

    def __init__(self) -> None:
        self.cols = {name: array('d') for name in (*self.FIELDS[:7], 'energy_total', 'power',
                                                   *self.PEAKS, 't', 'min_load')}
        self.level = array('q')
        self.last: Any = None
        self._held: list[tuple[Any, ...]] = []

    def __call__(self, result: Any) -> None:
        """Take the numbers of one result."""
        o = result.outputs
        self.cols['t'].append(result.t)
        self.level.append(result.alarm.level)
        self.cols['min_load'].append(min_load_of(result))
        self._held.append((o.omega_i, o.W, o.omega_c, o.omega_cr, o.S_c, o.omega_r, o.S_r,
                           o.E_i, o.E_o, o.E_c, o.P_i, o.P_o, o.P_c, o.p0_i, o.p0_o, o.qp_i,
                           o.qp_o, o.e_i, o.e_o))
        self.last = result
        if len(self._held) >= self.BATCH:
            self._copy()

    def _copy(self) -> None:
        """Copy the numbers of the held arrays into the flat ones."""
        if not self._held:
            return
        x = {name: np.concatenate(arrays) for name, arrays in zip(self.FIELDS, zip(*self._held))}
        # as Outputs.energy_total and np.sum(Outputs.power, axis=1), row by row (a row's sum
        # over its elements has the same bits in one array of many rows)
        x['energy_total'] = np.sum(x['E_i'] + x['E_o'] + x['E_c'], axis=1)
        x['power'] = np.sum(x['P_i'] + x['P_o'] + x['P_c'], axis=1)
        x.update(damage_rows(x))
        for name, col in self.cols.items():
            if name in x:
                col.frombytes(np.ascontiguousarray(x[name], dtype=float).tobytes())
        self._held.clear()

    def damage(self) -> dict[str, np.ndarray]:
        """Return the damage rows of the results taken (:func:`damage_figures`' arguments)."""
        self._copy()
        return {name: np.array(self.cols[name], dtype=float)
                for name in ('t', 'W', 'min_load', *self.PEAKS)}

    def run(self, bearing: str) -> Run:
        """Return the Run of the results taken (ValueError if there were none)."""
        if self.last is None:
            raise ValueError('the replay produced no outputs')
        self._copy()
        c = {name: np.array(v, dtype=float) for name, v in self.cols.items()}
        n = c['t'].size
        t = c['t']
        return Run(t=t, omega_i=c['omega_i'], W=c['W'], omega_c=c['omega_c'],
                   omega_cr=c['omega_cr'], S_c=c['S_c'], omega_r=c['omega_r'].reshape(n, -1),
                   S_r=c['S_r'].reshape(n, -1), energy=c['energy_total'], power=c['power'],
                   level_t=t, level=np.array(self.level, dtype=np.int64), bearing=bearing,
                   source='replay')


def min_load_of(result: Any) -> float:
    """Return the minimum radial load Frm (N) at a result's shaft speed (NaN without a bearing)."""
    p, s = result.params, result.settings
    if p is None:
        return math.nan
    return minimum_load_N(p.is_ball, p.R_m, s.envelope_load, float(result.outputs.omega_i[0]),
                          s.min_load_viscosity, s.min_load_kr)


def damage_rows(x: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Return per row the largest p0 (Pa), peak q (W/m^2) and energy density e (J/m^2)."""
    return {peak: np.maximum(np.max(x[a], axis=1), np.max(x[b], axis=1))
            for peak, (a, b) in Collector.PEAKS.items()}


def damage_figures(t: np.ndarray, W: np.ndarray, min_load: np.ndarray, p0: np.ndarray,
                   q: np.ndarray, e: np.ndarray) -> dict[str, float]:
    """
    Return a row's damage figures from the replay's rows.

    ``t`` the rows' times (s), ``W`` the radial load (N), ``min_load`` the minimum load Frm
    (N) of each row, and the rows' largest ``p0`` (Pa), ``q`` (W/m^2) and ``e`` (J/m^2). A
    row below the minimum load counts until the next row, as the alarm's periods do. With no
    row whose load and minimum load are known, the time is NaN (unknown), not 0.
    """
    with np.errstate(invalid='ignore', divide='ignore'):
        ratio = W / min_load
    known = np.isfinite(W) & np.isfinite(min_load)
    below = W < min_load  # as the twin's minimum load status
    span = np.diff(t)
    return {'p0_peak_Pa': nanstat(p0, np.max), 'q_peak_W_m2': nanstat(q, np.max),
            'energy_density_peak_J_m2': nanstat(e, np.max),
            'time_below_min_load_s': float(np.sum(span[below[:-1]])) if np.any(known)
            else math.nan,
            'lowest_load_over_min_load': nanstat(ratio, np.min)}


def figures(res: Any, collected: Collector | None = None) -> dict[str, Any]:
    """
    Return the figures of a row from a :class:`~.replay.ReplayResult`.

    The replay kept its results, or handed them to ``collected``.
    """
    bearing = res.metadata.get('bearing', {}).get('name', '')
    if collected is not None:
        run, last = collected.run(bearing), collected.last
        damage = collected.damage()
    else:
        run, last = run_from_results(res.results, bearing), res.results[-1]
        # the figures of the twin's own minimum load and smearing statuses, row by row
        d = [r.damage for r in res.results]
        nan = math.nan
        damage = {'t': run.t, 'W': run.W,
                  **{k: np.array([getattr(x, a) if x is not None else nan for x in d], float)
                     for k, a in (('min_load', 'min_load_N'), ('p0', 'p0_max_Pa'),
                                  ('q', 'q_peak_W_m2'), ('e', 'energy_density_J_m2'))}}
    f = summary(run)
    h = last.health
    agreement = last.agreement
    rms = math.nan
    if agreement is not None and agreement.configured and agreement.compared > 0:
        rms = float(agreement.rms_residual)
    speed = _range(np.abs(run.omega_i))
    load = _range(run.W)
    used = h.speed_accepted + h.load_accepted
    rejected = h.speed_rejected + h.load_rejected
    if agreement is not None and agreement.configured:
        used += agreement.accepted
        rejected += agreement.rejected
    return {
        'source': res.source,
        'speed_min_rpm': speed[0] / RPM, 'speed_max_rpm': speed[1] / RPM,
        'load_min_N': load[0], 'load_max_N': load[1],
        'samples_used': int(used), 'samples_rejected': int(rejected),
        'chunks': int(f['chunks']),
        'cage_slip_peak_pct': f['cage_slip_peak_pct'],
        'time_in_warn_s': f['time_in_skid_s'], 'time_in_error_s': f['time_in_error_s'],
        'alarm_count': int(f['alarm_periods']),
        'sliding_energy_J': f['sliding_energy_J'],
        'agreement_rms_rad_s': rms,
        **damage_figures(**damage),
        'model_s': res.simulated_s,
        'cpu_s': res.cpu_s,
    }


def _one_line(exc: BaseException) -> str:
    text = ' '.join(str(exc).split()) or type(exc).__name__
    return f'{type(exc).__name__}: {text}'[:500]


def summarise_bag(path: str, job: FleetJob, digest: str, done: str = '') -> dict[str, Any]:
    """
    Replay one bag as ``bearing-twin replay`` does and return its row (never raises).

    ``digest`` is :meth:`FleetJob.digest` (computed once by the caller). ``done`` is the
    content hash of the bag's row made with this digest ('' if none): if the bag's content
    hash is still the same, it is not replayed and ``{'skipped': True, ...}`` is returned.
    """
    t0 = time.perf_counter()
    row = empty_row(path)
    row['model_params_hash'] = digest
    notes: list[str] = []
    try:
        chash = content_hash(path)
        row['content_hash'] = chash
        if done and chash == done:
            return {'skipped': True, 'path': str(path), 'content_hash': chash}
        rec = open_bag(path, warn=notes.append)
        try:
            row['start_s'] = rec.start_ns * 1e-9
            row['start_time_utc'] = datetime.datetime.fromtimestamp(
                rec.start_ns // 10**9, datetime.timezone.utc).strftime('%Y-%m-%dT%H:%M:%S') + \
                f'.{rec.start_ns % 10**9:09d}Z'
            row['duration_s'] = rec.duration_s
        finally:
            rec.close()
        out = None
        if job.keep_outputs:
            out = Path(job.out_dir) / 'outputs' / output_name(path, chash)
            if out.exists():  # a partial bag of a run that was interrupted
                shutil.rmtree(out)
            out.parent.mkdir(parents=True, exist_ok=True)
        collected = Collector()
        res = replay(path, out, opts=job.opts, bearing=job.bearing,
                     overrides=dict(job.overrides), keep_results=collected, warn=notes.append)
        row.update(figures(res, collected))
        row['outputs'] = str(out) if out is not None else ''
        del res, collected
    except Exception as exc:  # noqa: B902 - a bad bag is a row, not a crash
        row['error'] = _one_line(exc)
    row['notes'] = '; '.join(notes)[:2000]
    row['wall_s'] = time.perf_counter() - t0
    row['worker_rss_MB'] = rss_bytes() / 1e6
    return row


def rss_bytes() -> int:
    """Return the resident set size of this process, bytes (0 where /proc is missing)."""
    try:
        with open('/proc/self/statm') as fh:
            return int(fh.read().split()[1]) * os.sysconf('SC_PAGE_SIZE')
    except (OSError, ValueError, IndexError):
        return 0
