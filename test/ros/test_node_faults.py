"""
The node's faults of the adversarial pass (issue 29 cases 1, 4, 5, 6), over real topics.

A twin node in-process on ``use_sim_time``, a rig node publishing ``/clock`` and stamped
inputs (JointState, WrenchStamped) and listening to ``/diagnostics`` and ``/rosout``, one
executor: an exception leaving a callback of the node would leave ``spin_once`` here and
fail the test.
"""

import os

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from harness import Harness, STAMPED_INPUTS, time_of_ns
import pytest
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

pytestmark = pytest.mark.ros

T0_NS = 100 * 10**9


class Rig(Harness):
    """The harness on stamped inputs, hearing the twin's statuses and its ERROR lines."""

    def __init__(self, context, name, **params):
        self.ns = f'/{name}{os.getpid()}'
        super().__init__(context, self.ns, timeout=20.0, **{**STAMPED_INPUTS, **params})
        self.stamped_inputs(qos_profile_sensor_data)
        self.cage = self.collect(Float64, 'cage_speed', lambda m: m.data)
        me = self.twin.get_fully_qualified_name()
        self.diagnostics = []  # the twin's statuses of each /diagnostics message
        self.io.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: self.diagnostics.append([s for s in m.status if s.name.startswith(me)]),
            1000)
        self.errors = []
        logger = self.twin.get_logger().name
        self.io.create_subscription(
            Log, '/rosout', lambda m: self.errors.append(m.msg)
            if m.name == logger and m.level >= Log.ERROR else None, 1000)
        self.t_ns = T0_NS
        self.matched(self.joint_pub, self.wrench_pub)

    def clock(self, t_ns):
        self.t_ns = t_ns
        self.publish_clock(time_of_ns(t_ns))

    def chunk(self, t_ns):
        """Move the clock to t_ns (integer ns) and wait for the chunk it triggers."""
        n = self.twin.chunk_count
        self.clock(t_ns)
        self.spin_until(lambda: self.twin.chunk_count > n)

    def joint(self, stamp_ns, velocity):
        msg = JointState(name=['motor', 'shaft'], velocity=[0.0, velocity])
        msg.header.stamp = time_of_ns(stamp_ns)
        self.joint_pub.publish(msg)

    def wrench(self, stamp_ns, fx):
        msg = WrenchStamped()
        msg.header.stamp = time_of_ns(stamp_ns)
        msg.wrench.force.x = fx
        self.wrench_pub.publish(msg)

    def counted(self):
        r = self.twin.runner
        return r.speed.accepted + r.speed.rejected, r.load.accepted + r.load.rejected


def test_a_negative_clock_does_not_end_the_node_and_is_counted(harness):
    rig = harness('badclock', Rig)
    rig.chunk(T0_NS)
    rig.chunk(T0_NS + 10_000_000)
    # sec = -1, and nothing after it for 1 s: rclpy's time source raises on it
    rig.clock_pub.publish(Clock(clock=Time(sec=-1, nanosec=0)))
    rig.spin_until(lambda: rig.twin.guard.total >= 1)
    rig.spin_for(1.0)
    assert rig.twin.guard.errors == {'/clock message': 1}
    assert 'negative' in rig.twin.guard.last_error
    assert rig.twin.get_clock().now().nanoseconds == T0_NS + 10_000_000  # kept its value
    # bytes that are no Clock message at all
    rig.clock_pub.publish(b'\x00\x01\x00\x00\x07')
    rig.spin_until(lambda: rig.twin.guard.total >= 2)
    # the node goes on: the next good /clock runs a chunk and publishes
    n = len(rig.cage)
    rig.chunk(T0_NS + 20_000_000)
    rig.spin_until(lambda: len(rig.cage) > n)
    rig.spin_until(lambda: any('/clock message failed, ignored' in e for e in rig.errors))
    assert len([e for e in rig.errors if '/clock' in e]) == 1  # the second: throttled


def test_negative_header_stamps_are_rejected_as_too_old(harness):
    rig = harness('negstamp', Rig)
    rig.chunk(T0_NS)
    for sec in (-1, -2_000_000_000):
        rig.joint(sec * 10**9, 50.0)
        rig.wrench(sec * 10**9, 300.0)
    rig.spin_until(lambda: rig.counted() == (2, 2))
    r = rig.twin.runner
    assert (r.speed.accepted, r.load.accepted) == (0, 0)
    assert r.rejected_by_reason == {'speed: stamp too old': 2, 'load: stamp too old': 2}
    assert 'negative' in r.last_rejected
    # a good sample after them is used
    rig.joint(T0_NS + 5_000_000, 50.0)
    rig.wrench(T0_NS + 5_000_000, 300.0)
    rig.spin_until(lambda: rig.counted() == (3, 3))
    assert (r.speed.accepted, r.load.accepted) == (1, 1)


def test_tied_stamps_keep_the_newest_value_and_health_recovers(harness):
    """Send JointStates stamped from a 10 Hz /clock at 200 Hz: 20 messages per stamp."""
    rig = harness('ties', Rig)
    rig.chunk(T0_NS)
    r = rig.twin.runner
    sent = 0
    for tick in range(1, 11):
        stamp_ns = T0_NS + tick * 100_000_000
        rig.chunk(stamp_ns)
        for k in range(20):
            rig.joint(stamp_ns, 100.0 + tick + 0.01 * k)
            rig.wrench(stamp_ns, 200.0 + k)
        sent += 20
        rig.spin_until(lambda: rig.counted() == (sent, sent))
        # the newest of the tied values is the one kept
        assert r.speed.last_value == pytest.approx(100.0 + tick + 0.19)
        assert r.load.last_value == pytest.approx(219.0)
    assert (r.speed.rejected, r.load.rejected) == (0, 0)
    rig.chunk(rig.t_ns + 50_000_000)
    health = rig.twin.last_result.health
    # no WARN of rejected samples (each tie was one, so it held for good)
    assert 'rejected' not in health.message, health.message
    assert rig.twin.last_result.outputs.omega_i[0] == pytest.approx(110.19, abs=1e-6)


def test_a_persistent_model_failure_is_throttled_in_the_log_and_diagnostics(harness):
    """Fixed dt 2e-5 s at 5 kN fails every chunk: 1001 ERROR lines in 10 s, unthrottled."""
    rig = harness('persist', Rig, dt=2e-5, diagnostics_period=1.0)
    rig.chunk(T0_NS)
    for k in range(1, 4):
        rig.joint(T0_NS + k * 1_000_000, 300.0)
        rig.wrench(T0_NS + k * 1_000_000, 5000.0)
    rig.spin_until(lambda: rig.counted() == (3, 3))
    rig.diagnostics.clear()
    chunks = 200  # 2 s of sim time at the default 10 ms chunks
    for k in range(1, chunks + 1):
        t_ns = T0_NS + k * 10_000_000
        rig.joint(t_ns - 1_000_000, 300.0)
        rig.wrench(t_ns - 1_000_000, 5000.0)
        rig.chunk(t_ns)
    rig.spin_for(0.5)
    failures = rig.twin.runner.failures
    assert failures >= chunks // 2, failures  # it does fail, chunk after chunk
    failure_lines = [e for e in rig.errors if 'model failure' in e]
    assert 1 <= len(failure_lines) <= 3, len(failure_lines)
    assert 'since start' in failure_lines[0]
    # /diagnostics at its period (1 s of sim time) and on changes of level, not per chunk
    assert len(rig.diagnostics) <= 8, len(rig.diagnostics)
    assert any(s.level == b'\x02' for statuses in rig.diagnostics for s in statuses)


def test_the_guard_returns_a_refusal_for_a_parameter_callback_that_raises(harness):
    rig = harness('paramguard', Rig)

    def broken(params):
        raise RuntimeError('broken check')
    rig.twin.add_on_set_parameters_callback(broken)
    result = rig.twin.set_parameters([Parameter('alarm.warn_pct', value=12.0)])[0]
    assert not result.successful and 'parameter check' in result.reason
    assert rig.twin.guard.errors == {'parameter check': 1}


def test_a_guarded_parameter_callback_is_removed_as_rclpy_removes_one(harness):
    """remove_on/pre/post_set_parameters_callback take out the guard's wrapper of a callback."""
    from rcl_interfaces.msg import SetParametersResult
    rig = harness('paramremove', Rig)
    change = [Parameter('alarm.warn_pct', value=12.0)]

    def refuse(params):
        return SetParametersResult(successful=False, reason='refused here')
    rig.twin.add_on_set_parameters_callback(refuse)
    rig.twin.add_on_set_parameters_callback(refuse)  # twice: removed twice
    assert not rig.twin.set_parameters(change)[0].successful
    rig.twin.remove_on_set_parameters_callback(refuse)
    assert not rig.twin.set_parameters(change)[0].successful
    rig.twin.remove_on_set_parameters_callback(refuse)
    assert rig.twin.set_parameters(change)[0].successful
    with pytest.raises(ValueError):
        rig.twin.remove_on_set_parameters_callback(refuse)  # never added (any more)
    seen = []
    rig.twin.add_post_set_parameters_callback(seen.append)
    rig.twin.remove_post_set_parameters_callback(seen.append)
    rig.twin.add_pre_set_parameters_callback(lambda params: seen.append(params) or params)
    rig.twin.set_parameters([Parameter('alarm.warn_pct', value=13.0)])
    assert len(seen) == 1  # the pre-set callback only
    assert rig.twin.guard.total == 0
