"""The rosbags type store of ROS 2 Jazzy, shared by the writers, readers and codec."""

from __future__ import annotations

import functools
from typing import Any

from rosbags.typesys import get_typestore, Stores

from .errors import DecodeError, one_line


@functools.lru_cache(maxsize=1)
def typestore():
    """Return the rosbags type store of ROS 2 Jazzy (shared, built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


def decode(data: bytes, msgtype: str, topic: str = '') -> Any:
    """Deserialise CDR bytes with the Jazzy type store; DecodeError naming the topic."""
    try:
        return typestore().deserialize_cdr(data, msgtype)
    except Exception as exc:
        where = f' on {topic}' if topic else ''
        raise DecodeError(f'cannot decode a {msgtype} message{where}: corrupt data '
                          f'({one_line(exc)})') from None
