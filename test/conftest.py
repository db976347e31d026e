"""
Session set-up: compile the kernels the suite uses in two processes at once.

On a cold numba cache (a fresh clone, CI, a changed kernel) the first test that runs each
bearing law and integrator compiles it, 30-70 s of CPU each, one after the other. Two
interpreters compile them at once into the same cache before the first test (the ball
kernels in one, the roller kernels in the other), so that a 2-core machine spends about
half the wall time on it. On a warm cache each loads in a few seconds. Not for
``--collect-only``, nor with ``BEARING_TWIN_WARM=0`` in the environment (a run of a few tests
that compile nothing, such as test_colcon's runs in a copy of the package: there each
warm-up would compile the copy afresh, 2 minutes).
"""

import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]

WARM = r"""
import sys
from bearing_twin.model.inputs import Profile
from bearing_twin.model.params import preset
from bearing_twin.model.twin import Twin, TwinConfig
for integrator in ('rk4', 'implicit'):
    twin = Twin(preset(sys.argv[1]), TwinConfig(integrator=integrator))
    twin.reset(10.0, 100.0, 0.0)
    twin.advance(1e-3, Profile.constant(10.0), Profile.constant(100.0), record=False)
"""


def pytest_collection_finish(session):
    """Warm the kernels once the tests are known (not for --collect-only, nor if told not to)."""
    if session.config.option.collectonly or not session.items:
        return
    if os.environ.get('BEARING_TWIN_WARM', '1') == '0':  # e.g. test_colcon's inner runs
        return
    env = dict(os.environ,
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get('PYTHONPATH', '')]))
    procs = [subprocess.Popen([sys.executable, '-c', WARM, bearing], env=env, cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for bearing in ('6304', 'harris1966')]
    for proc in procs:
        _, err = proc.communicate(timeout=1200)
        if proc.returncode != 0:  # the tests themselves will show it; do not hide them
            sys.stderr.write(f'conftest: warming the kernels failed:\n{err[-2000:]}\n')
