"""
The compiled kernels a twin needs, made ready ahead of its first step (numba's on-disk cache).

A twin runs one *job*: an integrator (``rk4``, ``implicit``) on one element pass (the power
law of its contacts, and the wide pass for 5 to 8 balls). Compiling a job's kernels from an
empty cache costs minutes of CPU (docs/performance.md, "Start-up"); loading them from the cache
a second or two. :func:`bearing_twin.model.twin.prepare` compiles (or loads) every kernel of a
job by running a throwaway twin over a few steps and drawing its outputs, then writes a small
*ready mark* beside the cache. :func:`ready` reads the mark: a job is ready when its mark
names the model's present sources, this numba and this CPU, so a process can tell before its
first step whether that step will compile.

``bearing-twin compile`` (run by ``./dev.sh setup`` and by the package's build) prepares the
jobs of :func:`setup_jobs` one after the other in one fresh interpreter (they share most of
their compiled functions); a :class:`~bearing_twin.model.twin.Twin`
prepares its own job at its construction when it is not ready
(:func:`bearing_twin.model.twin.prepare`), telling :data:`notice` first (the command line
prints it on stderr; the live node compiles in a thread of its own and says so on
/diagnostics).
"""

from __future__ import annotations

import functools
import gc
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
import tempfile
import threading
from typing import Callable, NamedTuple

from . import cache

INTEGRATORS = ('rk4', 'implicit')


class Job(NamedTuple):
    """The kernels of one twin: its integrator and its element pass."""

    integrator: str
    """'rk4' or 'implicit'."""
    law: str
    """'ball', 'ball-wide' (5 to 8 balls in one SIMD iteration), 'roller' or 'general'."""

    @property
    def name(self) -> str:
        """Return e.g. 'implicit/roller'."""
        return f'{self.integrator}/{self.law}'


SETUP_PRESETS = ('6304', 'harris1966')
"""The presets whose jobs the set-up compiles: 'ball-wide' and 'roller', each integrator."""

notice: Callable[[str], None] | None = None
"""Called with one line before a twin compiles a job that is not ready (None: silent)."""

_PREPARED: set = set()  # jobs prepared in this process
_INSIDE = threading.local()  # .job: the job this thread prepares (its throwaway twin's own)


def job_of(params, integrator: str) -> Job:
    """
    Return the job of a twin of ``params`` (BearingParams) with ``integrator``.

    Compiles nothing: the law is chosen as :func:`.laws.power_law` chooses it, in Python.
    """
    from . import fastmath as fm
    from . import kernel as K
    if params.is_ball:
        name = 'ball-wide' if 5 <= int(params.N_b) <= K.WIDE else 'ball'
    elif abs(fm.root18_excess.py_func(params.n)) < 1e-12:
        name = 'roller'
    else:
        name = 'general'
    return Job(integrator, name)


def setup_jobs() -> list[tuple[str, str]]:
    """Return the (preset, integrator) pairs the set-up prepares."""
    return [(bearing, integrator) for bearing in SETUP_PRESETS for integrator in INTEGRATORS]


def _locate() -> str:
    """Return the folder of the model's cache (the first locator that serves this file)."""
    here = os.path.realpath(__file__)
    for locator in cache.LOCATORS:
        found = locator.from_function(_locate, here)
        if found is not None:
            return found.get_cache_path()
    return ''


def cache_folder() -> str:
    """Return the folder numba caches the model in ('' if none is writable)."""
    return _locate()


@functools.lru_cache(maxsize=1)
def _identity() -> dict:
    """Return what a compiled kernel depends on beyond its job: sources, numba, CPU."""
    import llvmlite.binding as llvm
    import numba
    return {'sources': cache.compiled_digest(), 'numba': numba.__version__,
            'cpu': llvm.get_host_cpu_name(), 'features': llvm.get_host_cpu_features().flatten(),
            'python': platform.python_version()}


def _mark_path(job: Job) -> Path | None:
    folder = cache_folder()
    if not folder:
        return None
    return Path(folder) / f'bearing_twin-ready-{job.integrator}-{job.law}.json'


def ready(job: Job) -> bool:
    """Say whether the job's kernels are in the cache for the present sources, numba and CPU."""
    if job in _PREPARED:
        return True
    path = _mark_path(job)
    if path is None:
        return False
    try:
        mark = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return mark.get('identity') == _identity()


def compiles() -> int:
    """Return how many functions of the model this process has compiled (numba cache misses)."""
    from numba.core.registry import CPUDispatcher
    prefix = __name__.rsplit('.', 1)[0] + '.'
    count = 0
    for name, module in list(sys.modules.items()):
        if not name.startswith(prefix) or module is None:
            continue
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher) and value.__module__ == name:
                count += sum(value.stats.cache_misses.values())
    return count


def must_prepare(job: Job) -> bool:
    """Say whether a twin of ``job`` must prepare it (not ready, not this thread's own)."""
    return getattr(_INSIDE, 'job', None) != job and not ready(job)


def preparing(job: Job):
    """Mark ``job`` as this thread's own while it is prepared (a context manager)."""
    return _Preparing(job)


class _Preparing:

    def __init__(self, job: Job) -> None:
        self.job = job

    def __enter__(self) -> None:
        _INSIDE.job = self.job  # the throwaway twin inside must not prepare again
        _hold_gc()

    def __exit__(self, kind, value, traceback) -> None:
        _INSIDE.job = None
        _release_gc()
        if kind is None:
            _PREPARED.add(self.job)


_GC_LOCK = threading.Lock()
_GC_HELD = [0, False]  # preparations running in this process; whether gc was enabled


def _hold_gc() -> None:
    """
    Stop Python's cyclic garbage collector while a job is prepared (any thread).

    numba's compile makes millions of objects, and the collector's full passes over them are
    a sixth of the compile's CPU: the four set-up jobs on an empty cache, one process, took
    126.5 s of CPU with the collector running (21.2 s of it in the collector; peak RSS 0.60
    GB) against 97.3 s with it held (5.9 s: the collection after each job; peak RSS 0.98 GB).
    :func:`_release_gc` collects once when the last preparation ends.
    """
    with _GC_LOCK:
        if _GC_HELD[0] == 0:
            _GC_HELD[1] = gc.isenabled()
            gc.disable()
        _GC_HELD[0] += 1


def _release_gc() -> None:
    """
    Start the collector again after the last preparation, and collect once.

    Not where the caller had turned it off: a process that prepares its jobs and exits (the
    children of :func:`prepare_in_processes`) skips the collection (1.5-2 s a job).
    """
    with _GC_LOCK:
        _GC_HELD[0] -= 1
        collect = _GC_HELD[0] == 0 and _GC_HELD[1]
        if collect:
            gc.enable()
    if collect:
        gc.collect()


def tell(line: str) -> None:
    """Hand one line to :data:`notice`, if set."""
    if notice is not None:
        notice(line)


def mark_ready(job: Job, took: float) -> None:
    """Write the job's ready mark beside the cache (``took``: the prepare's wall time, s)."""
    _write_mark(job, took)


def _write_mark(job: Job, took: float) -> None:
    path = _mark_path(job)
    if path is None:
        return
    mark = {'job': job.name, 'identity': _identity(), 'wall_s': round(took, 3)}
    tmp = path.with_suffix(f'.{os.getpid()}.tmp')
    try:
        tmp.write_text(json.dumps(mark, indent=1))
        os.replace(tmp, path)
    except OSError:  # a read-only cache folder: the kernels are compiled, not marked
        pass


MARK = 'bearing-twin-job '
"""How a child of :func:`prepare_in_processes` starts the line of a job it ended."""

_JOBS = r"""
import gc, json, sys, time
gc.disable()  # prepares its jobs and exits: no collection needed (compiled._hold_gc)
t, c = time.perf_counter(), time.process_time()
from bearing_twin.model import compiled, params, twin
done = 0
for bearing, integrator in zip(sys.argv[1::2], sys.argv[2::2]):
    row = {'bearing': bearing, 'integrator': integrator, 'job': integrator, 'error': ''}
    try:
        p = params.preset(bearing)
        config = twin.TwinConfig(integrator=integrator)
        row['job'] = compiled.job_of(p, config.integrator).name
        twin.prepare(p, config, say=False)
    except Exception as exc:
        text = ' '.join(str(exc).split())
        row['error'] = (type(exc).__name__ + (': ' + text if text else ''))[:500]
    n = compiled.compiles()
    t1, c1 = time.perf_counter(), time.process_time()
    row.update({'compiled': n - done, 'wall_s': t1 - t, 'cpu_s': c1 - c})
    print(compiled.MARK + json.dumps(row), flush=True)
    t, c, done = t1, c1, n
"""
"""A child of :func:`prepare_in_processes`: prepares the (preset, integrator) pairs of its
arguments in turn, one line per job (:data:`MARK` and JSON; the first job's times include the
imports; a job that fails gives its error, and the next job is prepared)."""


def prepare_in_processes(pairs: list[tuple[str, str]], processes: int = 1,
                         on_done: Callable[[dict], None] | None = None) -> list[dict]:
    """
    Prepare the jobs of (preset, integrator) pairs in ``processes`` fresh interpreters at once.

    The longest jobs (implicit) come first, dealt to the interpreters in turn; each
    interpreter prepares its share one job after the other, so that the jobs after the first
    use the functions they share with it as they are in memory, neither compiled nor loaded
    again (docs/performance.md, "Start-up": 60.2 s of CPU for the four set-up jobs in one
    interpreter against 64.1 s in one each; peak RSS 1.19 GB against 0.95 GB).

    Returns one dict per pair, in the order they end: job, bearing, compiled (functions
    compiled, not loaded from the cache), wall_s, cpu_s (the first job of an interpreter
    includes its imports), and error ('' when it went well). ``on_done`` is called with each
    as it ends. If an interpreter dies, its job at the time gets the interpreter's last line
    on stderr and the jobs after it 'not prepared: ...'.
    """
    import selectors
    todo = sorted(pairs, key=lambda pair: pair[1] != 'implicit')
    n = max(1, min(processes, len(todo)))
    shares = [todo[k::n] for k in range(n)]
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env['PYTHONPATH'] = os.pathsep.join(p for p in (root, env.get('PYTHONPATH', '')) if p)
    results: list[dict] = []
    children = []

    def emit(result: dict) -> None:
        results.append(result)
        if on_done is not None:
            on_done(result)

    def take(child: dict, line: bytes) -> None:
        text = line.decode('utf-8', 'replace').strip()
        if not text.startswith(MARK):
            return  # other output of the child
        try:
            result = json.loads(text[len(MARK):])
            pair = (result.pop('bearing'), result.pop('integrator'))
        except (ValueError, KeyError, AttributeError):
            return
        if pair in child['left']:
            child['left'].remove(pair)
            result['bearing'] = pair[0]
            emit(result)

    select = selectors.DefaultSelector()
    try:
        for share in shares:
            err = tempfile.TemporaryFile('w+')  # a file: a full pipe would block the child
            args = [x for pair in share for x in pair]
            proc = subprocess.Popen([sys.executable, '-c', _JOBS, *args], env=env,
                                    stdout=subprocess.PIPE, stderr=err)
            child = {'proc': proc, 'err': err, 'left': list(share), 'buffer': b''}
            children.append(child)
            select.register(proc.stdout, selectors.EVENT_READ, child)
        open_pipes = len(children)
        while open_pipes:
            for key, _ in select.select(timeout=1.0):
                child = key.data
                data = os.read(key.fileobj.fileno(), 65536)
                if not data:  # the child closed its stdout: it has ended
                    select.unregister(key.fileobj)
                    open_pipes -= 1
                    data = b'\n'
                *lines, child['buffer'] = (child['buffer'] + data).split(b'\n')
                for line in lines:
                    take(child, line)
        for child in children:
            child['proc'].wait()
            child['err'].seek(0)
            last = (child['err'].read().strip().splitlines()
                    or [f"exit code {child['proc'].returncode}"])[-1]
            for k, (bearing, integrator) in enumerate(child['left']):  # jobs not ended
                emit({'job': integrator, 'bearing': bearing, 'compiled': 0,
                      'wall_s': float('nan'), 'cpu_s': float('nan'),
                      'error': last if k == 0 else
                      f'not prepared: the interpreter ended before it ({last})'})
    finally:
        select.close()
        for child in children:
            if child['proc'].poll() is None:
                child['proc'].kill()
                child['proc'].wait()
            child['proc'].stdout.close()
            child['err'].close()
    return results
