"""
The rclpy harness of the ros tests: a twin node, a rig node beside it, one executor.

A :class:`Harness` starts a ``TwinNode`` with parameter overrides (on ``use_sim_time``
unless told otherwise) and a rig node in the same namespace, both spun by one
``SingleThreadedExecutor``: an exception raised in a callback of the twin leaves
``spin_once`` and fails the test. The rig node publishes ``/clock`` and the inputs and
collects what the twin publishes; :meth:`Harness.set_clock` moves the simulated clock and
waits until the twin's clock shows it, so that a test advances the model in lock-step with
its inputs, whatever the machine's load. The ``harness`` fixture of ``conftest.py`` closes
every harness it started after the test, whether it passed or failed.
"""

import os
from pathlib import Path
import select
import subprocess
import time

from bearing_twin.interface.stamps import ns_of_stamp, stamp_of_ns, stamp_of_seconds
from bearing_twin.ros.twin_node import TwinNode
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

STAMPED_INPUTS = {'speed_source': 'joint_state', 'joint_name': 'shaft', 'load_source': 'wrench'}
"""Parameters of a twin that takes its speed from JointState and its load from WrenchStamped."""


def stamp(t):
    """Make the Time message of a time in s, rounded to the ns (interface/stamps.py)."""
    sec, nanosec = stamp_of_seconds(t)
    return Time(sec=sec, nanosec=nanosec)


def time_of_ns(ns):
    """Make the Time message of an integer time in ns."""
    sec, nanosec = stamp_of_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


def installed(executable):
    """Find an executable of the colcon-installed package as ``ros2 run`` does."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        prefix = get_package_prefix('bearing_twin')
    except PackageNotFoundError:
        pytest.skip('bearing_twin is not in the ament index: build it with colcon and source '
                    'install/setup.bash (./dev.sh does both)')
    exe = Path(prefix) / 'lib' / 'bearing_twin' / executable
    assert exe.is_file() and os.access(exe, os.X_OK), \
        f'{exe} is missing: {executable} is not installed where ros2 run looks'
    return exe


def stop(proc, sig, timeout):
    """Send a process a signal and return its output; fail if it has not ended in time."""
    proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        pytest.fail(f'{Path(proc.args[0]).name} did not stop on {sig.name}:\n{out}')
    return out


def wait_for_output(proc, text, timeout):
    """
    Read a process's output (a text pipe) until ``text`` appears; return what was read.

    Reads the pipe's file descriptor, not its buffered reader: a ``readline`` after
    ``select`` leaves the lines that came in the same write in the reader's buffer, where
    ``select`` no longer sees them. Fails when the process ends or ``timeout`` s pass first.
    """
    fd = proc.stdout.fileno()
    got = b''
    deadline = time.monotonic() + timeout
    while text.encode() not in got:
        left = deadline - time.monotonic()
        if left <= 0:
            pytest.fail(f'no {text!r} from {Path(proc.args[0]).name} in {timeout:g} s:\n'
                        + got.decode(errors='replace'))
        if select.select([fd], [], [], min(0.5, left))[0]:
            chunk = os.read(fd, 65536)
            if not chunk:
                pytest.fail(f'{Path(proc.args[0]).name} ended before {text!r}:\n'
                            + got.decode(errors='replace'))
            got += chunk
    return got.decode(errors='replace')


class Harness:
    """A twin node with parameter overrides, a rig node beside it, one executor, /clock."""

    def __init__(self, context, ns, *, sim=True, io_name='rig', timeout=10.0, **params):
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        if sim:
            overrides.append(Parameter('use_sim_time', value=True))
        self.twin = TwinNode(namespace=ns, context=context, parameter_overrides=overrides)
        self.io = rclpy.create_node(io_name, namespace=ns, context=context)
        self.timeout = timeout
        self.clock_pub = self.io.create_publisher(Clock, '/clock', 10)
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(self.twin)
        self.ex.add_node(self.io)
        self.closed = False

    def close(self):
        """Stop the executor, close the twin (what SIGINT runs), destroy both nodes; once."""
        if self.closed:
            return
        self.closed = True
        self.ex.shutdown()
        self.twin.close()
        self.twin.destroy_node()
        self.io.destroy_node()

    def publisher(self, msg_type, topic, qos=10):
        """Make a publisher of the rig node."""
        return self.io.create_publisher(msg_type, topic, qos)

    def float_inputs(self):
        """Make the publishers of the Float64 inputs: ``speed_pub`` and ``load_pub``."""
        self.speed_pub = self.publisher(Float64, 'shaft_speed')
        self.load_pub = self.publisher(Float64, 'radial_load')

    def stamped_inputs(self, qos=10):
        """Make the publishers of the stamped inputs: ``joint_pub`` and ``wrench_pub``."""
        self.joint_pub = self.publisher(JointState, 'joint_states', qos)
        self.wrench_pub = self.publisher(WrenchStamped, 'radial_load_wrench', qos)

    def collect(self, msg_type, topic, keep=None, qos=100):
        """Subscribe the rig node to a topic; return the list of ``keep`` of each message."""
        got = []
        self.io.create_subscription(
            msg_type, topic, got.append if keep is None else lambda m: got.append(keep(m)), qos)
        return got

    def twin_statuses(self):
        """Collect the twin's own statuses of every /diagnostics message in one list."""
        got = []
        name = self.twin.get_fully_qualified_name()
        self.io.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: got.extend(s for s in m.status if s.name.startswith(name)), 100)
        return got

    def client(self, srv_type, service):
        """Make a client of the twin's service ``~/<service>``."""
        return self.io.create_client(srv_type,
                                     f'{self.twin.get_fully_qualified_name()}/{service}')

    def call(self, client, request):
        """Call a service and spin until its answer."""
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(request)
        self.spin_until(future.done)
        return future.result()

    def spin_until(self, condition, timeout=None):
        """Spin until ``condition()`` holds; fail after ``timeout`` s (the harness's own)."""
        end = time.monotonic() + (self.timeout if timeout is None else timeout)
        while not condition():
            if time.monotonic() > end:
                raise AssertionError('timed out waiting for the node')
            self.ex.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds, step=0.01):
        """Spin for a while, whatever comes, waiting at most ``step`` s for each callback."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=step)

    def matched(self, *publishers):
        """Spin until the twin subscribes to /clock and to each of ``publishers``."""
        self.spin_until(lambda: all(p.get_subscription_count() > 0
                                    for p in (self.clock_pub, *publishers)))

    def set_clock(self, t):
        """Publish sim time t (s) and wait until the twin's clock shows it."""
        self.t = t
        self.publish_clock(stamp(t))

    def publish_clock(self, msg):
        """Publish a /clock Time message and wait until the twin's clock shows it."""
        ns = ns_of_stamp(msg)
        self.clock_pub.publish(Clock(clock=msg))
        self.spin_until(lambda: self.twin.get_clock().now().nanoseconds == ns)

    def chunk(self, t):
        """Advance the clock to t (s) and wait for the result of the chunk it triggers."""
        self.set_clock(t)
        self.spin_until(lambda: self.twin.last_result is not None
                        and self.twin.last_result.t >= t - 6e-5)  # one dt_max behind at most
