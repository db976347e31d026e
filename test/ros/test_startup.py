"""
Start-up: nothing compiles after the set-up; a compile still needed is told and interruptible.

The set-up (``./dev.sh setup``: ``bearing-twin compile``; in the suite, conftest's warm-up,
which prepares the same jobs) fills numba's cache. A process started afterwards must load every
kernel from it: counted by numba's own cache misses in a fresh interpreter. Where a compile is
still needed (here: an empty NUMBA_CACHE_DIR), the installed ``twin_node`` must say so in its
log, publish a STALE twin health status on /diagnostics, and exit within 1 s of SIGINT or
SIGTERM. ``--help``, ``-h`` and ``--version`` exit 0 without starting a node; a bad
``--ros-args`` is one line and exit code 2.
"""

import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from bearing_twin.ros.domain import private_domain_id
from harness import installed
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _env(**extra):
    env = dict(os.environ, **extra)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(ROOT), env.get('PYTHONPATH', '')) if p)
    return env


def _twin_node():
    return str(installed('twin_node'))


AFTER_SETUP = r"""
import json
import numpy as np
from bearing_twin.model import compiled, params, Profile, Twin, TwinConfig
for bearing, integrator in compiled.setup_jobs():
    twin = Twin(params.preset(bearing), TwinConfig(integrator=integrator))
    twin.advance(2e-3, Profile.constant(300.0), Profile.constant(50.0))
    twin.sample()
print(json.dumps({'compiled': compiled.compiles(),
                  'ready': [compiled.ready(compiled.job_of(params.preset(b), i))
                            for b, i in compiled.setup_jobs()]}))
"""


def test_a_process_after_the_setup_compiles_nothing():
    out = subprocess.run([sys.executable, '-c', AFTER_SETUP], env=_env(), cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result['ready'] == [True] * 4
    assert result['compiled'] == 0, 'a kernel was compiled after the set-up'
    check = subprocess.run([sys.executable, '-m', 'bearing_twin.cli', 'compile', '--check'],
                           env=_env(), cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert check.returncode == 0, check.stdout + check.stderr
    assert check.stdout.count(': ready') == 4


def test_a_command_that_must_prepare_says_so_in_one_line(tmp_path):
    # A cache folder with every kernel but no ready marks (as after an edit that changed no
    # compiled code): the command tells on stderr, loads, and tells how long it took.
    from bearing_twin.model import cache
    subpath = cache.ModelUserProvidedLocator.get_suitable_cache_subpath(
        str(cache.MODEL_DIR / 'kernel.py'))
    target = tmp_path / subpath
    target.mkdir(parents=True)
    source = Path(cache.MODEL_DIR) / '__pycache__'
    for path in source.glob('*.nb[ic]'):
        shutil.copy2(path, target / path.name)
    out = subprocess.run([sys.executable, '-m', 'bearing_twin.cli', 'simulate', '--duration',
                          '0.002', '--quiet'], env=_env(NUMBA_CACHE_DIR=str(tmp_path)),
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stderr.strip().splitlines()
    assert lines[0].startswith('bearing-twin simulate: compiling the model for rk4/ball-wide')
    assert str(tmp_path) in lines[0]
    assert lines[1].startswith('bearing-twin simulate: model ready for rk4/ball-wide after ')
    assert list(tmp_path.glob('*/bearing_twin-ready-rk4-ball-wide.json'))
    again = subprocess.run([sys.executable, '-m', 'bearing_twin.cli', 'simulate', '--duration',
                            '0.002', '--quiet'], env=_env(NUMBA_CACHE_DIR=str(tmp_path)),
                           cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and 'compiling' not in again.stderr, again.stderr


@pytest.mark.parametrize('flag', ['--help', '-h', '--version'])
def test_help_and_version_exit_0_without_a_node(flag):
    out = subprocess.run([_twin_node(), flag], env=_env(), capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'twinning' not in out.stdout + out.stderr  # no node started
    if flag == '--version':
        assert out.stdout.startswith('twin_node 0.')
    else:
        assert 'parameters (-p NAME:=VALUE' in out.stdout
        assert 'bearing = ' in out.stdout and 'chunk_period = 0.01 [s]' in out.stdout
        assert 'out cage_speed (std_msgs/msg/Float64) [rad/s]' in out.stdout


@pytest.mark.parametrize('ros_args, expected', [
    (['--params-file', '/no/such/file.yaml'], "Couldn't parse params file"),
    (['--no-such-ros-flag'], 'unknown ROS arguments: --no-such-ros-flag'),
    (['-p'], "Couldn't parse trailing -p flag"),
])
def test_an_rcl_start_up_error_is_one_line_and_exit_2(ros_args, expected):
    out = subprocess.run([_twin_node(), '--ros-args', *ros_args], env=_env(),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith('twin_node: error: ') and expected in lines[0]
    assert '.c:' not in lines[0] and 'Traceback' not in out.stderr


def _diagnostics_probe(domain_id):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node('startup_probe', context=ctx)
    got = []
    node.create_subscription(DiagnosticArray, '/diagnostics', got.append, 10)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    return rclpy, ctx, node, executor, got


@pytest.mark.ros
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_compile_in_the_node_is_stale_on_diagnostics_and_interruptible(tmp_path, sig):
    domain_id = private_domain_id()
    rclpy, ctx, node, executor, got = _diagnostics_probe(domain_id)
    proc = subprocess.Popen([_twin_node(), '--ros-args', '-p', 'bearng:=6304'],
                            env=_env(ROS_DOMAIN_ID=str(domain_id),
                                     NUMBA_CACHE_DIR=str(tmp_path / 'empty')),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60.0
        stale = []
        while time.monotonic() < deadline and not stale:
            assert proc.poll() is None, proc.stdout.read()
            executor.spin_once(timeout_sec=0.1)
            stale = [s for m in got for s in m.status
                     if s.name == '/twin_node: twin health' and s.level == b'\x03']
        assert stale, 'no STALE twin health status while the model compiles'
        assert stale[0].message.startswith('compiling the model for rk4/ball-wide')
        values = {v.key: v.value for v in stale[0].values}
        assert values['compiling'] == 'rk4/ball-wide'
        assert float(values['compile time so far [s]']) >= 0.0
        sent = time.monotonic()
        proc.send_signal(sig)
        code = proc.wait(timeout=30)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    log = proc.stdout.read()
    assert code == 0, log
    assert took < 1.0, f'exited {took:.2f} s after the signal'
    assert 'compiling the model for rk4/ball-wide' in log
    assert "parameter 'bearng' is not a parameter of this node" in log
    assert 'did you mean bearing?' in log


@pytest.mark.ros
def test_the_end_of_a_compile_in_the_background_starts_the_twin(monkeypatch):
    """
    When the compile ends, the twin starts: its outputs come and parameter changes are taken.

    ``compiled.ready`` is made to say no, so that the node takes the path of a compile in the
    background; that compile then finds the kernels in the cache (seconds, not minutes).
    While it runs, a parameter change is refused; afterwards the refusal is removed (rclpy
    holds the guard's wrapper of it, which the node must remove), and no callback has failed.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from bearing_twin.model import compiled
    from bearing_twin.ros.twin_node import TwinNode
    monkeypatch.setattr(compiled, 'ready', lambda job: False)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=private_domain_id())
    nodes = []
    executor = None
    try:
        twin = TwinNode(context=ctx, compile_in_background=True)
        nodes.append(twin)
        assert twin.compiling is not None and twin.runner is None
        probe = rclpy.create_node('startup_probe', context=ctx)
        nodes.append(probe)
        got = []
        probe.create_subscription(Float64, '/cage_speed', got.append, 10)
        executor = SingleThreadedExecutor(context=ctx)
        for node in nodes:
            executor.add_node(node)
        change = [Parameter('alarm.warn_pct', value=12.0)]
        assert not twin.set_parameters(change)[0].successful  # refused while compiling
        deadline = time.monotonic() + 120.0
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert got, 'no cage_speed after the compile'
        assert twin.compiling is None and twin.runner is not None
        assert twin.set_parameters(change)[0].successful
        assert twin.get_parameter('alarm.warn_pct').value == 12.0
        assert twin.guard.total == 0, twin.guard.errors
    finally:
        if executor is not None:
            executor.shutdown()
        if nodes:
            nodes[0].close()  # the twin's recorder and timers, as Harness.close does
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)
