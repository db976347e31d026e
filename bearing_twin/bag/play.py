"""
Publish a bag's inputs and ``/clock`` with rclpy, for machines without ``ros2 bag play``.

Messages are published as the raw CDR bytes read from the bag (rclpy publishes ``bytes``
as serialised messages), at their receive times scaled by ``rate``. ``/clock``
(rosgraph_msgs/Clock) carries the bag time at ``clock_rate`` Hz of bag time, so a twin run
with ``use_sim_time`` follows the bag, at any rate. With ``loop`` the bag starts over; the
clock then jumps back, which the twin treats as a backwards time jump (reset).
"""

from __future__ import annotations

import dataclasses
import importlib
import time
from typing import Callable

from .errors import BagError
from .reader import open_bag, Recording

CLOCK = '/clock'


@dataclasses.dataclass
class PlayOptions:
    """
    How to play.

    Fields:
        rate: playback speed relative to the recording (1.0 real speed).
        loop: start over at the end (until interrupted).
        topics: topics to publish (None: the inputs, see :func:`input_topics`).
        all_topics: publish every topic.
        clock: publish ``/clock``.
        clock_rate: /clock messages per second of bag time, Hz.
        remap: topic name -> published name.
        wait_s: wait up to this long for a subscriber before starting, s.
        delay_s: then wait this long before the first message, s: the subscribers see the
            publishers some time after the publishers see them, and best-effort readers
            miss what is sent before (as ``ros2 bag play --delay``).
        node_name: name of the player node.
        max_loops: stop after this many passes (None: ``loop`` decides).

    """

    rate: float = 1.0
    loop: bool = False
    topics: list[str] | None = None
    all_topics: bool = False
    clock: bool = True
    clock_rate: float = 100.0
    remap: dict[str, str] = dataclasses.field(default_factory=dict)
    wait_s: float = 2.0
    delay_s: float = 0.5
    node_name: str = 'bearing_twin_player'
    max_loops: int | None = None


@dataclasses.dataclass
class PlayStats:
    """What was published: messages, /clock messages, bag time covered (s), wall time (s)."""

    messages: int = 0
    clocks: int = 0
    bag_s: float = 0.0
    wall_s: float = 0.0
    loops: int = 0


def input_topics(rec: Recording, opts: PlayOptions) -> list[str]:
    """Topics to publish: given, all, a twin recording's inputs, or speed and load topics."""
    from .replay import _find, is_twin_recording, LOAD_TYPES, SPEED_TYPES, topic_map
    from .. import topics as tp
    if opts.topics:
        names = [t if t.startswith('/') else '/' + t for t in opts.topics]
        for t in names:
            rec.require(t)
        return names
    if opts.all_topics:
        return [t for t in sorted(rec.topics) if t != CLOCK]
    if is_twin_recording(rec):
        names = topic_map(rec.metadata)
        own = {names.events, CLOCK} | {n for n, _ in names.outputs.values()}
        found = [t for t in sorted(rec.topics) if t not in own]
        if not found:
            raise BagError(f'{rec.path} holds no input messages to play')
        return found
    speed = _find(rec, None, (tp.SHAFT_SPEED.name, tp.JOINT_STATES.name), SPEED_TYPES,
                  'shaft speed', '--topics')
    try:
        load = _find(rec, None, (tp.RADIAL_LOAD.name, tp.LOAD_WRENCH.name), LOAD_TYPES,
                     'radial load', '--topics')
    except BagError:
        return [speed]
    return [speed] if load == speed else [speed, load]


def _message_class(msgtype: str) -> type:
    pkg, kind, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.{kind}'), name)
    except (ImportError, AttributeError):
        raise BagError(f'unsupported type {msgtype}: no rclpy message class for it') from None


def play(path: str, opts: PlayOptions, warn: Callable[[str], None] | None = None,
         say: Callable[[str], None] | None = None) -> PlayStats:
    """Publish the bag at ``path``; return what was published (see the module docstring)."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    rec = open_bag(path, warn=warn)
    topics = input_topics(rec, opts)
    context = rclpy.Context()
    rclpy.init(context=context)
    stats = PlayStats()
    try:
        node = rclpy.create_node(opts.node_name, context=context)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        pubs = {t: node.create_publisher(_message_class(rec.topics[t]), opts.remap.get(t, t),
                                         qos) for t in topics}
        clock_pub = None
        if opts.clock:
            from rosgraph_msgs.msg import Clock
            clock_pub = node.create_publisher(Clock, CLOCK, QoSProfile(
                depth=10, reliability=ReliabilityPolicy.RELIABLE))
        deadline = time.monotonic() + opts.wait_s
        # wait for a subscriber on every input (a twin takes both), else start at the
        # deadline with what there is: best-effort readers miss what is sent before matching
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() for p in pubs.values()):
            time.sleep(0.01)
        time.sleep(opts.delay_s)
        if say is not None:
            say(f'playing {", ".join(topics)}{" and /clock" if clock_pub else ""} from {path} '
                f'at {opts.rate:g} x')
        wall0 = time.monotonic()
        try:
            while True:
                _one_pass(rec, topics, pubs, clock_pub, opts, stats)
                stats.loops += 1
                limit = opts.max_loops if opts.max_loops is not None else (
                    None if opts.loop else 1)
                if limit is not None and stats.loops >= limit:
                    break
        except KeyboardInterrupt:
            pass
        stats.wall_s = time.monotonic() - wall0
        time.sleep(0.2)  # let the middleware deliver the last messages before the end
        node.destroy_node()
    finally:
        rec.close()
        context.try_shutdown()
    return stats


def _one_pass(rec: Recording, topics: list[str], pubs: dict, clock_pub, opts: PlayOptions,
              stats: PlayStats) -> None:
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    start_ns = None
    period_ns = int(round(1e9 / opts.clock_rate))
    next_clock = 0
    wall0 = time.monotonic()
    last_ns = 0

    def wait_until(t_ns: int) -> None:
        target = wall0 + (t_ns - start_ns) * 1e-9 / opts.rate
        delay = target - time.monotonic()
        if delay > 0.0005:
            time.sleep(delay)

    def tick(t_ns: int) -> None:
        msg = Clock(clock=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000))
        clock_pub.publish(msg)
        stats.clocks += 1

    for topic, _, t_ns, data in rec.messages(topics):
        if start_ns is None:
            start_ns = next_clock = t_ns
        if clock_pub is not None:
            while next_clock <= t_ns:
                wait_until(next_clock)
                tick(next_clock)
                next_clock += period_ns
        wait_until(t_ns)
        pubs[topic].publish(bytes(data))
        stats.messages += 1
        last_ns = t_ns
    if start_ns is not None:
        stats.bag_s += (last_ns - start_ns) * 1e-9
