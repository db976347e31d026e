"""
``bearing-twin bench --start``: how long a user waits, from a process's start to its first output.

The node cases (:mod:`bearing_twin.ros.bench_start`: ``twin_node`` and the example gearbox to
their first ``cage_speed``) and ``bearing-twin simulate --integrator implicit --bearing
harris1966`` over 10 ms until it exits. "After the set-up" runs them on the cache the set-up
filled; ``--cold`` also runs ``twin_node`` on an empty numba cache (a fresh NUMBA_CACHE_DIR:
minutes) and measures the CPU of compiling the four kernels of the set-up there
(:func:`bearing_twin.model.compiled.prepare_in_processes`).
"""

from __future__ import annotations

import os
from pathlib import Path
import platform
import resource
import shutil
import subprocess
import tempfile
import time
from typing import Callable

from ..model import compiled, preset

ROOT = Path(__file__).resolve().parents[2]


def _simulate(env: dict) -> float:
    exe = shutil.which('bearing-twin')  # the installed command, as a user starts it
    if exe is None:
        raise RuntimeError('bearing-twin is not on the PATH (./dev.sh shell puts it there)')
    start = time.perf_counter()
    subprocess.run([exe, 'simulate', '--integrator', 'implicit', '--bearing', 'harris1966',
                    '--duration', '0.01', '--quiet'],
                   env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def _cases(env: dict) -> list[tuple[str, str, Callable[[], float]]]:
    from ..ros.bench_start import node_cases
    return node_cases(env) + [
        ('simulate --integrator implicit --bearing harris1966 (10 ms): exit', '<= 5 s',
         lambda: _simulate(env))]


def _cpu_name() -> str:
    try:
        import llvmlite.binding as llvm
        return llvm.get_host_cpu_name()
    except Exception:  # noqa: B902 - a name only
        return 'unknown'


def run(cold: bool, say: Callable[[str], None] = print) -> int:
    """Print the start-up times after the set-up and, with ``cold``, on an empty cache."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(ROOT), env.get('PYTHONPATH', '')) if p)
    say(f'machine: {platform.machine()}, {os.cpu_count()} cores, CPU {_cpu_name()}; '
        f'cache {compiled.cache_folder()}')
    missing = [f'{b}/{i}' for b, i in compiled.setup_jobs()
               if not compiled.ready(compiled.job_of(preset(b), i))]
    if missing:
        say(f'not prepared by the set-up (bearing-twin compile): {", ".join(missing)}; '
            'their first runs below compile them')
    say('after the set-up (numba cache filled):')
    for label, goal, measure in _cases(env):
        say(f'  {label}: {measure():.2f} s (goal {goal})')
    if not cold:
        return 0
    with tempfile.TemporaryDirectory(prefix='bearing_twin_cold_') as folder:
        say(f'on an empty cache (NUMBA_CACHE_DIR={folder}):')
        label, _, measure = _cases(dict(env, NUMBA_CACHE_DIR=folder))[0]
        say(f'  {label}: {measure():.2f} s')
    with tempfile.TemporaryDirectory(prefix='bearing_twin_cold_') as folder:
        before = os.environ.get('NUMBA_CACHE_DIR')
        os.environ['NUMBA_CACHE_DIR'] = folder  # for the children of prepare_in_processes
        try:
            start = time.perf_counter()
            used = resource.getrusage(resource.RUSAGE_CHILDREN)
            results = compiled.prepare_in_processes(compiled.setup_jobs(), 1)
            wall = time.perf_counter() - start
            now = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = now.ru_utime + now.ru_stime - used.ru_utime - used.ru_stime
        finally:
            if before is None:
                os.environ.pop('NUMBA_CACHE_DIR', None)
            else:
                os.environ['NUMBA_CACHE_DIR'] = before
    say('  compile of the set-up jobs on an empty cache (one after the other, in one '
        'interpreter):')
    for r in results:
        say(f"    {r['job']:<18} ({r['bearing']}): {r['cpu_s']:.1f} s CPU, "
            f"{r['wall_s']:.1f} s wall, {r['compiled']} functions {r['error']}")
    say(f'    all four: {cpu:.1f} s CPU (goal <= 90 s; the interpreter, its start included), '
        f'{wall:.1f} s wall on {os.cpu_count()} cores')
    return 0
