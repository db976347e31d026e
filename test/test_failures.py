"""
The live twin under every failure kind in every order (issue 10: logging and errors).

One twin node (in-process, real rclpy topics and services, a simulated /clock) is driven
through model failures, ``~/reset`` calls, backwards /clock jumps and stale inputs, in all
24 orders; after each fault it must still publish its outputs and answer its services. An
exception raised in any of its callbacks would leave ``spin_once`` here and fail the test.
(A full disk while recording is the recording's fault, tested with the recorder.)
"""

import itertools
import math
import os
import random
import time

from bearing_twin.ros.twin_node import TwinNode
from builtin_interfaces.msg import Time
import pytest
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

DT = 1e-5
"""Fixed step of these tests: stable at 100 rad/s and 500 N, a runaway at 1500 rad/s, 7 kN."""

FAULTS = ('model failure', 'reset', 'clock jump back', 'stale input')


@pytest.fixture(scope='module')
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=random.randint(50, 200))
    yield ctx
    rclpy.shutdown(context=ctx)


def _stamp(t):
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=min(int(round((t - sec) * 1e9)), 999_999_999))


class Bench:
    """A twin node, a rig node feeding it, one executor, a sim clock."""

    def __init__(self, context, ns):
        self.twin = TwinNode(namespace=ns, context=context, parameter_overrides=[
            Parameter('use_sim_time', value=True), Parameter('dt', value=DT)])
        self.io = rclpy.create_node('bench', namespace=ns, context=context)
        self.clock_pub = self.io.create_publisher(Clock, '/clock', 10)
        self.speed_pub = self.io.create_publisher(Float64, 'shaft_speed', 10)
        self.load_pub = self.io.create_publisher(Float64, 'radial_load', 10)
        self.cage = []
        self.io.create_subscription(Float64, 'cage_speed', lambda m: self.cage.append(m.data),
                                    100)
        name = self.twin.get_fully_qualified_name()
        self.reset_client = self.io.create_client(Trigger, f'{name}/reset')
        self.param_client = self.io.create_client(GetParameters, f'{name}/get_parameters')
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(self.twin)
        self.ex.add_node(self.io)
        self.t = 100.0
        self.spin_until(lambda: self.clock_pub.get_subscription_count() > 0)

    def close(self):
        self.ex.shutdown()
        self.twin.close()
        self.twin.destroy_node()
        self.io.destroy_node()

    def spin_until(self, condition, timeout=20.0):
        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > end:
                raise AssertionError('timed out waiting for the node')
            self.ex.spin_once(timeout_sec=0.01)

    def set_clock(self, t):
        self.t = t
        ns = int(round(t * 1e9))
        self.clock_pub.publish(Clock(clock=_stamp(t)))
        self.spin_until(lambda: self.twin.get_clock().now().nanoseconds == ns)

    def chunk(self, t):
        n = self.twin.chunk_count
        self.set_clock(t)
        self.spin_until(lambda: self.twin.chunk_count > n)
        return self.twin.last_result

    def feed(self, speed, load):
        r = self.twin.runner
        n = r.speed.accepted + r.speed.rejected + r.load.accepted + r.load.rejected
        self.speed_pub.publish(Float64(data=float(speed)))
        self.load_pub.publish(Float64(data=float(load)))
        self.spin_until(lambda: r.speed.accepted + r.speed.rejected + r.load.accepted
                        + r.load.rejected >= n + 2)

    def run(self, n, speed=100.0, load=500.0, step=0.01):
        for _ in range(n):
            if speed is not None:
                self.feed(speed, load)
            result = self.chunk(self.t + step)
        return result

    def call(self, client, request):
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(request)
        self.spin_until(future.done)
        return future.result()

    def answering(self):
        """Check that the node publishes its outputs and answers ~/get_parameters."""
        n = len(self.cage)
        result = self.run(2)
        self.spin_until(lambda: len(self.cage) > n)
        got = self.call(self.param_client, GetParameters.Request(names=['dt']))
        assert got.values[0].double_value == DT
        return result

    def fault(self, kind):
        r = self.twin.runner
        if kind == 'model failure':
            failures = r.failures
            self.run(3, speed=1500.0, load=7000.0)
            assert r.failures > failures
            self.run(2)
        elif kind == 'reset':
            resets = r.resets
            reply = self.call(self.reset_client, Trigger.Request())
            assert reply.success, reply.message
            assert r.resets == resets + 1
        elif kind == 'clock jump back':
            resets = r.resets
            # rcl moves the chunk timer's next tick to one period after a jump back
            self.set_clock(self.t - 3.0)
            result = self.run(1)
            assert r.resets == resets + 1 and 'jumped back' in r.last_reset
            assert math.isfinite(result.outputs.omega_c[0])
        else:  # stale input: no samples for longer than input_timeout_s (0.5 s)
            result = self.run(7, speed=None, step=0.1)
            assert result.health.speed_stale and result.health.load_stale
            assert 'stale' in result.health.message
            self.run(2)


@pytest.fixture
def bench(context, request):
    made = Bench(context, f'/f{os.getpid()}_{request.node.name[5:20]}'.replace('[', '_')
                 .replace(']', '').replace('-', '_').replace(' ', '_'))
    made.chunk(made.t)
    made.run(5)
    yield made
    made.close()


@pytest.mark.parametrize('then', ['reset', 'clock jump back'])
def test_case2_model_failure_then_reset_or_clock_jump(bench, then):
    """Case 2: the node exited 2, one log call site used at ERROR and at WARN."""
    bench.fault('model failure')
    bench.fault(then)
    bench.fault('model failure')
    bench.fault(then)
    result = bench.answering()
    assert result.health.failures >= 2


def test_every_failure_kind_in_every_order(bench):
    orders = list(itertools.permutations(FAULTS))
    assert len(orders) == 24
    for order in orders:
        for kind in order:
            bench.fault(kind)
            bench.answering()
    h = bench.answering().health
    assert h.failures >= 24 and h.resets >= 24 * 3
    assert not h.speed_stale and not h.load_stale
    assert bench.twin.runner.chunks > 24 * 4 * 4


def test_no_log_call_site_takes_its_severity_from_a_variable():
    """Call every logger method directly: rclpy ties one severity to each call site."""
    import ast
    from pathlib import Path
    ros = Path(__file__).resolve().parents[1] / 'bearing_twin' / 'ros'
    methods = {'debug', 'info', 'warning', 'warn', 'error', 'fatal', 'log'}
    bad = []
    for path in sorted(ros.glob('*.py')):
        for node in ast.walk(ast.parse(path.read_text())):
            # x = logger.error / a if c else b, with logger methods: a variable severity
            if isinstance(node, (ast.Assign, ast.IfExp)):
                for sub in ast.walk(node):
                    if isinstance(sub, ast.Attribute) and sub.attr in methods \
                            and not isinstance(getattr(sub, 'ctx', None), ast.Store) \
                            and not any(isinstance(c, ast.Call) and c.func is sub
                                        for c in ast.walk(node)):
                        bad.append(f'{path.name}:{sub.lineno}')
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and node.func.attr == 'log':
                bad.append(f'{path.name}:{node.lineno} logger.log(severity, ...)')
    assert bad == []
