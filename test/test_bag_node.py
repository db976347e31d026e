"""ROS tests: a bag recorded by the live node replays and matches; play publishes a bag."""

import os
from pathlib import Path
import random
import sys
import threading
import time

from bearing_twin.bag import open_bag
from bearing_twin.bag.play import play, PlayOptions
from bearing_twin.bag.replay import replay, topic_map
from bearing_twin.cli import main
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

sys.path.insert(0, str(Path(__file__).with_name('fixtures')))
from bag_data import rig_messages, write_bag  # noqa: E402, I100

pytestmark = pytest.mark.ros


@pytest.fixture()
def context():
    domain = random.randint(50, 200)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    yield ctx
    ctx.try_shutdown()


def _spin(executor, seconds, until=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until and until()):
        executor.spin_once(timeout_sec=0.005)


def test_live_node_recording_replays_and_matches(context, tmp_path, capsys):
    from bearing_twin.node import TwinNode
    rec_dir = tmp_path / 'rec'
    node = TwinNode(context=context, parameter_overrides=[
        Parameter('record_dir', value=str(rec_dir)),
        Parameter('record_segment_s', value=0.3),
        Parameter('chunk_period', value=0.01)])
    source = rclpy.create_node('ramp_source', context=context)
    speed_pub = source.create_publisher(Float64, 'shaft_speed', 10)
    load_pub = source.create_publisher(Float64, 'radial_load', 10)
    t0 = time.monotonic()

    def tick():
        t = time.monotonic() - t0
        speed_pub.publish(Float64(data=min(t / 0.8, 1.0) * 300.0))  # rad/s
        load_pub.publish(Float64(data=1.0))  # N

    source.create_timer(0.002, tick)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(source)
    try:
        _spin(executor, 1.2)
    finally:
        executor.shutdown()
        node.close()
        node.destroy_node()
        source.destroy_node()
    bag = open_bag(rec_dir)
    assert len(bag.segments) >= 2
    names = topic_map(bag.metadata)
    assert bag.counts[names.outputs['cage_speed'][0]] > 30
    assert bag.counts['/shaft_speed'] > 100
    res = replay(rec_dir, tmp_path / 'out')
    assert res.source == 'events'
    for d in res.diffs:
        assert d.recorded == d.replayed and d.ok(1e-9), d
    assert main(['replay', str(rec_dir), '--quiet']) == 0
    assert main(['report', str(rec_dir), '--out', str(tmp_path / 'report')]) == 0
    assert (tmp_path / 'report' / 'cage_speed.png').is_file()
    capsys.readouterr()


def test_play_publishes_inputs_and_clock(context, tmp_path):
    bag = write_bag(tmp_path / 'rig', rig_messages(duration=0.1, speed_hz=200, load_hz=100))
    sub_node = rclpy.create_node('listener', context=context)
    got = {'js': 0, 'load': 0, 'clock': []}
    from rosgraph_msgs.msg import Clock
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    sub_node.create_subscription(JointState, '/gearbox/joint_states',
                                 lambda m: got.__setitem__('js', got['js'] + 1), 100)
    sub_node.create_subscription(WrenchStamped, '/gearbox/load_cell',
                                 lambda m: got.__setitem__('load', got['load'] + 1), 100)
    sub_node.create_subscription(
        Clock, '/clock', lambda m: got['clock'].append(m.clock.sec + m.clock.nanosec * 1e-9),
        100)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(sub_node)
    stop = threading.Event()
    thread = threading.Thread(target=lambda: _spin(executor, 10.0, stop.is_set))
    thread.start()
    try:
        stats = play(str(bag), PlayOptions(rate=2.0, wait_s=3.0))
        time.sleep(0.3)
    finally:
        stop.set()
        thread.join()
        executor.shutdown()
        sub_node.destroy_node()
    assert stats.messages == 21 + 11  # 200 Hz joint states and 100 Hz load over 0.1 s
    assert 0.04 < stats.wall_s < 0.5  # 0.1 s of bag at 2 x
    assert got['js'] == 21 and got['load'] == 11
    assert len(got['clock']) >= 10
    assert got['clock'] == sorted(got['clock'])
