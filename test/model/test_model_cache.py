"""
numba's cache of the model sees an edit of a model file a function imports; one cache, any path.

The integrators inline laws.py, fastmath.py, elements.py and the other model files they
import, so a cached integrator must be compiled again when any of them changes, not only its
own file; an edit of a model file that the function's module does not import compiles
nothing (bearing_twin.model.cache). One cache serves every path.
And the colcon build imports the package through a symbolic link, which must find the cache
that the source tree filled.

Each step runs one fresh interpreter on a copy of the package and reads numba's counts of
cache hits and misses of one small compiled law (laws.hertz_q: a millisecond compile).
"""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[2]

CALL = r"""
import json
from bearing_twin.model import laws
q = laws.hertz_q(1e-6, 1e-3, 1e10, 0.25, 1.5, laws.LAW_BALL, 0.0)[0]
print(json.dumps({'q': q, 'hits': sum(laws.hertz_q.stats.cache_hits.values()),
                  'misses': sum(laws.hertz_q.stats.cache_misses.values()),
                  'file': laws.__file__}))
"""


def _call(root: Path, cache_dir: Path | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != 'NUMBA_CACHE_DIR'}
    env['PYTHONPATH'] = str(root)
    if cache_dir is not None:
        env['NUMBA_CACHE_DIR'] = str(cache_dir)
    proc = subprocess.run([sys.executable, '-c', CALL], env=env, cwd=root.parent, text=True,
                          capture_output=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture
def package(tmp_path):
    """Copy the package without caches, and link to the copy's folder."""
    src = tmp_path / 'src'
    shutil.copytree(ROOT / 'bearing_twin', src / 'bearing_twin',
                    ignore=shutil.ignore_patterns('__pycache__'))
    link = tmp_path / 'link'
    link.symlink_to(src, target_is_directory=True)
    return src, link


@pytest.mark.parametrize('user_dir', [False, True], ids=['in-tree', 'NUMBA_CACHE_DIR'])
def test_an_edit_of_an_imported_model_file_compiles_afresh(package, tmp_path, user_dir):
    src, link = package
    cache_dir = tmp_path / 'numba' if user_dir else None
    first = _call(src, cache_dir)
    assert (first['misses'], first['hits']) == (1, 0)
    # the same sources: loaded from the cache, also through the link (colcon's build/)
    again = _call(src, cache_dir)
    linked = _call(link, cache_dir)
    assert (again['misses'], again['hits']) == (0, 1)
    assert (linked['misses'], linked['hits']) == (0, 1)
    assert linked['file'].startswith(str(link))
    assert again['q'] == first['q'] == linked['q']
    # elements.py imports laws.py, not the other way round: an edit of it compiles nothing
    kernel = src / 'bearing_twin' / 'model' / 'elements.py'
    kernel.write_text(kernel.read_text() + '\n# an edit\n')
    kept = _call(src, cache_dir)
    assert (kept['misses'], kept['hits']) == (0, 1)
    # laws.py is unchanged, but fastmath.py, which it imports, is not: compiled again
    fastmath = src / 'bearing_twin' / 'model' / 'fastmath.py'
    fastmath.write_text(fastmath.read_text() + '\n# an edit\n')
    edited = _call(src, cache_dir)
    assert (edited['misses'], edited['hits']) == (1, 0)
    assert _call(link, cache_dir)['hits'] == 1


def test_the_stamp_follows_the_imports():
    from bearing_twin.model import cache

    model = cache.MODEL_DIR
    names = {p.name for p in cache.imported_files(model / 'implicit.py')}
    assert {'implicit.py', 'ros2.py', 'jacobian.py', 'blocksolve.py', 'retake.py',
            'errorcontrol.py', 'layout.py', 'elements.py', 'laws.py', 'fastmath.py'} <= names
    assert 'cache.py' not in names  # the locators: no part of the compiled code
    assert 'twin.py' not in names and 'params.py' not in names and 'kernel.py' not in names
    assert 'rk4.py' not in names  # the implicit integrator shares no private part of RK4's
    # vectorizer.py decides how LLVM optimises the compiled code: part of every stamp
    assert {p.name for p in cache.imported_files(model / 'laws.py')} == {
        'laws.py', 'fastmath.py', 'vectorizer.py'}


def test_other_code_keeps_numbas_own_locators():
    from numba.core import caching

    from bearing_twin.model import cache

    classes = caching.CacheImpl._locator_classes
    assert list(classes[:len(cache.LOCATORS)]) == list(cache.LOCATORS)
    assert caching.InTreeCacheLocator in classes[len(cache.LOCATORS):]
    here = Path(__file__)
    for locator in cache.LOCATORS:
        assert locator.from_function(test_other_code_keeps_numbas_own_locators,
                                     str(here)) is None


def test_the_collector_is_held_while_any_thread_prepares_a_job():
    """
    Python's cyclic collector is off while a job is prepared, in any thread, and back after.

    numba's compile makes millions of objects, and the collector's full passes over them are
    a sixth of the compile's CPU (compiled._hold_gc). Two preparations overlap here, one in a
    thread: the collector comes back only when the last ends, and a collector the caller had
    turned off stays off, with no collection made.
    """
    import gc
    import threading

    from bearing_twin.model import compiled

    job = compiled.Job('rk4', 'test-only')
    entered, leave = threading.Event(), threading.Event()

    def other():
        with compiled.preparing(job):
            entered.set()
            leave.wait(10.0)

    def count(phase, info):
        collections.append(phase)

    collections: list = []
    was = gc.isenabled()
    gc.enable()
    try:
        thread = threading.Thread(target=other)
        with compiled.preparing(job):
            assert not gc.isenabled()
            thread.start()
            assert entered.wait(10.0)
        assert not gc.isenabled()  # the thread still prepares
        leave.set()
        thread.join(10.0)
        assert gc.isenabled()
        gc.disable()
        collections.clear()
        gc.callbacks.append(count)
        with compiled.preparing(job):
            assert not gc.isenabled()
        assert not gc.isenabled()  # off before, off after
        assert collections == []  # and not collected for
    finally:
        if count in gc.callbacks:
            gc.callbacks.remove(count)
        leave.set()
        if was:
            gc.enable()
        else:
            gc.disable()


def test_the_set_up_jobs_run_in_one_interpreter_and_say_each_as_it_ends():
    """
    prepare_in_processes deals the jobs to its interpreters; one runs its share in turn.

    On the suite's filled cache the RK4 jobs load without a compile; a job of an unknown
    bearing gives its error and the job after it in the same interpreter is still prepared.
    """
    from bearing_twin.model import compiled

    seen: list = []
    results = compiled.prepare_in_processes(
        [('6304', 'rk4'), ('no-such-bearing', 'rk4'), ('harris1966', 'rk4')], 1, seen.append)
    assert seen == results
    assert [(r['bearing'], r['job']) for r in results] == [
        ('6304', 'rk4/ball-wide'), ('no-such-bearing', 'rk4'), ('harris1966', 'rk4/roller')]
    good = [r for r in results if r['bearing'] != 'no-such-bearing']
    assert all(r['error'] == '' and r['compiled'] == 0 for r in good), good
    assert all(r['cpu_s'] > 0.0 and r['wall_s'] > 0.0 for r in good)
    assert 'no-such-bearing' in results[1]['error']
    # one interpreter: the second good job's times are its own, not the imports'
    assert good[1]['wall_s'] < good[0]['wall_s']


def test_an_interpreter_that_dies_fails_its_job_and_names_the_rest(monkeypatch):
    """A child that ends in the middle: its job gets its last stderr line, the rest say so."""
    from bearing_twin.model import compiled

    monkeypatch.setattr(compiled, '_JOBS', r"""
import json, sys
from bearing_twin.model import compiled
print('other output {')
print(compiled.MARK + json.dumps({'bearing': sys.argv[1], 'integrator': sys.argv[2],
      'job': 'implicit/ball-wide', 'error': '', 'compiled': 3, 'wall_s': 1.0, 'cpu_s': 1.0}))
sys.stderr.write('Fatal Python error: Segmentation fault\n')
sys.exit(139)
""")
    results = compiled.prepare_in_processes(
        [('6304', 'rk4'), ('6304', 'implicit'), ('harris1966', 'rk4')], 1)
    assert [(r['bearing'], r['job']) for r in results] == [
        ('6304', 'implicit/ball-wide'), ('6304', 'rk4'), ('harris1966', 'rk4')]
    assert results[0]['error'] == '' and results[0]['compiled'] == 3
    assert results[1]['error'] == 'Fatal Python error: Segmentation fault'
    assert results[2]['error'].startswith('not prepared: the interpreter ended before it')
