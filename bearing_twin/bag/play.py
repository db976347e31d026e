"""
What ``bearing-twin play`` publishes from a bag: its options and the choice of topics.

The publishing itself, with rclpy, is :func:`bearing_twin.ros.player.play`; no rclpy here.
"""

from __future__ import annotations

import dataclasses

from .errors import BagError, ReaderError
from .reader import Recording
from .recording import is_twin_metadata, topic_map
from .rig import find_input
from ..interface.inputs import LOAD, SPEED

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
    if opts.topics:
        names = [t if t.startswith('/') else '/' + t for t in opts.topics]
        for t in names:
            rec.require(t)
        return names
    if opts.all_topics:
        return [t for t in sorted(rec.topics) if t != CLOCK]
    if is_twin_metadata(rec.metadata):
        names = topic_map(rec.metadata)
        own = {names.events, CLOCK} | {n for n, _ in names.outputs.values()}
        found = [t for t in sorted(rec.topics) if t not in own]
        if not found:
            raise ReaderError(f'{rec.path} holds no input messages to play')
        return found
    speed = find_input(rec, None, SPEED, 'shaft speed', '--topics')
    try:
        load = find_input(rec, None, LOAD, 'radial load', '--topics')
    except BagError:
        return [speed]
    return [speed] if load == speed else [speed, load]
