"""
``gearbox_twin``: the gearbox file's checks, and the installed process over real topics.

The process test runs the colcon-installed executable as ``ros2 run`` resolves it
(``<prefix>/lib/bearing_twin/gearbox_twin``) on the shipped example gearbox
(config/gearbox_example.yaml: four 6304 ball bearings and two 36-roller bearings on three
shafts, speeds from one JointState). It drives the three shafts at different speeds, checks
that every bearing's cage turns at the pure-rolling speed of its own shaft, then unloads
and runs up the input shaft only, and checks that its two bearings and no other raise the
skid alarm (the latched Bool and the /diagnostics status of each namespace). SIGINT must
exit 0, and the recording of one twin must replay to its live outputs.
"""

import os
from pathlib import Path
import signal
import subprocess
import time

from bearing_twin.engine import settings as S
from bearing_twin.engine.gearbox import GearboxError, Inputs, load_gearbox, parse_gearbox
from bearing_twin.model import resolve_bearing
from bearing_twin.ros.domain import private_domain_id
from harness import installed, stop, wait_for_output
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / 'config' / 'gearbox_example.yaml'
INPUTS = Inputs(topics=('shaft_speed', 'joint_states', 'radial_load', 'radial_load_wrench'),
                load='radial_load')
JOINTS = ('input_shaft', 'intermediate_shaft', 'output_shaft')


def parse(data):
    return parse_gearbox(data, INPUTS, 'g.yaml', ROOT / 'config')


def twin(**kw):
    return dict({'namespace': '/g/a'}, **kw)


# --- the file ---------------------------------------------------------------------------

def test_the_example_is_six_bearings_on_three_shafts_from_one_joint_state():
    gearbox = load_gearbox(EXAMPLE, INPUTS)
    bearings = [resolve_bearing(t.parameters['bearing']) for t in gearbox.twins]
    assert sorted(b.N_b for b in bearings) == [7, 7, 7, 7, 36, 36]
    assert {t.parameters['joint_name'] for t in gearbox.twins} == set(JOINTS)
    assert {t.remappings['joint_states'] for t in gearbox.twins} == {'/gearbox/joint_states'}
    assert all(t.parameters['speed_source'] == 'joint_state' for t in gearbox.twins)
    assert len({t.namespace for t in gearbox.twins}) == 6
    assert [t.constant_load for t in gearbox.twins if t.constant_load] == [10000.0, 10000.0]
    # YAML integers and numbers become the declared types (float, string)
    assert all(isinstance(t.parameters['alarm.min_speed'], float) for t in gearbox.twins)


def test_parameters_are_typed_as_declared_and_the_twin_wins():
    g = parse({'parameters': {'chunk_period': 1, 'alarm': {'warn_pct': 5}},
               'twins': [twin(parameters={'bearing': 6304, 'alarm.warn_pct': 7})]})
    p = g.twins[0].parameters
    assert p == {'chunk_period': 1.0, 'alarm.warn_pct': 7.0, 'bearing': '6304'}
    assert isinstance(p['chunk_period'], float)
    assert g.twins[0].fully_qualified_name == '/g/a/twin_node'


def test_cli_args_carry_params_file_and_remappings():
    g = parse({'twins': [twin(params_file='twin_node.yaml',
                              remappings={'joint_states': '/rig/joints'})]})
    args = g.twins[0].cli_args()
    assert args == ['--ros-args', '--params-file', str(ROOT / 'config' / 'twin_node.yaml'),
                    '-r', 'joint_states:=/rig/joints']


def test_node_parameters_read_the_params_file_under_the_overrides(tmp_path):
    (tmp_path / 'p.yaml').write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'speed_source': 'joint_state', 'joint_name': 'a',
                                    'alarm': {'warn_pct': 12.0}}},
        'twin_node': {'ros__parameters': {'joint_name': 'b'}},
        'other_node': {'ros__parameters': {'joint_name': 'c'}}}))
    g = parse_gearbox({'twins': [twin(params_file='p.yaml', parameters={
        'use_sim_time': True, 'alarm.warn_pct': 15.0})]}, INPUTS, 'g.yaml', tmp_path)
    assert g.twins[0].node_parameters() == {'speed_source': 'joint_state', 'joint_name': 'b',
                                            'alarm.warn_pct': 15.0}


def test_the_integrator_passes_through_only_if_the_node_declares_it():
    g = parse({'parameters': {'integrator': 'rk4'}, 'twins': [twin()]})
    assert g.twins[0].integrator == 'rk4'
    if 'integrator' in S.PARAMETER_SPECS:
        assert g.twins[0].parameters['integrator'] == 'rk4'
        bad = 'no_such_method'
    else:
        assert 'integrator' not in g.twins[0].parameters  # twin_node would refuse it
        bad = 'implicit'
    with pytest.raises(GearboxError, match='integrator'):
        parse({'twins': [twin(parameters={'integrator': bad})]})


def test_with_parameters_replaces_every_twins_value_and_checks_it():
    from bearing_twin.engine.gearbox import with_parameters
    g = parse({'parameters': {'chunk_period': 0.02},
               'twins': [twin(), twin(namespace='/g/b', parameters={'chunk_period': 0.05})]})
    g2 = with_parameters(g, {'chunk_period': 0.01})
    assert [t.parameters['chunk_period'] for t in g2.twins] == [0.01, 0.01]
    with pytest.raises(GearboxError, match='chunk_period'):
        with_parameters(g, {'chunk_period': 50.0})


@pytest.mark.ros
def test_the_bench_feeds_the_example_from_one_joint_state_and_two_load_topics():
    from bearing_twin.ros.bench_node import gearbox_inputs
    gearbox = load_gearbox(EXAMPLE, INPUTS)
    speeds = {'input_shaft': 300.0, 'intermediate_shaft': 100.0, 'output_shaft': 33.0}
    feed = gearbox_inputs(gearbox, speeds.get, 200.0)
    assert feed['joint_states'] == {'/gearbox/joint_states': list(JOINTS)}
    assert feed['float64'] == {'/gearbox/input_shaft/load': 200.0,
                               '/gearbox/intermediate_shaft/load': 200.0}
    assert feed['wrench'] == {}
    by_joint = {t.fully_qualified_name: speeds[t.parameters['joint_name']]
                for t in gearbox.twins}
    assert feed['speeds'] == by_joint
    assert sorted(feed['loads'].values()) == [(200.0, 'topic')] * 4 + [(10000.0, 'constant')] * 2


@pytest.mark.ros
def test_the_bench_reads_the_cpu_of_the_main_thread_apart():
    # a thread that spins while the main one sleeps: the process's CPU holds it, the main
    # thread's does not (bench-node flags a saturated main thread from this figure)
    import threading
    from bearing_twin.ros.bench_node import _cpu_seconds
    pid = os.getpid()
    done = threading.Event()

    def spin():
        while not done.is_set():
            sum(range(1000))
    p0, m0 = _cpu_seconds(pid), _cpu_seconds(pid, pid)
    worker = threading.Thread(target=spin)
    worker.start()
    time.sleep(1.0)
    done.set()
    worker.join()
    p1, m1 = _cpu_seconds(pid), _cpu_seconds(pid, pid)
    # (the spinning thread gets a share of a core even on a loaded machine)
    assert p1 - p0 >= 0.1 and m1 - m0 <= 0.5 * (p1 - p0)
    assert _cpu_seconds(pid, 2 ** 22 + 7) is None  # no such thread


@pytest.mark.parametrize('data,match', [
    ([], 'mapping with a list "twins"'),
    ({'bearings': []}, "unknown key 'bearings'"),
    ({'twins': []}, 'missing twins'),
    ({'twins': [{'parameters': {}}]}, r'twins\[0\]: missing namespace'),
    ({'twins': [twin(remaps={})]}, "unknown key 'remaps'"),
    ({'twins': [twin(), twin()]}, r'twins\[0\] and twins\[1\] have the same namespace /g/a'),
    ({'twins': [twin(namespace='gearbox/a')]}, 'not an absolute ROS namespace'),
    ({'twins': [twin(parameters={'dtt': 1e-5})]}, "unknown parameter 'dtt'"),
    ({'twins': [twin(parameters={'chunk_period': 'fast'})]}, 'chunk_period must be a number'),
    ({'twins': [twin(parameters={'chunk_period': 5.0})]}, 'above its range'),
    ({'twins': [twin(parameters={'bearing': 'nope'})]}, "unknown bearing 'nope'"),
    ({'twins': [twin(remappings={'cage_speed': '/x'})]}, 'only the inputs'),
    ({'twins': [twin(constant_load=-1.0)]}, 'constant_load must be a radial load >= 0 N'),
    ({'twins': [twin(constant_load=5.0, remappings={'radial_load': '/x'})]},
     'exclude each other'),
    ({'twins': [twin(constant_load=5.0, parameters={'load_source': 'wrench'})]},
     'needs load_source float64'),
    ({'twins': [twin(params_file='missing.yaml')]}, 'does not exist'),
    ({'parameters': {'record_dir': '/tmp/rec'}, 'twins': [twin(), twin(namespace='/g/b')]},
     'record to the same record_dir'),
    ({'constant_load_rate': 0, 'twins': [twin()]}, 'constant_load_rate must be in'),
])
def test_bad_gearbox_files_get_one_line(data, match):
    with pytest.raises(GearboxError, match=match) as info:
        parse(data)
    assert '\n' not in str(info.value)


# --- the installed process --------------------------------------------------------------

@pytest.mark.ros
@pytest.mark.parametrize('content,args,match', [
    ('twins: [{namespace: /a}, {namespace: /a}]', (), 'the same namespace /a'),
    ('twins:\n  - namespace: /a\n  bad indent: 1\n', (), 'not valid YAML: '),
    ('twins: [{namespace: /a}]', ('--integrator', 'euler'), 'integrator'),
    (None, ('--ros-args', '-p', 'gearbox:=/no/such/file.yaml'), 'cannot read'),
    ('twins: [{namespace: /a}, {namespace: /b}]', ('--ros-args', '-r', '__ns:=/x'),
     'a global __ns or __node remapping moves every twin'),
], ids=['duplicate', 'yaml', 'integrator', 'param', 'global_ns'])
def test_bad_gearbox_file_exits_2_with_one_line(tmp_path, content, args, match):
    exe = installed('gearbox_twin')
    argv = [str(exe)]
    if content is not None:
        path = tmp_path / 'gearbox.yaml'
        path.write_text(content)
        argv += ['--gearbox', str(path)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(private_domain_id()))
    # global_ns constructs a twin first: with a cold kernel cache that compiles its law
    proc = subprocess.run(argv + list(args), env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    # the start-up log of a twin constructed before the error may come first
    lines = [line for line in proc.stderr.strip().splitlines() if not line.startswith('[INFO]')]
    assert len(lines) == 1 and lines[0].startswith('gearbox_twin: error: '), proc.stderr
    assert match in lines[0]


@pytest.mark.ros
def test_sigterm_exits_0_once_the_twins_run(tmp_path):
    exe = installed('gearbox_twin')
    path = tmp_path / 'gearbox.yaml'
    path.write_text('twins: [{namespace: /a}, {namespace: /b}]\n')
    env = dict(os.environ, ROS_DOMAIN_ID=str(private_domain_id()))
    proc = subprocess.Popen([str(exe), '--gearbox', str(path)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen = ''
    try:
        # start-up: the twins' warm-ups (a kernel compile if the cache is cold) while the
        # other xdist worker may hold both cores
        seen = wait_for_output(proc, '2 twins in one executor', 180.0)
    finally:
        out = stop(proc, signal.SIGTERM, 20.0)
    assert proc.returncode == 0, seen + out
    assert 'Traceback' not in out


def _pure_rolling_cage(bearing, omega_shaft):
    """Cage speed of pure rolling with the outer race still: omega_i R_i / (R_i + R_o)."""
    p = resolve_bearing(bearing)
    return omega_shaft * p.R_i / (p.R_i + p.R_o)


@pytest.mark.ros
def test_six_twins_in_one_process_each_on_its_namespace_and_only_the_driven_shaft_skids(
        tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, Float64

    from bearing_twin.cli import main as cli
    exe = installed('gearbox_twin')
    spec = yaml.safe_load(EXAMPLE.read_text())
    # the example as shipped, but the first input-shaft bearing records
    rec = tmp_path / 'rec'
    assert spec['twins'][0]['parameters']['joint_name'] == 'input_shaft'
    spec['twins'][0]['parameters']['record_dir'] = str(rec)
    gearbox_file = tmp_path / 'gearbox.yaml'
    gearbox_file.write_text(yaml.safe_dump(spec))
    namespaces = [t['namespace'] for t in spec['twins']]
    bearing = {t['namespace']: t['parameters']['bearing'] for t in spec['twins']}
    joint = {t['namespace']: t['parameters']['joint_name'] for t in spec['twins']}
    driven = [ns for ns in namespaces if joint[ns] == 'input_shaft']
    assert len(driven) == 2
    speed = {'input_shaft': 120.0, 'intermediate_shaft': 80.0, 'output_shaft': 40.0}  # rad/s
    load = {'input_shaft': 100.0, 'intermediate_shaft': 200.0}  # N

    domain_id = private_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    proc = subprocess.Popen([str(exe), '--gearbox', str(gearbox_file)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node('probe', context=ctx)
    try:
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        joints_pub = node.create_publisher(JointState, '/gearbox/joint_states', 10)
        load_pubs = {shaft: node.create_publisher(Float64, f'/gearbox/{shaft}/load', 10)
                     for shaft in load}
        cage = {ns: [] for ns in namespaces}
        skid = {ns: [] for ns in namespaces}
        levels = {ns: [] for ns in namespaces}
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for ns in namespaces:
            node.create_subscription(Float64, f'{ns}/cage_speed',
                                     lambda m, ns=ns: cage[ns].append(m.data), 10)
            node.create_subscription(Bool, f'{ns}/skid',
                                     lambda m, ns=ns: skid[ns].append(m.data), latched)

        def on_diagnostics(msg):
            for status in msg.status:
                name, _, task = status.name.partition(': ')
                ns = name.rsplit('/', 1)[0]
                if task == 'skid' and ns in levels:
                    levels[ns].append(status.level[0])

        node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 100)

        def publish():
            msg = JointState(name=list(JOINTS), velocity=[speed[j] for j in JOINTS])
            msg.header.stamp = node.get_clock().now().to_msg()
            joints_pub.publish(msg)
            for shaft, pub in load_pubs.items():
                pub.publish(Float64(data=load[shaft]))

        def run_until(done, seconds, what, update=None):
            deadline = time.monotonic() + seconds
            next_at = time.monotonic()
            while not done():
                assert proc.poll() is None, f'gearbox_twin exited:\n{proc.stdout.read()}'
                assert time.monotonic() < deadline, f'no {what} within {seconds} s'
                if time.monotonic() >= next_at:
                    if update is not None:
                        update()
                    publish()
                    next_at += 0.01
                ex.spin_once(timeout_sec=0.002)

        def run_for(seconds, update=None):
            end = time.monotonic() + seconds
            run_until(lambda: time.monotonic() > end, seconds + 1.0, 'end', update)

        def rolling():
            return all(len(cage[ns]) >= 20 and abs(cage[ns][-1] / _pure_rolling_cage(
                bearing[ns], speed[joint[ns]]) - 1.0) < 0.03 for ns in namespaces)

        # start-up includes loading the two compiled laws (longer with a cold cache)
        run_until(rolling, 150.0, "cage of every twin at its own shaft's rolling speed")
        assert all(skid[ns] == [False] for ns in namespaces), skid
        # unload the input shaft and run it up fast: its cage cannot follow
        load['input_shaft'] = 0.1
        t0 = time.monotonic()

        def ramp():  # 120 -> 420 rad/s in 0.5 s
            speed['input_shaft'] = 120.0 + 600.0 * min(time.monotonic() - t0, 0.5)

        run_for(0.5, ramp)
        run_until(lambda: all(True in skid[ns] for ns in driven), 60.0,
                  'the skid alarm of both input-shaft bearings')
        run_until(lambda: all(2 in levels[ns] for ns in driven), 10.0,
                  'ERROR skid diagnostics of both input-shaft bearings')
        run_for(1.0)
        for ns in namespaces:
            assert levels[ns], f'no skid diagnostics from {ns}'
            if ns not in driven:
                assert True not in skid[ns], f'{ns} raised the skid alarm'
                assert not {1, 2} & set(levels[ns]), f'{ns} skid levels {set(levels[ns])}'
                ratio = cage[ns][-1] / _pure_rolling_cage(bearing[ns], speed[joint[ns]])
                assert abs(ratio - 1.0) < 0.03, f'{ns}: cage at {ratio:.3f} of rolling'
        ex.shutdown()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        out = stop(proc, signal.SIGINT, 20.0)
    assert proc.returncode == 0, f'exit code {proc.returncode} on SIGINT:\n{out}'
    assert 'Traceback' not in out, out
    assert out.count('twinning ') == 6, out
    # the recording of one twin of the gearbox replays as that of a lone twin_node: the
    # replayed outputs within the replay's tolerance of the live ones (else exit 1)
    assert cli(['replay', str(rec), '--out', str(tmp_path / 'replayed')]) == 0
