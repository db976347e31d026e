"""
The input messages' fields read straight from their CDR bytes, for the node and the bags alike.

The live node takes its inputs as serialised bytes (it records those bytes), and a rig bag
holds the same bytes; both turn them into an adapter's parts (:mod:`.inputs`) here. Reading
the few fields an adapter needs costs a few microseconds, where building the whole message
costs tens (rclpy: 48 us for a JointState with its header, measured in the example gearbox).
A message this reader cannot read (an unknown layout, odd padding, corrupt bytes) is handed
to the caller's deserialiser in full, so that the result is the same either way.

OMG CDR (XCDR1) as ROS 2 writes it: a 4-byte encapsulation header (its second byte 1: little
endian), then the body, in which every field is aligned to its size relative to the body's
start. No rclpy and no rosbags here.
"""

from __future__ import annotations

import struct
from typing import Any, Callable

from . import topics as tp
from .inputs import InputAdapter

HEAD = 4
"""Bytes of the encapsulation header before the CDR body."""

_U32 = {'<': struct.Struct('<I').unpack_from, '>': struct.Struct('>I').unpack_from}
_STAMP = {'<': struct.Struct('<iII').unpack_from, '>': struct.Struct('>iII').unpack_from}


class WireError(ValueError):
    """The bytes are not a message of the expected type that this reader can read."""


def _endian(data: bytes) -> str:
    """'<' or '>' of plain CDR (XCDR1) bytes; WireError for any other encapsulation."""
    if data[0] != 0 or data[1] not in (0, 1):
        raise WireError(f'not plain CDR: encapsulation {bytes(data[:2]).hex()}')
    return '<' if data[1] == 1 else '>'


def _header(data: bytes, end: str) -> tuple[int, int]:
    """Stamp (ns) and the offset in the body after the header's frame_id."""
    sec, nsec, n = _STAMP[end](data, HEAD)
    return sec * 1_000_000_000 + nsec, 12 + n


def float64_value(data: bytes) -> float:
    """Value of a std_msgs/msg/Float64."""
    if len(data) < HEAD + 8:
        raise WireError(f'corrupt std_msgs/msg/Float64: {len(data)} bytes, expected 12')
    return struct.unpack_from(_endian(data) + 'd', data, HEAD)[0]


def joint_state_parts(data: bytes) -> tuple[int, list[str], list[float]]:
    """
    Stamp (ns), joint names and velocities of a sensor_msgs/msg/JointState.

    Tolerates the trailing padding rclpy adds to some messages.
    """
    end = _endian(data)
    u32 = _U32[end]
    size = len(data) - HEAD
    stamp, pos = _header(data, end)
    pos += -pos % 4
    (n_names,) = u32(data, HEAD + pos)
    pos += 4
    if n_names > size:
        raise WireError('bad name count')
    names = []
    for _ in range(n_names):
        pos += -pos % 4
        (n,) = u32(data, HEAD + pos)
        pos += 4
        if pos + n > size or n == 0:
            raise WireError('bad string')
        names.append(data[HEAD + pos:HEAD + pos + n - 1].decode())
        pos += n
    for _ in range(2):  # position (skipped), then velocity
        pos += -pos % 4
        (n,) = u32(data, HEAD + pos)
        pos += 4
        if n:
            pos += -pos % 8
        if pos + 8 * n > size:
            raise WireError('bad sequence')
        first = pos
        pos += 8 * n
    return stamp, names, list(struct.unpack_from(f'{end}{n}d', data, HEAD + first))


def wrench_parts(data: bytes) -> tuple[int, tuple[float, float, float]]:
    """Stamp (ns) and force (x, y, z) in N of a geometry_msgs/msg/WrenchStamped."""
    end = _endian(data)
    stamp, pos = _header(data, end)
    pos += -pos % 8
    if pos + 48 > len(data) - HEAD:
        raise WireError('truncated wrench')
    return stamp, struct.unpack_from(end + '3d', data, HEAD + pos)


READERS: dict[str, Callable[[bytes], Any]] = {
    tp.FLOAT64: float64_value, tp.JOINT_STATE: joint_state_parts, tp.WRENCH: wrench_parts}
"""The input types read here, and their readers (the parts of :mod:`.inputs`' adapters)."""

UNREADABLE = (ValueError, struct.error, IndexError, UnicodeDecodeError)
"""What a reader raises on bytes it cannot read."""


def input_parts(adapter: InputAdapter, data: bytes, decode: Callable[[bytes], Any]) -> Any:
    """
    Return the parts of an input message's CDR bytes for its adapter.

    Read straight from the bytes where :data:`READERS` can; else ``adapter.parts`` of the
    message ``decode(data)`` returns (the caller's deserialiser, which raises on bytes that
    are really corrupt).
    """
    reader = READERS.get(adapter.msgtype)
    if reader is not None:
        try:
            return reader(data)
        except UNREADABLE:
            pass
    return adapter.parts(decode(data))
