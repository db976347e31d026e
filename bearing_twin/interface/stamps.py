"""
Times of messages: the one conversion between seconds, nanoseconds and ROS stamps.

A ``builtin_interfaces/Time`` is (sec, nanosec); the twin's times are float seconds on the
node clock; bags stamp messages in integer nanoseconds. Every layer converts with these.
"""

from __future__ import annotations

import math
from typing import Any

NS_PER_S = 1_000_000_000


def stamp_of_seconds(t: float) -> tuple[int, int]:
    """(sec, nanosec) of a time in seconds (float), rounded to the nanosecond."""
    sec = math.floor(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= NS_PER_S:
        sec += 1
        nanosec -= NS_PER_S
    return int(sec), nanosec


def ns_of_seconds(t: float) -> int:
    """Integer nanoseconds of a time in seconds (float), as :func:`stamp_of_seconds`."""
    sec, nanosec = stamp_of_seconds(t)
    return sec * NS_PER_S + nanosec


def stamp_of_ns(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of integer nanoseconds."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return int(sec), int(nanosec)


def ns_of_stamp(stamp: Any) -> int:
    """Nanoseconds of a Time (rclpy or rosbags message, or a dict with sec and nanosec)."""
    if isinstance(stamp, dict):
        return int(stamp.get('sec', 0)) * NS_PER_S + int(stamp.get('nanosec', 0))
    return stamp.sec * NS_PER_S + stamp.nanosec


def header_ns(msg: Any) -> int:
    """Nanoseconds of a message's header stamp (0 for a message without a header)."""
    header = getattr(msg, 'header', None)
    return 0 if header is None else ns_of_stamp(header.stamp)


def seconds_of_ns(ns: int) -> float:
    """Float seconds of integer nanoseconds (the sample and chunk times of events)."""
    return ns * 1e-9
